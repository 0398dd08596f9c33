"""A recorded CameraInfo with impossible intrinsics (fx 0): the bag reader skips the frames it would have described,
counted once per frame as ``CameraInfo invalid`` with the CameraInfo's stamp and reason, and reads the frames
after a good CameraInfo again (the node counts the same case per topic: tests/test_ros_source_camera_info.py)."""

from __future__ import annotations

import logging

import numpy as np

from ocular_skill.bag.reader import BagReader
from ocular_skill.bag.writer import BagWriter
from ocular_skill.messages import camera_info
from ocular_skill.messages.names import CAMERA_INFO
from ocular_skill.messages.pairing import SKIP_BAD_CAMERA_INFO
from ocular_skill.messages.stamps import stamp_to_ns
from ocular_skill.types import CameraIntrinsics

K = CameraIntrinsics(60.0, 60.0, 31.5, 23.5, 64, 48)


def test_frames_under_an_invalid_camera_info_are_skipped_and_counted(tmp_path, caplog) -> None:
    path = tmp_path / "bad_info"
    with BagWriter(path) as w:
        for i in range(6):
            t = 1.0 + i / 30
            if i in (0, 3):  # the first CameraInfo says fx = 0; the one at frame 3 is right
                ns = stamp_to_ns(t, "stamp")
                msg = camera_info.camera_info_message(w.factory, K, ns, w.frame_id)
                if i == 0:
                    k = list(msg.k)
                    k[0] = 0.0
                    msg.k = np.array(k)
                w.write_message(w.topics.camera_info, CAMERA_INFO, msg, ns)
            w.write_depth(np.full((48, 64), 1.5, np.float32), t)
            w.write_color(np.full((48, 64, 3), i, np.uint8), t)
    reader = BagReader(path, require_skeleton=False)
    with caplog.at_level(logging.WARNING):
        frames = list(reader.frames())
    assert [round(f.frame.stamp, 3) for f in frames] == [round(1.0 + i / 30, 3) for i in (3, 4, 5)]
    assert reader.skipped == {SKIP_BAD_CAMERA_INFO: 3}
    assert "CameraInfo stamped 1.000000000 s: camera intrinsics: focal lengths must be > 0, got fx=0.0" in caplog.text
