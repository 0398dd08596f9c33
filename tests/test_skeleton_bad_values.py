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


@pytest.mark.parametrize("scale", [1e6, 1e30, 1e300])
def test_k4abt_positions_too_large_even_for_millimetres_are_implausible_not_millimetres(scale):
    """1e30 was refused as 'positions look like millimetres (median depth > 20)': a misleading unit hint; the
    message says they are implausible and gives the median depth."""
    with no_warning(), pytest.raises(ValueError, match="K4ABT: positions are implausible: median joint depth") as err:
        from_k4abt(k4abt_positions("optical") * scale, 0.0, 1)
    assert "millimetres (median" not in str(err.value) and f"{2.0 * scale:.3g}" in str(err.value)


def test_k4abt_millimetres_keep_the_millimetres_hint_with_the_depth():
    with pytest.raises(ValueError, match=r"look like millimetres \(median depth 2000 > 20\); pass metres"):
        from_k4abt(k4abt_positions("optical") * 1000.0, 0.0, 1)
    sparse = np.zeros((32, 3))  # only a few joints tracked: the (0, 0, 0) untracked ones do not hide the unit
    sparse[[1, 3, 26]] = k4abt_positions("optical")[[1, 3, 26]] * 1000.0
    with pytest.raises(ValueError, match="look like millimetres"):
        from_k4abt(sparse, 0.0, 1)


@pytest.mark.parametrize(("units", "value", "shown"), [
    ("auto", 1e30, "depth 1e+30 is over 100 m even read as millimetres"),
    ("mm", 1e30, "depth 1e+30 mm is over 100 m"),
    ("m", 150.0, "depth 150 m is over 100 m"),
])
def test_nite_positions_beyond_any_tracker_range_are_implausible(units, value, shown):
    with no_warning(), pytest.raises(ValueError, match="NITE skeleton: positions are implausible") as err:
        from_nite({"torso": (0.0, 0.0, value), "head": (0.0, -0.5, value)}, None, 0.0, units=units)
    assert shown in str(err.value)


def test_a_lone_non_physical_joint_is_left_out_without_an_overflow_warning():
    """One joint at 1e200 m among a real body: the distances to it would overflow (RuntimeWarning); it is left
    out like a NaN joint."""
    p = k4abt_positions("optical")
    p[K4ABT_JOINTS.index("HAND_RIGHT")] = (1e200, -1e200, 1e200)
    with no_warning():
        sk = from_k4abt(p, 0.0, 1)
    assert "right_hand" not in sk.joints and "left_hand" in sk.joints
