"""The node's intake under a flooded skeleton topic (issue 8, flooding topics), without a ROS graph: skeleton arrays
arrive serialised and only the one a frame needs is decoded when the tree takes it, the rest counted as superseded;
the stamp of each is read from the serialised bytes. The flood itself (a node process) is in test_ros_robust.py."""

from __future__ import annotations

import struct
from typing import Any

import numpy as np
import pytest

pytest.importorskip("rclpy")

from rclpy.serialization import serialize_message
from ros_support import restamped, session_frames
from sensor_msgs.msg import CameraInfo, Image
from visualization_msgs.msg import MarkerArray

from ocular_skill.messages.stamps import header_ns, serialized_stamp_ns

pytestmark = pytest.mark.ros

RECOGNISE = range(50, 76)


@pytest.fixture(scope="module")
def frames() -> Any:
    return session_frames()


def test_the_header_stamp_is_read_from_serialised_messages(frames):
    m = restamped(frames(RECOGNISE[0]), 1_700_000_000_033_333_333)  # an epoch stamp: exact, not via float seconds
    assert serialized_stamp_ns(serialize_message(m.color)) == header_ns(m.color) == m.stamp_ns
    assert serialized_stamp_ns(serialize_message(m.depth)) == m.stamp_ns
    assert serialized_stamp_ns(serialize_message(m.camera_info)) == m.stamp_ns
    assert serialized_stamp_ns(serialize_message(m.markers), 4) == header_ns(m.markers.markers[0]) == m.stamp_ns
    assert serialized_stamp_ns(serialize_message(MarkerArray()), 4) is None  # empty: no header to read
    assert serialized_stamp_ns(serialize_message(Image())) == 0 and serialized_stamp_ns(b"") is None
    big_endian = b"\x00\x00\x00\x00" + struct.pack(">iI", 12, 5) + bytes(8)
    assert serialized_stamp_ns(big_endian) == 12_000_000_005
    assert serialized_stamp_ns(b"\x00\x01\x00\x00" + struct.pack("<iI", 1, 2_000_000_000)) is None  # no Time
    assert serialized_stamp_ns(b"\x07\x07\x00\x00" + bytes(8)) is None  # not a CDR encapsulation
    assert serialized_stamp_ns(serialize_message(CameraInfo())) == 0


def test_a_sequence_elements_stamp_is_read_from_plain_cdr_only(frames):
    """rclpy (rmw_fastrtps_cpp, the one RMW here) serialises plain CDR, little-endian. XCDR2 puts a DHEADER (the
    byte size) before a sequence of structs, so a MarkerArray's first stamp is not 4 bytes into its body there: a
    CDR2 encapsulation is read at offset 0 only (a Header-first final struct), never misread at 4."""
    m = frames(RECOGNISE[0])  # a simulated clock's stamp (1.7 s): a misread at 4 would be a valid Time
    assert serialize_message(m.markers)[:4] == b"\x00\x01\x00\x00"  # CDR_LE, options 0
    assert serialize_message(m.color)[:4] == b"\x00\x01\x00\x00"
    sec, nanosec = divmod(m.stamp_ns, 1_000_000_000)
    xcdr2 = b"\x00\x07\x00\x00" + struct.pack("<IIiI", 200, 1, sec, nanosec)  # DHEADER, length, first stamp
    assert serialized_stamp_ns(xcdr2, 4) is None  # not the (length, sec) pair read as a stamp
    assert serialized_stamp_ns(b"\x00\x07\x00\x00" + struct.pack("<iI", sec, nanosec)) == m.stamp_ns
    assert serialized_stamp_ns(b"\x00\x00\x00\x00" + struct.pack(">IiI", 1, sec, nanosec), 4) == m.stamp_ns


def test_a_flooded_skeleton_topic_decodes_only_the_newest_and_counts_the_rest(frames):
    """Twelve serialised skeleton arrays before a frame is taken: all received (with their stamps), SKELETONS_WAITING
    kept, of which only the frame's (the newest at or before it) is decoded when the tree takes the frame; the one
    after the frame waits for a later frame, the older ones are superseded. The frame gets the skeleton of its own
    stamp, not a later or an earlier one."""
    from ocular_skill.config import OcularConfig
    from ocular_skill.messages import skeletons_from_markers
    from ocular_skill.ros.source import SKELETONS_WAITING, RosFrameSource

    source = RosFrameSource(OcularConfig())  # not attached: the callbacks are called directly
    base, step = 1_700_000_000_000_000_000, 3_333_333  # 300 Hz
    sent = [restamped(frames(i), base + k * step) for k, i in enumerate(RECOGNISE[:12])]
    source._on_camera_info(sent[0].camera_info)
    for m in sent:
        source._on_raw_markers(serialize_message(m.markers))
    frame_at = sent[-2]  # the newest frame has a skeleton after it, as when the tracker is ahead of the camera
    source._on_color(frame_at.color)
    source._on_depth(frame_at.depth)
    st = source.stats["skeleton"]
    assert st.received == 12 and st.superseded == 12 - SKELETONS_WAITING and not st.dropped
    assert st.first_stamp == sent[0].stamp_ns * 1e-9 and st.last_stamp == sent[-1].stamp_ns * 1e-9
    assert len(source._sync.skeletons) == 0  # nothing decoded before the tree takes a frame
    frame, skeleton = source.latest()
    assert frame is not None and skeleton is not None and len(source._sync.skeletons) == 1
    (want,) = skeletons_from_markers(frame_at.markers).skeletons
    np.testing.assert_allclose(skeleton.joints["head"], want.joints["head"])
    (later,) = skeletons_from_markers(sent[-1].markers).skeletons
    assert not np.allclose(later.joints["head"], want.joints["head"])
    report = source.reports(0.0)["skeleton"]
    assert report.superseded == 12 - 2 and report.received == 12  # all but the frame's and the one after it
    assert [w[2] for w in source._raw_markers] == [sent[-1].stamp_ns]  # waits for a later frame
    later = sent[-1]
    source._on_color(later.color)
    source._on_depth(later.depth)
    assert source.latest()[1] is not None and len(source._sync.skeletons) == 2 and not source._raw_markers
    assert st.superseded == 12 - 2


