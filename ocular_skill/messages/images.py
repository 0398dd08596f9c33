"""``sensor_msgs/Image`` <-> numpy arrays: colour (rgb8/bgr8/rgba8/bgra8) and depth (16UC1 mm / 32FC1 m).

Reading works on any object with Image fields (``height``, ``width``, ``encoding``, ``is_bigendian``, ``step``,
``data``): ``rosbags``' numpy ``data`` and rclpy's ``array.array`` alike. Colour becomes HxWx3 RGB uint8, depth
HxW float32 metres (0 or NaN = no data). Writing: RGB -> ``rgb8``/``bgr8``; metres -> ``16UC1`` (NaN, <= 0 and
> 65.535 m stored as 0) or ``32FC1``.
"""

from __future__ import annotations

from typing import Any, Literal, NamedTuple

import numpy as np

from ocular_skill.messages.factory import header
from ocular_skill.messages.names import IMAGE, MessageError, MessageFactory
from ocular_skill.messages.stamps import header_ns

COLOR_ENCODINGS = ("rgb8", "bgr8", "rgba8", "bgra8")
"""Colour encodings read (the Azure Kinect driver's colour is ``bgra8``); written: rgb8 or bgr8."""
DEPTH_ENCODINGS = ("16UC1", "32FC1")
"""Depth encodings: 16UC1 millimetres, 32FC1 metres."""

ImageKind = Literal["colour", "depth"]


class ImageLayout(NamedTuple):
    """How an Image's buffer is laid out: its encoding, channels per pixel and channel dtype."""

    encoding: str
    channels: int
    dtype: np.dtype


def image_layout(msg: Any, kind: ImageKind) -> ImageLayout | None:
    """The layout of a supported ``kind`` encoding, or None when the encoding is not supported."""
    enc = str(msg.encoding)
    if kind == "colour":
        if enc in ("rgb8", "bgr8"):
            return ImageLayout(enc, 3, np.dtype(np.uint8))
        if enc in ("rgba8", "bgra8"):
            return ImageLayout(enc, 4, np.dtype(np.uint8))
        return None
    if enc == "16UC1":
        return ImageLayout(enc, 1, np.dtype(">u2" if msg.is_bigendian else "<u2"))
    if enc == "32FC1":
        return ImageLayout(enc, 1, np.dtype(">f4" if msg.is_bigendian else "<f4"))
    return None


def unsupported_encoding(msg: Any, kind: ImageKind) -> str:
    """The reason text for an encoding :func:`image_layout` rejects."""
    supported = COLOR_ENCODINGS if kind == "colour" else DEPTH_ENCODINGS
    return f"unsupported {kind} encoding '{msg.encoding}'; supported: {', '.join(supported)}"


def image_problem(msg: Any, layout: ImageLayout) -> str | None:
    """Why the message's buffer cannot hold its image (size, step, data length), or None."""
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    n = len(msg.data)
    if h <= 0 or w <= 0:
        return f"image is {w}x{h}"
    px = layout.channels * layout.dtype.itemsize
    if step < w * px:
        return f"step {step} is less than width {w} x {px} bytes per pixel"
    if n != step * h:
        return f"data is {n} bytes, step {step} x height {h} = {step * h}"
    return None


def _pixels(msg: Any, layout: ImageLayout) -> np.ndarray:
    """The pixels as an (H, W, C) array of the layout's dtype (a view where possible; row padding dropped)."""
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    row = w * layout.channels * layout.dtype.itemsize
    raw = msg.data if isinstance(msg.data, np.ndarray) else np.frombuffer(msg.data, dtype=np.uint8)
    rows = raw.reshape(h, step)[:, :row]
    if step != row:
        rows = np.ascontiguousarray(rows)
    return rows.view(layout.dtype).reshape(h, w, layout.channels)


def color_array(msg: Any, layout: ImageLayout) -> np.ndarray:
    """HxWx3 RGB uint8 of a colour Image already checked with :func:`image_problem` (always a new array)."""
    a = _pixels(msg, layout)
    if layout.encoding in ("bgr8", "bgra8"):
        a = a[..., 2::-1]
    elif layout.channels == 4:
        a = a[..., :3]
    return np.array(a, order="C")  # one copy: never a view into the message's buffer


