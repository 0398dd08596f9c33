"""rosbag2 reader/writer: round trips of every message type in MCAP and sqlite3, synchronisation rules, bad input."""

from __future__ import annotations

import itertools
import json
import logging
import math
import re
from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader

from ocular_skill.bag.common import BagError, BagTopics, typestore
from ocular_skill.bag.reader import BagReader, bag_info, k4abt_index
from ocular_skill.bag.writer import BagWriter, write_session
from ocular_skill.messages.names import MARKER_ARRAY, STRING, TF_MESSAGE
from ocular_skill.messages.pairing import (
    SKIP_COLOR_BACKWARDS,
    SKIP_COLOR_DATA,
    SKIP_COLOR_UNPAIRED,
    SKIP_DEPTH_BACKWARDS,
    SKIP_DEPTH_UNPAIRED,
    SKIP_NO_CAMERA_INFO,
    SKIP_SIZE_MISMATCH,
)
from ocular_skill.messages.skeletons import CONFIDENCE_TEXT
from ocular_skill.perception.skeleton_formats import K4ABT_JOINTS, REP155_LINKS, parse_tf_joint_frame
from ocular_skill.session import SessionFrame, Truth
from ocular_skill.types import JOINTS, CameraIntrinsics, RGBDFrame, Skeleton

W, H = 64, 48
K = CameraIntrinsics(fx=60.0, fy=61.0, cx=31.5, cy=23.5, width=W, height=H)
T = BagTopics()


def person(seed: int, user_id: int = 1, depth: float = 2.0, confidence: float | None = None) -> Skeleton:
    rng = np.random.default_rng(seed)
    joints = {name: rng.normal(scale=0.3, size=3) + (0.0, 0.0, depth) for name in JOINTS}
    conf = {name: confidence for name in JOINTS} if confidence is not None else {}
    return Skeleton(joints=joints, confidence=conf, stamp=0.0, user_id=user_id)


def frame(i: int, stamp: float, skeleton: Skeleton | None, truth: Truth | None) -> SessionFrame:
    rng = np.random.default_rng(100 + i)
    color = rng.integers(0, 256, (H, W, 3), dtype=np.uint8)
    depth = rng.uniform(0.4, 4.0, (H, W)).astype(np.float32)
    depth[0, :5] = 0.0
    depth[1, :3] = np.nan
    return SessionFrame(RGBDFrame(color, depth, K, stamp), skeleton, truth)


def session(n: int = 5) -> list[SessionFrame]:
    out = []
    for i in range(n):
        skeleton = person(i, user_id=7, confidence=0.5 if i % 2 else None) if i != 2 else None
        truth = None if i == 0 else Truth("mug", "learn") if i < 3 else Truth(None, "none") if i == 3 else None
        out.append(frame(i, 10.0 + i / 30.0, skeleton, truth))
    return out


def storage_file(path: Path) -> Path:
    (f,) = [p for p in path.iterdir() if p.suffix in (".mcap", ".db3")]
    return f


# ------------------------------------------------------------------------------------------------ round trips

COMBOS = list(
    itertools.product(("mcap", "sqlite3"), ("markers", "tf_openni", "tf_rep155"), ("rgb8", "bgr8"), ("16UC1", "32FC1"))
)


@pytest.mark.parametrize(("storage", "skeleton_format", "color_encoding", "depth_encoding"), COMBOS)
def test_round_trip(tmp_path, storage, skeleton_format, color_encoding, depth_encoding):
    frames = session()
    path = tmp_path / "bag"
    n = write_session(
        path,
        frames,
        storage=storage,
        skeleton_format=skeleton_format,
        color_encoding=color_encoding,
        depth_encoding=depth_encoding,
    )
    assert n == len(frames)
    reader = BagReader(path)
    got = list(reader.frames())
    assert reader.skipped == {}
    assert len(got) == len(frames)
    info = bag_info(path)
    assert info["storage"] == storage
    assert info["topics"][T.color]["count"] == len(frames)
    assert info["has_truth"]
    for want, have in zip(frames, got, strict=True):
        assert have.frame.stamp == pytest.approx(want.frame.stamp, abs=1e-9)
        assert have.frame.intrinsics == K
        assert have.frame.color.dtype == np.uint8
        np.testing.assert_array_equal(have.frame.color, want.frame.color)
        assert have.frame.depth.dtype == np.float32
        d = want.frame.depth
        valid = np.isfinite(d) & (d > 0)
        if depth_encoding == "16UC1":
            np.testing.assert_allclose(have.frame.depth[valid], np.rint(d[valid] * 1000) / 1000, atol=1e-6)
            assert np.all(have.frame.depth[~valid] == 0)
        else:
            np.testing.assert_array_equal(have.frame.depth, d)  # NaN in the same places
        assert have.truth == want.truth
        check_skeleton(want.skeleton, have.skeleton, skeleton_format, have.frame.stamp)


