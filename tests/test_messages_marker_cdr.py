"""The stamp of a serialised MarkerArray read without deserialising it (the live source's hot path) is the one the
decoder takes: the first joint ADD marker's. The reviewer's case: an array that starts with a DELETEALL (header
stamp left 0, the usual RViz habit) was read as stamped 0, so it was "at or before" every frame."""

from __future__ import annotations

import random
import struct

import pytest

pytest.importorskip("rclpy", reason="the ROS 2 Jazzy wheels are not installed")

from rclpy.serialization import serialize_message
from visualization_msgs.msg import Marker, MarkerArray

from ocular_skill.messages.marker_cdr import SCAN_LIMIT, marker_array_stamp_ns
from ocular_skill.messages.skeletons import skeletons_from_markers

T = 1_700_000_000_123_456_789


def joint(i: int, stamp_ns: int = T, **fields: object) -> Marker:
    m = Marker(**{"id": i, "action": Marker.ADD, **fields})
    m.header.stamp.sec, m.header.stamp.nanosec = divmod(stamp_ns, 10**9)
    m.header.frame_id = "depth_camera_link"
    m.pose.position.z = 1.5
    return m


def test_a_leading_deleteall_is_passed_over():
    arr = MarkerArray(markers=[Marker(action=Marker.DELETEALL), *(joint(i) for i in range(32))])
    assert marker_array_stamp_ns(serialize_message(arr)) == T == skeletons_from_markers(arr).stamp_ns


def test_the_plain_azure_kinect_array_reads_its_first_marker():
    arr = MarkerArray(markers=[joint(i) for i in range(32)])
    assert marker_array_stamp_ns(serialize_message(arr)) == T


def rich_marker(rng: random.Random) -> Marker:
    """A marker with every variable-length field filled at random (strings, points, colours, texture, mesh)."""
    from geometry_msgs.msg import Point
    from std_msgs.msg import ColorRGBA
    from visualization_msgs.msg import UVCoordinate

    def text() -> str:
        return "".join(rng.choice("ab/_x") for _ in range(rng.randrange(0, 9)))

    stamp = rng.randrange(0, (2**31 - 1) * 10**9)  # int32 seconds
    m = joint(rng.choice([-1, 0, 5, 31, 32, 99, 105, 2000]), stamp, action=rng.choice([0, 0, 1, 2, 3]))
    m.header.frame_id, m.ns, m.text, m.mesh_resource, m.texture_resource = text(), text(), text(), text(), text()
    m.frame_locked, m.mesh_use_embedded_materials = rng.random() < 0.5, rng.random() < 0.5
    m.points = [Point(x=rng.random()) for _ in range(rng.randrange(0, 3))]
    m.colors = [ColorRGBA(r=1.0) for _ in range(rng.randrange(0, 3))]
    m.texture.header.frame_id, m.texture.format, m.texture.data = text(), text(), bytes(rng.randrange(0, 5))
    m.uv_coordinates = [UVCoordinate(u=0.5) for _ in range(rng.randrange(0, 3))]
    m.mesh_file.filename, m.mesh_file.data = text(), bytes(rng.randrange(0, 5))
    return m


def test_it_agrees_with_the_decoder_on_arrays_with_every_field_filled():
    """Skipping a marker walks its strings and sequences; any misaligned step would misread the next stamp."""
    rng = random.Random(1)
    for _ in range(500):
        arr = MarkerArray(markers=[rich_marker(rng) for _ in range(rng.randrange(0, 6))])
        assert marker_array_stamp_ns(serialize_message(arr)) == skeletons_from_markers(arr).stamp_ns


def test_no_joint_add_marker_within_the_scan_limit_is_unstamped():
    deletes = [Marker(action=Marker.DELETE, id=i) for i in range(SCAN_LIMIT)]
    assert marker_array_stamp_ns(serialize_message(MarkerArray(markers=deletes))) is None  # as the decoder: None
    assert marker_array_stamp_ns(serialize_message(MarkerArray(markers=[*deletes, joint(0)]))) is None  # not read
    assert marker_array_stamp_ns(serialize_message(MarkerArray(markers=[*deletes[1:], joint(0)]))) == T
    assert marker_array_stamp_ns(serialize_message(MarkerArray())) is None  # empty: nobody tracked


def test_bytes_that_are_not_a_plain_cdr_marker_array_are_unstamped():
    data = serialize_message(MarkerArray(markers=[Marker(action=Marker.DELETEALL), joint(0)]))
    assert marker_array_stamp_ns(data[:60]) is None  # truncated within the DELETEALL marker
    assert marker_array_stamp_ns(b"") is None and marker_array_stamp_ns(b"\x00\x01\x00\x00") is None
    assert marker_array_stamp_ns(b"\x00\x07" + data[2:]) is None  # XCDR2: another layout
    bad = bytearray(data)
    struct.pack_into("<I", bad, 8 + 8, 2**31)  # the DELETEALL's frame_id length: past the end
    assert marker_array_stamp_ns(bytes(bad)) is None


def test_big_endian_cdr():
    frame = b"cam\x00"
    body = struct.pack(">IiII", 1, 12, 5, len(frame)) + frame + struct.pack(">I", 1) + b"\x00" + b"\x00" * 3
    body += struct.pack(">3i", 7, 2, 0)
    assert marker_array_stamp_ns(b"\x00\x00\x00\x00" + body) == 12_000_000_005
