"""What the live source tells the outputs: the exact header stamp of the frame taken (outputs carry the image's
stamp, to the ns, at epoch times too), and a warning when the skeleton markers are in another frame than the images.
Callbacks fed directly on a real node (no graph traffic)."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest

pytest.importorskip("rclpy", reason="the ROS 2 Jazzy wheels are not installed")

from ros_support import DOMAIN_ID, listener_node

from ocular_skill.types import CameraIntrinsics

pytestmark = pytest.mark.ros

MS = 1_000_000
EPOCH = 1_766_042_200 * 1_000_000_000  # a camera on the system clock
K = CameraIntrinsics(fx=60.0, fy=61.0, cx=31.5, cy=23.5, width=8, height=6)


@pytest.fixture
def source() -> Iterator[Any]:
    from ocular_skill.config import OcularConfig
    from ocular_skill.ros.source import RosFrameSource

    with listener_node("ocular_test_source_outputs") as (_ctx, node, _executor):
        s = RosFrameSource(OcularConfig())
        s.attach(node)
        try:
            yield s
        finally:
            s.detach()


def feed(source: Any, stamp_ns: int, frame_id: str = "rgb_camera_link") -> None:
    from ocular_skill.messages import camera_info_message, color_message, depth_message, python_message_class

    f, rng = python_message_class, np.random.default_rng(stamp_ns % 1000)
    source._on_camera_info(camera_info_message(f, K, stamp_ns, frame_id))
    source._on_depth(depth_message(f, rng.uniform(0.5, 2.0, (6, 8)).astype(np.float32), stamp_ns, frame_id))
    source._on_color(color_message(f, rng.integers(0, 256, (6, 8, 3), dtype=np.uint8), stamp_ns, frame_id))


def test_output_headers_carry_the_images_exact_stamp(source):
    """The reviewer's case: stamped from float seconds, 29 of 29 output headers at epoch times differed from the
    image's by up to ~120 ns, so an exact-time synchroniser never matched them with the camera's images."""
    from ocular_skill.ros.publisher import RosResultPublisher

    publisher = RosResultPublisher()
    publisher.exact_ns = source.stamp_ns_of
    stamps = [EPOCH + i * 33_333_333 + 7 for i in range(12)]
    wrong = rounded = 0
    for s in stamps:
        feed(source, s)
        frame, _ = source.latest()
        if frame is None:
            continue
        h = publisher._header(frame.stamp)
        exact = {x / 1e9: x for x in stamps}[frame.stamp]  # frame.stamp is the header stamp / 1e9
        wrong += h.stamp.sec * 10**9 + h.stamp.nanosec != exact
        rounded += round(frame.stamp * 1e9) != exact
    assert source.frames >= 10 and wrong == 0
    assert rounded > 0  # float seconds alone would not do
    assert source.stamp_ns_of(12345.0) is None  # not a frame's: the publisher rounds the float as before


def test_the_skill_stamps_its_outputs_from_the_source(tmp_path):
    import rclpy
    from rclpy.parameter import Parameter

    from ocular_skill.ros.node import OcularNode

    ctx = rclpy.context.Context()
    rclpy.init(context=ctx, domain_id=DOMAIN_ID)
    try:
        node = OcularNode(context=ctx, autostart=False,
                          parameter_overrides=[Parameter("store.directory", value=str(tmp_path / "objects"))])
        node.trigger_configure()
        assert node.error is None, node.error
        assert node.skill.publisher.exact_ns == node.skill.source.stamp_ns_of
        node.close()
    finally:
        rclpy.try_shutdown(context=ctx)


def _markers(stamp_ns: int, frame_id: str) -> Any:
    from robust_scene import person

    from ocular_skill.messages import python_message_class
    from ocular_skill.messages.skeletons import marker_array_message

    return marker_array_message(python_message_class, [person(1.2, stamp_ns / 1e9)], stamp_ns, frame_id)


@pytest.mark.parametrize(("marker_frame", "warned"), [
    ("depth_camera_link", True), ("rgb_camera_link", False), ("k4a/rgb_camera_link", False)],
    ids=["azure-depth-frame", "same", "tf-prefix"])
def test_markers_in_another_frame_than_the_images_warn_once(source, capfd, marker_frame, warned):
    for i in range(3):
        feed(source, EPOCH + i * 33 * MS)
        source._add_markers(_markers(EPOCH + i * 33 * MS, marker_frame), EPOCH + i * 33 * MS)
    err = capfd.readouterr().err
    assert err.count("skeleton markers are in frame") == (1 if warned else 0), err
    if warned:
        assert f"'{marker_frame}', the images in 'rgb_camera_link'" in err