def test_a_skeleton_array_that_cannot_be_decoded_is_a_counted_drop(frames):
    from ocular_skill.behaviours.base import strict_mode
    from ocular_skill.config import OcularConfig
    from ocular_skill.ros.source import RosFrameSource

    source = RosFrameSource(OcularConfig())
    good = serialize_message(frames(RECOGNISE[0]).markers)
    source._on_raw_markers(good[:40])  # cut short: the stamp is readable, the array is not
    with strict_mode(False):
        assert source.latest() == (None, None)
    assert source.stats["skeleton"].received == 1
    (reason,) = source.stats["skeleton"].dropped
    assert reason.startswith("callback error: ")
    source._on_raw_markers(good[:40])
    with strict_mode(True), pytest.raises(Exception):  # noqa: B017  # rclpy's own error type
        source.latest()


def head_of(markers: MarkerArray) -> np.ndarray:
    from ocular_skill.messages import skeletons_from_markers

    (s,) = skeletons_from_markers(markers).skeletons
    return s.joints["head"]


def test_a_frame_paired_while_a_skeleton_decodes_does_not_get_the_older_skeleton(frames, monkeypatch):
    """A host spinning a multi-threaded executor may pair a newer frame while latest() decodes the skeleton of the
    frame it took: latest() returns the frame it decoded for, with that frame's skeleton, and the newer frame gets
    its own on the next call (not the older one while its own waits undecoded)."""
    from ocular_skill.config import OcularConfig
    from ocular_skill.ros import source as source_module

    source = source_module.RosFrameSource(OcularConfig())
    base = 1_700_000_000_000_000_000
    a, b = restamped(frames(RECOGNISE[0]), base), restamped(frames(RECOGNISE[-1]), base + 33_333_333)
    assert not np.allclose(head_of(a.markers), head_of(b.markers))
    source._on_camera_info(a.camera_info)
    for m in (a, b):
        source._on_raw_markers(serialize_message(m.markers))
    source._on_color(a.color)
    source._on_depth(a.depth)
    decode = source_module.deserialize_message

    def decode_while_b_is_paired(data: bytes, msg_type: Any) -> Any:
        monkeypatch.setattr(source_module, "deserialize_message", decode)
        source._on_color(b.color)  # another executor thread, while the tree's thread decodes
        source._on_depth(b.depth)
        return decode(data, msg_type)

    monkeypatch.setattr(source_module, "deserialize_message", decode_while_b_is_paired)
    for m in (a, b):
        frame, skeleton = source.latest()
        assert frame is not None and skeleton is not None
        assert frame.stamp == pytest.approx(m.stamp_ns * 1e-9, abs=1e-6)
        np.testing.assert_allclose(skeleton.joints["head"], head_of(m.markers))


def test_an_empty_skeleton_array_after_the_frames_own_does_not_supersede_it(frames, monkeypatch):
    """An empty array (nobody seen; no header, so stamped at receipt) arriving after the person's array stamped at
    the frame: the frame still gets the person's skeleton, and a frame after the empty array's receipt gets none."""
    from ocular_skill.config import OcularConfig
    from ocular_skill.ros.source import RosFrameSource

    source = RosFrameSource(OcularConfig())
    base = 1_700_000_000_000_000_000
    a, c = restamped(frames(RECOGNISE[0]), base), restamped(frames(RECOGNISE[-1]), base + 66_666_666)
    source._on_camera_info(a.camera_info)
    source._on_raw_markers(serialize_message(a.markers))
    monkeypatch.setattr(source, "_now_ns", lambda: base + 10_000_000)  # received 10 ms after the frame
    source._on_raw_markers(serialize_message(MarkerArray()))
    source._on_color(a.color)
    source._on_depth(a.depth)
    frame, skeleton = source.latest()
    assert frame is not None and skeleton is not None
    np.testing.assert_allclose(skeleton.joints["head"], head_of(a.markers))
    st = source.stats["skeleton"]
    assert st.received == 2 and st.superseded == 0 and not source._raw_markers
    source._on_color(c.color)
    source._on_depth(c.depth)
    frame, skeleton = source.latest()
    assert frame is not None and frame.stamp == pytest.approx(c.stamp_ns * 1e-9, abs=1e-6) and skeleton is None
