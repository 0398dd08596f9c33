"""Skeleton adapters fed the values a tracker (or a broken publisher) emits besides a person: NaN or infinite joints
(a lost joint) and absurd magnitudes; each is handled with a clear outcome and no numpy RuntimeWarning."""

from __future__ import annotations

import warnings
from collections.abc import Iterator
from contextlib import contextmanager

import numpy as np
import pytest
from test_skeleton import NITE_NAMES, PERSON, assert_person, k4abt_positions, kinect_positions, to_ros_body

from ocular_skill.perception.skeleton import from_k4abt, from_kinect_v1, from_nite, from_tf_frames
from ocular_skill.perception.skeleton_formats import K4ABT_JOINTS, KINECT_V1_JOINTS

NON_FINITE = (float("nan"), float("inf"), -float("inf"))


@contextmanager
def no_warning() -> Iterator[None]:
    """Fail on any warning (a RuntimeWarning of numpy escaping into the node's log)."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        yield


@pytest.mark.parametrize("bad", NON_FINITE)
@pytest.mark.parametrize("frame", ["optical", "ros_body"])
def test_a_non_finite_k4abt_joint_is_left_out_and_the_rest_kept(bad, frame):
    """A tracker's NaN / inf for a lost joint: that joint is untracked (like (0, 0, 0)), the body keeps the others;
    an inf times a zero of the axis change was NaN with 'invalid value encountered in matmul'."""
    p = k4abt_positions(frame)
    p[K4ABT_JOINTS.index("HAND_LEFT"), 1] = bad
    with no_warning():
        sk = from_k4abt(p, 1.0, body_id=2, frame=frame)
    others = [n for n in PERSON if n != "left_hand"]
    assert set(sk.joints) == set(others) and set(sk.confidence) == set(others)
    assert_person(sk, others)


@pytest.mark.parametrize("bad", NON_FINITE)
def test_every_adapter_leaves_non_finite_joints_out(bad):
    nite = {n: PERSON[n] for n in NITE_NAMES} | {"left_hand": (0.28, bad, 2.0)}
    kinect = kinect_positions()
    kinect[KINECT_V1_JOINTS.index("HandLeft")] = (bad, 0.1, 2.0)
    tf = {f"{n}_1": to_ros_body(PERSON[n]) for n in NITE_NAMES} | {"left_hand_1": (2.0, bad, 0.1)}
    with no_warning():
        got = [from_nite(nite, None, 0.0), from_kinect_v1(kinect, 0.0),
               from_tf_frames(tf, 0.0, parent_convention="ros_body")[0]]
    for sk in got:
        assert "left_hand" not in sk.joints and "right_hand" in sk.joints
        assert all(np.all(np.isfinite(v)) for v in sk.joints.values())


def test_a_body_of_only_non_finite_joints_has_no_joint():
    p = np.full((32, 3), np.inf)
    p[::2, 0] = np.nan
    with no_warning():
        sk = from_k4abt(p, 0.0, body_id=1)
    assert sk.joints == {} and sk.confidence == {}


@pytest.mark.ros
@pytest.mark.parametrize("bad", NON_FINITE)
def test_an_azure_kinect_marker_with_a_non_finite_position_is_an_untracked_joint(bad):
    """The node's path: a MarkerArray whose hand markers are NaN / inf gives the body without those joints."""
    pytest.importorskip("visualization_msgs.msg", reason="the ROS 2 Jazzy message wheels are not installed")
    from ocular_skill.messages import marker_array_message, python_message_class, skeletons_from_markers
    from ocular_skill.types import Skeleton

    joints = {n: np.array(v) for n, v in PERSON.items()}
    joints["left_hand"] = np.array([0.28, 0.12, bad])
    joints["right_hand"] = np.array([bad, bad, bad])
    msg = marker_array_message(python_message_class, [Skeleton(joints=joints, user_id=4)], 5, "depth_camera_link")
    with no_warning():
        (sk,) = skeletons_from_markers(msg).skeletons
    assert sk.user_id == 4 and not {"left_hand", "right_hand"} & set(sk.joints)
    assert_person(sk, [n for n in PERSON if not n.endswith("_hand")])
