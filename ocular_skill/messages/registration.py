"""Whether depth is registered to colour, told by the images' ``frame_id``: pairing reads depth pixel for pixel with
colour, which holds only for depth registered (aligned) to the colour camera, in its optical frame."""

from __future__ import annotations


def frame_name(frame: str) -> str:
    """The frame without a ``tf_prefix/`` (as :func:`ocular_skill.bag.tf.frame_name`; messages do not import bag)."""
    return frame.rsplit("/", 1)[-1]


def unregistered_depth(color_frame: str, depth_frame: str) -> str | None:
    """The warning for depth images in another frame than the colour images (a ``tf_prefix/`` ignored), None when
    they are in the same one or either frame is unnamed (a synthetic source).

    A warning, not a skip: sizes that differ are already refused (``SKIP_SIZE_MISMATCH``), and a driver may name the
    frame of a registered depth image its own way; but the usual cause is a depth topic that is not the registered
    one (a RealSense with ``align_depth`` off, both streams at 640x480), whose pixels are a few cm off colour's."""
    if not color_frame or not depth_frame or frame_name(color_frame) == frame_name(depth_frame):
        return None
    return (f"depth images are in frame '{depth_frame}', colour images in '{color_frame}': depth must be registered "
            "to colour, pixel for pixel (RealSense: aligned_depth_to_color/image_raw with align_depth on; Azure "
            "Kinect: depth_to_rgb/image_raw); paired anyway, the 3D ROI and shape features would read depth from "
            "the wrong pixels if it is not")