def depth_array(msg: Any, layout: ImageLayout) -> np.ndarray:
    """HxW float32 metres of a depth Image already checked with :func:`image_problem` (always a new array)."""
    a = _pixels(msg, layout)[..., 0]
    if layout.encoding == "16UC1":
        return a.astype(np.float32) * np.float32(0.001)
    return a.astype(np.float32)  # a copy, native byte order


def _checked(msg: Any, kind: ImageKind) -> ImageLayout:
    layout = image_layout(msg, kind)
    if layout is None:
        raise MessageError(unsupported_encoding(msg, kind), header_ns(msg))
    problem = image_problem(msg, layout)
    if problem is not None:
        raise MessageError(problem, header_ns(msg))
    return layout


def decode_color(msg: Any) -> np.ndarray:
    """A colour Image -> HxWx3 RGB uint8; :class:`MessageError` with the reason for a bad one."""
    return color_array(msg, _checked(msg, "colour"))


def decode_depth(msg: Any) -> np.ndarray:
    """A depth Image -> HxW float32 metres; :class:`MessageError` with the reason for a bad one."""
    return depth_array(msg, _checked(msg, "depth"))


# ------------------------------------------------------------------------------------------------ writing


def color_pixels(color: np.ndarray, encoding: str = "rgb8") -> np.ndarray:
    """HxWx3 uint8 RGB -> the pixel array of ``rgb8`` or ``bgr8``."""
    c = np.asarray(color)
    if c.ndim != 3 or c.shape[2] != 3 or c.dtype != np.uint8:
        raise ValueError(f"colour must be HxWx3 uint8 RGB, got {c.dtype} {c.shape}")
    if encoding == "bgr8":
        return c[..., ::-1]
    if encoding != "rgb8":
        raise ValueError(f"colour encoding must be rgb8 or bgr8, got {encoding!r}")
    return c


def depth_pixels(depth: np.ndarray, encoding: str = "16UC1") -> np.ndarray:
    """HxW metres -> ``16UC1`` millimetres (NaN, <= 0, > 65.535 m -> 0) or ``32FC1`` metres, little-endian."""
    d = np.asarray(depth, dtype=np.float32)
    if d.ndim != 2:
        raise ValueError(f"depth must be HxW metres, got shape {d.shape}")
    if encoding == "16UC1":
        mm = d * np.float32(1000.0)
        np.rint(mm, out=mm)
        with np.errstate(invalid="ignore"):
            np.copyto(mm, 0, where=~((mm > 0) & (mm <= 65535)))  # also NaN
        return mm.astype("<u2")
    if encoding == "32FC1":
        return d.astype("<f4")
    raise ValueError(f"depth encoding must be 16UC1 or 32FC1, got {encoding!r}")


def image_message(factory: MessageFactory, pixels: np.ndarray, encoding: str, stamp_ns: int, frame_id: str) -> Any:
    """A ``sensor_msgs/Image`` of an (H, W[, C]) array with the given encoding (no conversion)."""
    a = np.ascontiguousarray(pixels)
    h, w = a.shape[:2]
    return factory(IMAGE)(
        header=header(factory, stamp_ns, frame_id),
        height=h,
        width=w,
        encoding=encoding,
        is_bigendian=0,
        step=a.strides[0],
        data=a.reshape(-1).view(np.uint8),
    )


def color_message(
    factory: MessageFactory, color: np.ndarray, stamp_ns: int, frame_id: str, encoding: str = "rgb8"
) -> Any:
    """A colour ``sensor_msgs/Image`` of HxWx3 RGB uint8."""
    return image_message(factory, color_pixels(color, encoding), encoding, stamp_ns, frame_id)


def depth_message(
    factory: MessageFactory, depth: np.ndarray, stamp_ns: int, frame_id: str, encoding: str = "16UC1"
) -> Any:
    """A depth ``sensor_msgs/Image`` of HxW metres."""
    return image_message(factory, depth_pixels(depth, encoding), encoding, stamp_ns, frame_id)
