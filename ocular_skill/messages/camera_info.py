"""``sensor_msgs/CameraInfo`` <-> :class:`~ocular_skill.types.CameraIntrinsics`.

Read: ``k``, ``width``, ``height`` (distortion is ignored: registered depth drivers publish rectified-enough
images). Written: a pinhole camera without distortion (``plumb_bob``, zero coefficients).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ocular_skill.messages.factory import header
from ocular_skill.messages.names import CAMERA_INFO, MessageError, MessageFactory
from ocular_skill.messages.stamps import header_ns
from ocular_skill.types import CameraIntrinsics


def intrinsics_or_reason(msg: Any) -> CameraIntrinsics | str:
    """The intrinsics of a CameraInfo, or the reason they are invalid (for callers that count bad ones)."""
    try:
        k = np.asarray(msg.k, dtype=float)
        if k.shape != (9,) or not np.all(np.isfinite(k)):
            return f"k must be 9 finite numbers, got {k.tolist()}"
        return CameraIntrinsics.from_matrix(k, int(msg.width), int(msg.height))
    except ValueError as exc:
        return str(exc)


def intrinsics_from_camera_info(msg: Any) -> CameraIntrinsics:
    """The intrinsics of a CameraInfo; :class:`MessageError` with the reason when they are invalid."""
    got = intrinsics_or_reason(msg)
    if isinstance(got, str):
        raise MessageError(f"CameraInfo invalid: {got}", header_ns(msg))
    return got


def camera_info_message(factory: MessageFactory, intrinsics: CameraIntrinsics, stamp_ns: int, frame_id: str) -> Any:
    """A ``sensor_msgs/CameraInfo`` of a distortion-free pinhole camera."""
    k = intrinsics
    return factory(CAMERA_INFO)(
        header=header(factory, stamp_ns, frame_id),
        height=k.height,
        width=k.width,
        distortion_model="plumb_bob",
        d=np.zeros(5),
        k=np.array([k.fx, 0.0, k.cx, 0.0, k.fy, k.cy, 0.0, 0.0, 1.0]),
        r=np.eye(3).reshape(-1),
        p=np.array([k.fx, 0.0, k.cx, 0.0, 0.0, k.fy, k.cy, 0.0, 0.0, 0.0, 1.0, 0.0]),
        binning_x=0,
        binning_y=0,
        roi=factory("sensor_msgs/msg/RegionOfInterest")(x_offset=0, y_offset=0, height=0, width=0, do_rectify=False),
    )
