"""The replay bag built from real public data (UTKinect joints + PCL Kinect frames) reads back intact."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from ocular_skill.bag.reader import BagReader, bag_info
from ocular_skill.evaluation.datasets.realbag import PCL_FRAMES, build_real_bag
from ocular_skill.evaluation.datasets.utkinect import frame_index, read_action_labels, read_utkinect


@pytest.mark.shared_data
@pytest.mark.parametrize(("storage", "skeleton_format"), [("mcap", "markers"), ("sqlite3", "tf_openni")])
def test_real_bag_round_trip(tmp_path, shared_data, storage, skeleton_format):
    joints_file = shared_data.path("utkinect", "joints_s01_e01.txt")
    tiff = shared_data.path("pcl", "grabber_sequences", "tiff")
    path = build_real_bag(
        tmp_path / "real", shared_data.root, sequence="s01_e01", storage=storage, skeleton_format=skeleton_format
    )
    start, end = read_action_labels(shared_data.path("utkinect", "actionLabel.txt"))["s01_e01"]["push"]
    rows = {frame_index(s): s for s in read_utkinect(joints_file)}
    segment = sorted(i for i in rows if start - 30 <= i <= end + 30)  # pad_s = 1.0 at 30 Hz
    indices = list(range(segment[0], segment[-1] + 1))

    info = bag_info(path)
    assert info["storage"] == storage
    assert info["topics"]["/camera/color/image_raw"]["count"] == len(indices)
    assert "do not show the same scene" in info["custom_data"]["ocular.source"]

    reader = BagReader(path)
    frames = list(reader.frames())
    assert reader.skipped == {}
    assert [round(f.frame.stamp * 30) for f in frames] == indices

    raw_depth = [cv2.imread(str(tiff / f"{n}_depth.tiff"), cv2.IMREAD_UNCHANGED) for n in PCL_FRAMES]
    raw_rgb = [cv2.cvtColor(cv2.imread(str(tiff / f"{n}_rgb.tiff")), cv2.COLOR_BGR2RGB) for n in PCL_FRAMES]
    for n, (index, f) in enumerate(zip(indices, frames, strict=True)):
        k = f.frame.intrinsics
        assert (k.fx, k.fy, k.cx, k.cy, k.width, k.height) == (525.0, 525.0, 320.0, 240.0, 640, 480)
        depth = f.frame.depth
        assert depth.dtype == np.float32 and depth.shape == (480, 640)
        valid = depth > 0
        assert 0.8 < valid.mean() < 0.95  # real Kinect holes (~12 % of these frames)
        assert 0.4 < depth[valid].min() < depth[valid].max() < 4.0
        assert 0.7 < np.median(depth[valid]) < 1.1
        np.testing.assert_allclose(depth, raw_depth[n % 3].astype(np.float32) * 0.001, atol=1e-6)  # mm -> m
        np.testing.assert_array_equal(f.frame.color, raw_rgb[n % 3])

        row = max(i for i in rows if i <= index)  # the newest real skeleton row at or before the frame
        want = rows[row]
        assert f.skeleton is not None and f.skeleton.stamp == pytest.approx(row / 30, abs=1e-9)
        assert set(f.skeleton.joints) == set(want.joints)
        for name, xyz in want.joints.items():
            np.testing.assert_allclose(f.skeleton.joints[name], xyz, atol=1e-6, err_msg=f"frame {index} {name}")
        assert f.truth.object is None
        assert f.truth.gesture == ("learn" if start <= index <= end else "none")

    # the geometry is a real person's: bone lengths of the first frame are plausible
    s = frames[0].skeleton.joints
    forearm = np.linalg.norm(s["right_elbow"] - s["right_wrist"])
    assert 0.15 < forearm < 0.4