def check_skeleton(want: Skeleton | None, have: Skeleton | None, fmt: str, stamp: float) -> None:
    if want is None:
        if fmt == "markers":  # an empty MarkerArray says "nobody"; TF cannot, the previous skeleton stays
            assert have is None
        return
    assert have is not None
    assert have.user_id == want.user_id
    assert have.stamp == pytest.approx(stamp, abs=1e-9)
    if fmt == "tf_rep155":
        expected = {k: v for k, v in want.joints.items() if k != "neck" and not k.endswith("_hand")}
        expected["left_hand"], expected["right_hand"] = want.joints["left_wrist"], want.joints["right_wrist"]
    else:
        expected = want.joints
    assert set(have.joints) == set(expected)
    for name, xyz in expected.items():
        np.testing.assert_allclose(have.joints[name], xyz, atol=1e-12, err_msg=name)
    for name in have.joints:
        assert have.confidence[name] == (want.confidence.get(name, 1.0) if fmt == "markers" else 1.0)


def test_camera_info_on_change_is_reused_and_followed(tmp_path):
    frames = session(6)
    k2 = CameraIntrinsics(fx=70.0, fy=70.0, cx=30.0, cy=20.0, width=W, height=H)
    for f in frames[4:]:
        f.frame.intrinsics = k2
    write_session(tmp_path / "bag", frames, camera_info="on_change")
    assert bag_info(tmp_path / "bag")["topics"][T.camera_info]["count"] == 2
    got = list(BagReader(tmp_path / "bag").frames())
    assert [f.frame.intrinsics for f in got] == [K] * 4 + [k2] * 2


def test_marker_convention_matches_the_azure_kinect_driver(tmp_path):
    s = person(1, user_id=2, confidence=0.25)
    with BagWriter(tmp_path / "bag") as w:
        w.write(frame(0, 1.0, s, None))
    with AnyReader([tmp_path / "bag"], default_typestore=typestore()) as r:
        (conn,) = [c for c in r.connections if c.topic == T.skeleton]
        assert conn.msgtype == MARKER_ARRAY
        (msg,) = [r.deserialize(raw, conn.msgtype) for _, _, raw in r.messages([conn])]
    index = k4abt_index()
    assert index["left_hand"] == K4ABT_JOINTS.index("HAND_LEFT") == 8
    assert index["torso"] == K4ABT_JOINTS.index("SPINE_NAVEL")
    assert len(msg.markers) == len(JOINTS)
    by_id = {m.id: m for m in msg.markers}
    for name, xyz in s.joints.items():
        m = by_id[200 + index[name]]  # id = body_id * 100 + k4abt joint index
        assert m.type == 2 and m.action == 0  # SPHERE, ADD
        assert m.header.frame_id == "camera_color_optical_frame"
        assert (m.header.stamp.sec, m.header.stamp.nanosec) == (1, 0)
        np.testing.assert_array_equal([m.pose.position.x, m.pose.position.y, m.pose.position.z], xyz)
        assert m.text == f"{CONFIDENCE_TEXT}0.25"


def driver_marker_array(w: BagWriter, positions: dict[int, np.ndarray], stamp_ns: int, frame_id: str) -> object:
    """A MarkerArray as the Azure Kinect driver publishes it: 32 markers per body, no text, no confidence."""
    t = w.typestore.types
    template = w._marker_array([Skeleton({"head": np.ones(3)}, user_id=0)], stamp_ns).markers[0]
    markers = []
    for body, pos in positions.items():
        for j in range(len(K4ABT_JOINTS)):
            p = t["geometry_msgs/msg/Point"](x=float(pos[j, 0]), y=float(pos[j, 1]), z=float(pos[j, 2]))
            pose = t["geometry_msgs/msg/Pose"](position=p, orientation=template.pose.orientation)
            markers.append(
                type(template)(
                    **{
                        **template.__dict__,
                        "id": body * 100 + j,
                        "pose": pose,
                        "text": "",
                        "header": w.header(stamp_ns, frame_id),
                    }
                )
            )
    # a DELETEALL marker and an id outside the 32 joints must be ignored
    markers.append(type(template)(**{**template.__dict__, "id": 5, "action": 3}))
    markers.append(type(template)(**{**template.__dict__, "id": 199, "header": w.header(stamp_ns, frame_id)}))
    return t[MARKER_ARRAY](markers=markers)


def write_images(w: BagWriter, stamp: float, *, info: bool = True, color_stamp: float | None = None) -> None:
    f = frame(0, stamp, None, None).frame
    w.write_color(f.color, stamp if color_stamp is None else color_stamp)
    w.write_depth(f.depth, stamp)
    if info:
        w.write_camera_info(K, stamp)


def test_driver_style_markers_and_the_closest_person(tmp_path, caplog):
    rng = np.random.default_rng(3)
    near = rng.normal(scale=0.2, size=(32, 3)) + (0, 0, 1.5)
    far = rng.normal(scale=0.2, size=(32, 3)) + (0, 0, 3.0)
    with BagWriter(tmp_path / "bag") as w:
        write_images(w, 1.0)
        msg = driver_marker_array(w, {1: far, 4: near}, 1_000_000_000, "depth_camera_link")
        w.write_message(T.skeleton, MARKER_ARRAY, msg, 1_000_000_000)
    with caplog.at_level(logging.WARNING, logger="ocular_skill.bag.reader"):
        (got,) = list(BagReader(tmp_path / "bag").frames())
    assert "depth_camera_link" in caplog.text  # markers in another frame than the images: said once
    s = got.skeleton
    assert s.user_id == 4  # the nearer body, although body 1 comes first
    index = k4abt_index()
    for name, j in index.items():
        np.testing.assert_array_equal(s.joints[name], near[j])
        assert s.confidence[name] == 1.0  # the driver's markers carry no confidence
    (lowest,) = list(BagReader(tmp_path / "bag", person="lowest_id").frames())
    assert lowest.skeleton.user_id == 1


def test_millimetre_markers_are_an_error(tmp_path):
    with BagWriter(tmp_path / "bag") as w:
        write_images(w, 1.0)
        pos = np.full((32, 3), 1500.0)
        w.write_message(T.skeleton, MARKER_ARRAY, driver_marker_array(w, {1: pos}, 10**9, "x"), 10**9)
    with pytest.raises(BagError, match=r"/body_tracking_data at 1\.0+ s: body 1: .*millimetres"):
        list(BagReader(tmp_path / "bag").frames())


def test_rgba_bgra_big_endian_and_padded_rows_decode(tmp_path):
    f = frame(0, 1.0, None, None).frame
    mm = np.rint(np.nan_to_num(f.depth) * 1000).astype(np.uint16)
    cases = []
    with BagWriter(tmp_path / "bag", skeleton_format="tf_openni") as w:
        for i, enc in enumerate(("bgra8", "rgba8", "16BE", "padded")):
            ns = (i + 1) * 10**9
            if enc in ("bgra8", "rgba8"):
                rgba = np.concatenate([f.color, np.full((H, W, 1), 255, np.uint8)], axis=2)
                px = rgba[..., [2, 1, 0, 3]] if enc == "bgra8" else rgba
                w.write_message(T.color, "sensor_msgs/msg/Image", w.image_message(px, enc, ns), ns)
                w.write_depth(f.depth, ns / 1e9)
            elif enc == "16BE":
                w.write_color(f.color, ns / 1e9)
                msg = w.image_message(mm.astype(">u2"), "16UC1", ns)
                msg.is_bigendian = 1
                w.write_message(T.depth, "sensor_msgs/msg/Image", msg, ns)
            else:  # rows padded to a 256-byte step, as some drivers align them
                padded = np.zeros((H, 256), np.uint8)
                padded[:, : W * 3] = f.color.reshape(H, -1)
                msg = w.image_message(padded, "rgb8", ns)
                msg.width = W
                w.write_message(T.color, "sensor_msgs/msg/Image", msg, ns)
                w.write_depth(f.depth, ns / 1e9)
            w.write_camera_info(K, ns / 1e9)
            cases.append(enc)
    got = list(BagReader(tmp_path / "bag", require_skeleton=False).frames())
    assert len(got) == len(cases)
    for g in got:
        np.testing.assert_array_equal(g.frame.color, f.color)
        np.testing.assert_allclose(g.frame.depth, mm.astype(np.float32) / 1000, atol=1e-6)


# ------------------------------------------------------------------------------------------ synchronisation


def test_pairing_by_nearest_stamp_within_tolerance(tmp_path):
    f = frame(0, 0.0, None, None).frame
    with BagWriter(tmp_path / "bag") as w:
        w.write_camera_info(K, 0.0)
        for c in (1.0, 1.1, 1.2, 1.3, 1.31):
            w.write_color(f.color, c)
        for d in (1.015, 1.13, 1.2, 1.308):  # 15 ms: paired; 30 ms: not; 1.308 pairs with 1.31, not 1.3
            w.write_depth(f.depth, d)
        w.write_skeletons([], 0.0)
    reader = BagReader(tmp_path / "bag", pair_tolerance=0.02)
    got = list(reader.frames())
    assert [round(g.frame.stamp, 3) for g in got] == [1.0, 1.2, 1.31]
    assert reader.skipped == {SKIP_COLOR_UNPAIRED: 2, SKIP_DEPTH_UNPAIRED: 1}
    wide = BagReader(tmp_path / "bag", pair_tolerance=0.035)
    assert [round(g.frame.stamp, 3) for g in wide.frames()] == [1.0, 1.1, 1.2, 1.31]


def test_skeleton_is_the_nearest_earlier_never_a_future_one(tmp_path):
    a, b = person(1, user_id=1), person(2, user_id=2)
    with BagWriter(tmp_path / "bag") as w:
        for s in (1.0, 1.05, 1.1, 1.2, 1.8, 2.5):
            write_images(w, s)
        w.write_skeletons([a], 0.99)
        w.write_skeletons([b], 1.1)  # exactly at the 1.1 frame: that frame gets it
        w.write_skeletons([a], 1.11)  # 10 ms after the 1.1 frame: a future skeleton for it
        w.write_skeletons([], 2.0)  # nobody from 2.0 on
        w.write_truth(Truth("cup", "recognise"), 1.05)
        w.write_truth(None, 1.2)
    reader = BagReader(tmp_path / "bag", skeleton_max_age=0.5)
    got = {round(g.frame.stamp, 2): g for g in reader.frames()}
    assert [got[s].skeleton.user_id for s in (1.0, 1.05, 1.1, 1.2)] == [1, 1, 2, 1]
    assert got[1.2].skeleton.stamp == pytest.approx(1.11)
    assert got[1.8].skeleton is None  # the last sample (1.11) is 0.69 s old > skeleton_max_age
    assert got[2.5].skeleton is None  # the empty array at 2.0
    assert [got[s].truth for s in (1.0, 1.05, 1.1, 1.2, 2.5)] == [None, *[Truth("cup", "recognise")] * 2, None, None]
    older = BagReader(tmp_path / "bag", skeleton_max_age=1.0)
    assert {round(g.frame.stamp, 2): g.skeleton for g in older.frames()}[1.8].user_id == 1


def test_frames_with_stamps_going_backwards_are_skipped(tmp_path):
    f = frame(0, 0.0, None, None).frame
    with BagWriter(tmp_path / "bag") as w:
        w.write_skeletons([], 0.0)
        w.write_camera_info(K, 0.5)
        for i, s in enumerate((1.0, 1.1, 1.05, 1.1, 1.2)):  # received in this order (log time), stamped like this
            w.write_color(f.color, s, log_time=1.0 + i / 10)
            w.write_depth(f.depth, s, log_time=1.0 + i / 10)
    reader = BagReader(tmp_path / "bag")
    assert [round(g.frame.stamp, 2) for g in reader.frames()] == [1.0, 1.1, 1.2]
    assert reader.skipped == {SKIP_COLOR_BACKWARDS: 2, SKIP_DEPTH_BACKWARDS: 2}


def test_frames_before_the_first_camera_info_are_skipped(tmp_path, caplog):
    with BagWriter(tmp_path / "bag") as w:
        w.write_skeletons([], 0.0)
        for s in (1.0, 1.1, 1.2):
            write_images(w, s, info=s > 1.05)
    reader = BagReader(tmp_path / "bag")
    with caplog.at_level(logging.WARNING, logger="ocular_skill.bag.reader"):
        assert [round(g.frame.stamp, 2) for g in reader.frames()] == [1.1, 1.2]
    assert reader.skipped == {SKIP_NO_CAMERA_INFO: 1}
    assert "no CameraInfo yet" in caplog.text and "/camera/color/camera_info" in caplog.text
    with pytest.raises(BagError, match="no CameraInfo yet"):
        list(BagReader(tmp_path / "bag", strict=True).frames())


def test_no_frame_at_all_is_an_error_with_the_counts(tmp_path):
    with BagWriter(tmp_path / "bag") as w:
        w.write_skeletons([], 0.0)
        write_images(w, 1.0, color_stamp=1.03)  # depth 30 ms away, tolerance 20 ms
    reader = BagReader(tmp_path / "bag")
    with pytest.raises(BagError, match="no frame could be read"):
        list(reader.frames())
    assert reader.skipped == {SKIP_COLOR_UNPAIRED: 1, SKIP_DEPTH_UNPAIRED: 1}


# ------------------------------------------------------------------------------------------------ bad input


def test_missing_topic_lists_the_bag_topics(tmp_path):
    with BagWriter(tmp_path / "bag") as w:
        write_images(w, 1.0, info=False)
        w.write_skeletons([], 1.0)
    with pytest.raises(
        BagError,
        match=r"camera info topic '/camera/color/camera_info' is not in the bag.*topics: "
        r"/body_tracking_data .*/camera/color/image_raw \(sensor_msgs/msg/Image, 1\)",
    ):
        BagReader(tmp_path / "bag")
    with pytest.raises(BagError, match=r"did you mean '/camera/color/image_raw'"):
        BagReader(tmp_path / "bag", BagTopics(color="/camera/colour/image_raw"))


def test_missing_skeleton_is_an_error_unless_allowed(tmp_path):
    with BagWriter(tmp_path / "bag") as w:
        write_images(w, 1.0)
    with pytest.raises(BagError, match=r"no skeleton.*require_skeleton=False"):
        BagReader(tmp_path / "bag")
    (got,) = list(BagReader(tmp_path / "bag", require_skeleton=False).frames())
    assert got.skeleton is None and got.truth is None


def test_size_mismatch_is_skipped(tmp_path):
    f = frame(0, 0.0, None, None).frame
    with BagWriter(tmp_path / "bag") as w:
        w.write_skeletons([], 0.0)
        write_images(w, 1.0)
        w.write_color(f.color, 1.1)
        w.write_depth(f.depth[: H // 2, : W // 2], 1.1)
        w.write_camera_info(K, 1.1)
    reader = BagReader(tmp_path / "bag")
    assert [round(g.frame.stamp, 2) for g in reader.frames()] == [1.0]
    assert reader.skipped == {SKIP_SIZE_MISMATCH: 1}


def test_unsupported_encoding_names_bag_topic_stamp(tmp_path):
    f = frame(0, 0.0, None, None).frame
    with BagWriter(tmp_path / "bag") as w:
        w.write_skeletons([], 0.0)
        w.write_message(T.color, "sensor_msgs/msg/Image", w.image_message(f.color[..., :2], "yuv422", 2 * 10**9), 0)
        w.write_depth(f.depth, 2.0)
        w.write_camera_info(K, 2.0)
    with pytest.raises(BagError) as err:
        list(BagReader(tmp_path / "bag").frames())
    msg = str(err.value)
    assert str(tmp_path / "bag") in msg and T.color in msg and "2.000000000 s" in msg
    assert "'yuv422'" in msg and "rgb8, bgr8" in msg


def test_truncated_image_data_is_skipped(tmp_path):
    f = frame(0, 0.0, None, None).frame
    with BagWriter(tmp_path / "bag") as w:
        w.write_skeletons([], 0.0)
        write_images(w, 1.0)
        msg = w.image_message(f.color, "rgb8", 1_100_000_000)
        msg.data = msg.data[: len(msg.data) // 2]
        w.write_message(T.color, "sensor_msgs/msg/Image", msg, 1_100_000_000)
        w.write_depth(f.depth, 1.1)
        w.write_camera_info(K, 1.1)
    reader = BagReader(tmp_path / "bag")
    assert [round(g.frame.stamp, 2) for g in reader.frames()] == [1.0]
    assert reader.skipped == {SKIP_COLOR_DATA: 1, SKIP_DEPTH_UNPAIRED: 1}


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
@pytest.mark.parametrize("damage", ["random", "truncated"])
def test_corrupt_or_truncated_file_names_the_file(tmp_path, storage, damage):
    write_session(tmp_path / "bag", session(8), storage=storage)
    f = storage_file(tmp_path / "bag")
    data = f.read_bytes()
    if damage == "random":
        f.write_bytes(np.random.default_rng(0).integers(0, 256, len(data), dtype=np.uint8).tobytes())
    else:
        f.write_bytes(data[: len(data) // 2])
    with pytest.raises(BagError, match=re.escape(str(f))):
        list(BagReader(tmp_path / "bag").frames())
    with pytest.raises(BagError, match=re.escape(str(f))):
        bag_info(tmp_path / "bag")


def test_not_a_bag(tmp_path):
    with pytest.raises(BagError, match="no such bag"):
        BagReader(tmp_path / "nothing")
    (tmp_path / "x.mcap").write_bytes(b"not an mcap file at all")
    with pytest.raises(BagError, match=re.escape(str(tmp_path / "x.mcap"))):
        BagReader(tmp_path / "x.mcap")


@pytest.mark.parametrize(
    ("payload", "error"),
    [
        ("{not json", "not JSON"),
        ('{"objekt": "mug", "gesture": "learn"}', "unknown ground-truth key 'objekt' \\(did you mean 'object'\\?\\)"),
        ('{"object": "mug"}', "lacks 'gesture'"),
        ('{"object": "mug", "gesture": "wave"}', "gesture must be one of learn, recognise, none"),
        ('{"object": 3, "gesture": "none"}', "object must be a non-empty string or null"),
        ('["mug"]', "JSON object or null"),
    ],
)
def test_invalid_truth_is_an_error(tmp_path, payload, error):
    with BagWriter(tmp_path / "bag") as w:
        write_images(w, 1.0)
        w.write_skeletons([], 1.0)
        w.write_message(T.truth, STRING, w.typestore.types[STRING](data=payload), 10**9)
    with pytest.raises(BagError, match=f"/ocular/ground_truth at 1.000000000 s: .*{error}"):
        list(BagReader(tmp_path / "bag").frames())


def test_truth_payload_is_the_documented_json(tmp_path):
    write_session(tmp_path / "bag", session(5))
    with AnyReader([tmp_path / "bag"], default_typestore=typestore()) as r:
        conns = [c for c in r.connections if c.topic == T.truth]
        payloads = [(t, r.deserialize(raw, STRING).data) for _, t, raw in r.messages(conns)]
    # frame 0 has no truth and none was written before it; later frames without one get null
    assert [json.loads(p) for _, p in payloads] == [
        {"object": "mug", "gesture": "learn"},
        {"object": "mug", "gesture": "learn"},
        {"object": None, "gesture": "none"},
        None,
    ]
    assert [t for t, _ in payloads] == [round((10 + i / 30) * 1e9) for i in range(1, 5)]


def test_strict_turns_skips_into_errors(tmp_path):
    f = frame(0, 0.0, None, None).frame
    with BagWriter(tmp_path / "bag") as w:
        w.write_skeletons([], 0.0)
        w.write_camera_info(K, 0.5)
        for i, s in enumerate((1.0, 0.9)):
            w.write_color(f.color, s, log_time=1.0 + i)
            w.write_depth(f.depth, s, log_time=1.0 + i)
    with pytest.raises(BagError, match=r"/camera/color/image_raw at 0\.90+ s: colour: header stamp went backwards"):
        list(BagReader(tmp_path / "bag", strict=True).frames())


def test_writer_rejects_bad_use(tmp_path):
    frames = session(3)
    with pytest.raises(BagError, match="not after the previous frame"), BagWriter(tmp_path / "a") as w:
        w.write(frames[1])
        w.write(frames[0])
    assert [round(f.frame.stamp, 4) for f in BagReader(tmp_path / "a").frames()] == [round(frames[1].frame.stamp, 4)]
    with pytest.raises(BagError, match="exists already"):
        write_session(tmp_path / "a", frames)
    with pytest.raises(ValueError, match="skeleton_format must be one of markers, tf_openni, tf_rep155"):
        BagWriter(tmp_path / "b", skeleton_format="markerz")
    with pytest.raises(ValueError, match="frame stamp must be finite, >= 0"), BagWriter(tmp_path / "c") as w:
        w.write(frame(0, -1.0, None, None))
    odd = Skeleton({"left_paw": np.ones(3)}, user_id=1)
    with pytest.raises(ValueError, match="'left_paw' has no K4ABT counterpart"), BagWriter(tmp_path / "d") as w:
        w.write_skeletons([odd], 1.0)


# ----------------------------------------------------------------------------------------------------- TF


def tf_message(w: BagWriter, items: list[tuple[str, str, float, tuple, tuple]]) -> object:
    t = w.typestore.types
    out = []
    for parent, child, stamp, xyz, q in items:
        out.append(
            t["geometry_msgs/msg/TransformStamped"](
                header=w.header(round(stamp * 1e9), parent),
                child_frame_id=child,
                transform=t["geometry_msgs/msg/Transform"](
                    translation=t["geometry_msgs/msg/Vector3"](x=xyz[0], y=xyz[1], z=xyz[2]),
                    rotation=t["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3]),
                ),
            )
        )
    return t[TF_MESSAGE](transforms=out)


ID = (0.0, 0.0, 0.0, 1.0)


def test_openni_tracker_tf_in_a_ros_body_frame(tmp_path):
    """openni_tracker: one TFMessage per joint, each with its own now() stamp, parent openni_depth_frame (x fwd)."""
    s = person(5, user_id=1)
    with BagWriter(tmp_path / "bag") as w:
        write_images(w, 1.0)
        for i, (name, (x, y, z)) in enumerate(s.joints.items()):
            stamp = 0.99 + i * 1e-4  # 17 joints within 1.7 ms
            msg = tf_message(w, [("openni_depth_frame", f"/{name}_1", stamp, (z, -x, -y), ID)])
            w.write_message(T.tf, TF_MESSAGE, msg, round(stamp * 1e9))
        w.write_message(T.tf, TF_MESSAGE, tf_message(w, [("map", "base_link", 0.99, (1, 2, 3), ID)]), 990_000_000)
    reader = BagReader(tmp_path / "bag")
    assert reader.skeleton_source == "tf"
    (got,) = list(reader.frames())
    assert got.skeleton.user_id == 1
    assert got.skeleton.stamp == pytest.approx(0.99 + 16e-4)  # the newest joint of the group
    for name, xyz in s.joints.items():
        np.testing.assert_allclose(got.skeleton.joints[name], xyz, atol=1e-12)
    (swapped,) = list(BagReader(tmp_path / "bag", tf_swap_left_right=True).frames())
    np.testing.assert_allclose(swapped.skeleton.joints["right_hand"], s.joints["left_hand"], atol=1e-12)


def test_rep155_chain_is_composed_into_the_image_frame(tmp_path):
    """ROS4HRI: camera optical frame <- body_<id> (rotated, translated) <- joint links; ids are strings."""
    half = math.sqrt(0.5)
    rot_z90 = (0.0, 0.0, half, half)  # body frame turned 90 degrees about z
    with BagWriter(tmp_path / "bag") as w:
        write_images(w, 1.0)
        items = [("camera_color_optical_frame", "body_abcde", 1.0, (0.1, 0.2, 2.0), rot_z90)]
        items += [("body_abcde", "l_wrist_abcde", 1.0, (0.3, 0.0, 0.0), ID)]  # x of body = y of camera
        items += [("body_abcde", "head_abcde", 1.0, (0.0, -0.5, 0.0), ID)]
        items += [("body_abcde", "l_y_shoulder_abcde", 1.0, (9.0, 9.0, 9.0), ID)]  # not a joint frame: ignored
        w.write_message(T.tf, TF_MESSAGE, tf_message(w, items), 10**9)
    (got,) = list(BagReader(tmp_path / "bag").frames())
    j = got.skeleton.joints
    assert set(j) == {"left_wrist", "left_hand", "head"}
    np.testing.assert_allclose(j["left_wrist"], (0.1, 0.5, 2.0), atol=1e-12)
    np.testing.assert_allclose(j["left_hand"], j["left_wrist"])
    np.testing.assert_allclose(j["head"], (0.6, 0.2, 2.0), atol=1e-12)


def test_tf_joint_frames_on_another_branch_of_the_image_frame(tmp_path):
    """camera_link (REP-103) is the parent of both the optical frame and openni_depth_frame."""
    q_optical = (-0.5, 0.5, -0.5, 0.5)  # the standard camera_link -> *_optical_frame rotation
    with BagWriter(tmp_path / "bag") as w:
        write_images(w, 1.0)
        items = [("camera_link", "camera_color_optical_frame", 1.0, (0.0, -0.02, 0.0), q_optical)]
        items += [("camera_link", "openni_depth_frame", 1.0, (0.0, 0.0, 0.0), ID)]
        items += [("openni_depth_frame", "right_hand_2", 1.0, (2.0, 0.1, 0.3), ID)]  # 2 m ahead, 0.1 left, 0.3 up
        w.write_message(T.tf, TF_MESSAGE, tf_message(w, items), 10**9)
    (got,) = list(BagReader(tmp_path / "bag").frames())
    # optical: x right = -(y left - camera offset), y down = -z up, z forward = x
    np.testing.assert_allclose(got.skeleton.joints["right_hand"], (-0.12, -0.3, 2.0), atol=1e-12)


def test_rep155_links_and_k4abt_index_agree_with_the_skeleton_adapters():
    for canonical, link in REP155_LINKS.items():
        assert parse_tf_joint_frame(f"{link}_xyz") == (canonical, "xyz")
    index = k4abt_index()
    assert set(index) == set(JOINTS)
    assert {K4ABT_JOINTS[i] for i in index.values()} >= {"HEAD", "NECK", "HAND_RIGHT", "FOOT_LEFT", "SPINE_NAVEL"}


def test_replay_takes_topic_names_and_the_sync_config(tmp_path, capsys):
    """`ocular replay --color-topic ...` reads a bag with other topic names; config.sync sets the pairing tolerance."""
    from ocular_skill.cli import main

    topics = BagTopics(color="/k4a/rgb/image_raw", depth="/k4a/depth_to_rgb/image_raw",
                       camera_info="/k4a/rgb/camera_info", skeleton="/k4a/body_tracking_data")
    f = frame(0, 0.0, None, None).frame
    with BagWriter(tmp_path / "bag", topics) as w:
        for i in range(4):
            s = 1.0 + i / 10
            w.write_color(f.color, s)
            w.write_depth(f.depth, s + 0.03)  # 30 ms after its colour: beyond the default 20 ms
            w.write_camera_info(K, s)
            w.write_skeletons([], s)
    options = ["--color-topic", topics.color, "--depth-topic", topics.depth, "--camera-info-topic",
               topics.camera_info, "--skeleton-topic", topics.skeleton, "--quiet"]
    assert main(["replay", str(tmp_path / "bag"), "--quiet"]) == 2
    assert "colour topic '/camera/color/image_raw' is not in the bag" in capsys.readouterr().err
    assert main(["replay", str(tmp_path / "bag"), *options]) == 2
    assert "no frame could be read" in capsys.readouterr().err
    config = tmp_path / "sync.yaml"
    config.write_text("sync:\n  pair_tolerance: 0.035\n")
    assert main(["replay", str(tmp_path / "bag"), *options, "--config", str(config)]) == 0
    assert "Replayed 4 frames" in capsys.readouterr().out
    assert main(["replay", str(tmp_path / "bag"), "--color-topic", "rgb"]) == 2
    assert "--color-topic must be an absolute topic name" in capsys.readouterr().err


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_zstd_compressed_bags_read_back_identically_and_are_smaller(tmp_path, storage):
    """`ocular synth`'s default: MCAP chunks (sqlite3: messages) compressed with zstd, a format ros2 bag reads."""
    frames = session(6)
    for i, f in enumerate(frames):  # compressible images, as rendered or real ones are (random pixels are not)
        f.frame.color[:] = i
        f.frame.depth[:] = 1.0 + i / 10
    write_session(tmp_path / "plain", frames, storage=storage)
    write_session(tmp_path / "zstd", frames, storage=storage, compression="zstd")
    plain, packed = (sum(p.stat().st_size for p in (tmp_path / n).iterdir()) for n in ("plain", "zstd"))
    assert packed < plain / 3
    got = list(BagReader(tmp_path / "zstd").frames())
    assert [g.frame.stamp for g in got] == pytest.approx([f.frame.stamp for f in frames], abs=1e-9)
    for want, have in zip(frames, got, strict=True):
        np.testing.assert_array_equal(have.frame.color, want.frame.color)
        assert have.truth == want.truth
        assert (have.skeleton and have.skeleton.user_id) == (want.skeleton and want.skeleton.user_id)
    if storage == "mcap":  # an independent MCAP reader sees zstd chunks and the same messages
        from mcap.records import Chunk
        from mcap.stream_reader import StreamReader

        with storage_file(tmp_path / "zstd").open("rb") as fh:
            records = list(StreamReader(fh, emit_chunks=True, validate_crcs=True).records)
        chunks = [r for r in records if isinstance(r, Chunk)]
        assert chunks and {c.compression for c in chunks} == {"zstd"}
