"""The lifecycle node in-process (one rclpy context, a single-threaded executor, a feeder node publishing
synthetic frames and /clock): the fast paths of the issue's node tests. Loopback only; every wait bounded."""

from __future__ import annotations

import gc
import json
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")

from lifecycle_msgs.msg import Transition  # noqa: E402
from lifecycle_msgs.srv import ChangeState, GetState  # noqa: E402
from rclpy.lifecycle import TransitionCallbackReturn  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.serialization import serialize_message  # noqa: E402
from ros_support import (  # noqa: E402
    FrameMessages,
    NodeHarness,
    raw_image,
    restamped,
    session_frames,
)
from std_msgs.msg import String  # noqa: E402
from std_srvs.srv import SetBool, Trigger  # noqa: E402

from ocular_skill.store import ObjectStore  # noqa: E402

pytestmark = pytest.mark.ros

# the 1-object, 2-view synthetic session: recognise with the object 1.6-2.6 s, learn 3.4-7.4 s
RECOGNISE = range(50, 76)
LEARN = range(96, 150)


@pytest.fixture(scope="module")
def frames() -> Any:
    return session_frames()


class Harness(NodeHarness):
    """The node under test, a feeder (camera + /clock) and a listener, spun by one executor."""

    def feed(self, m: FrameMessages, **kw: Any) -> bool:
        """Publish one frame and its /clock; True once the node ticked after it (bounded)."""
        n = self.ticks()
        self.camera.publish(m, **kw)
        return self.spin(lambda: self.ticks() > n, 2.0)


@pytest.fixture
def ros(tmp_path: Path) -> Any:
    h = Harness(tmp_path)
    yield h
    h.close()


def test_bad_parameter_fails_configure_naming_it(ros):
    node = ros.start(**{"learning.views": "five"})
    assert node._state_machine.current_state[1] == "unconfigured"
    assert "'learning.views'" in node.error and "expected an integer" in node.error
    node.set_parameters([Parameter("learning.views", value=3)])  # fixed: configure now succeeds
    assert node.start() and node.config.learning.views == 3


def test_misspelt_parameter_fails_configure_with_did_you_mean(ros):
    node = ros.start(**{"learning.veiws": 3})
    assert node._state_machine.current_state[1] == "unconfigured"
    assert "parameter 'learning.veiws'" in node.error and "did you mean 'learning.views'" in node.error


def test_misspelt_section_fails_configure_with_did_you_mean(ros):
    node = ros.start(**{"learnign.views": 3})
    assert "parameter 'learnign.views'" in node.error and "did you mean 'learning.views'" in node.error


def test_parameters_not_meant_for_the_config_are_left_alone(ros):
    node = ros.start(**{"qos_overrides./parameter_events.publisher.depth": 100})  # rclpy's own
    assert node.error is None and node._state_machine.current_state[1] == "active"


def test_invalid_topic_name_fails_configure_naming_the_parameter(ros):
    node = ros.start(**{"ros.depth_topic": "/camera/depth image"})
    assert node._state_machine.current_state[1] == "unconfigured"
    assert "parameter 'ros.depth_topic': '/camera/depth image' is not a valid topic name" in node.error


def test_bad_tree_and_config_files_fail_configure(ros, tmp_path):
    node = ros.start(tree=str(tmp_path / "missing.yaml"))
    assert node._state_machine.current_state[1] == "unconfigured" and "parameter 'tree'" in node.error
    bad = tmp_path / "bad.yaml"
    bad.write_text("vote:\n  windw: 3\n")
    tree, config = node.set_parameters([Parameter("tree", value=""), Parameter("config_file", value=str(bad))])
    assert tree.successful and not config.successful  # refused at once, with configure's message
    assert "parameter 'config_file'" in config.reason and "vote.windw" in config.reason
    assert "did you mean 'window'" in config.reason
    assert node.start() and node.error is None  # the tree fixed, the bad file not taken
    # a bad config_file given at start-up fails configure with that message: tests/test_ros_params_set.py


def test_config_file_under_parameters(ros, tmp_path):
    cfg = tmp_path / "my.yaml"
    cfg.write_text("learning:\n  views: 7\nvote:\n  window: 20\n")
    node = ros.start(config_file=str(cfg), **{"vote.window": 12})
    assert node.config.learning.views == 7  # from the file
    assert node.config.vote.window == 12  # the ROS parameter wins
    assert node.get_parameter("learning.views").value == 7  # and `ros2 param get` shows what runs


def test_lifecycle_transitions_through_services(ros, frames):
    node = ros.start(autostart=False)

    def state() -> str:
        return ros.call(GetState, "/ocular/get_state", GetState.Request()).current_state.label

    def change(transition: int) -> bool:
        return ros.call(ChangeState, "/ocular/change_state", ChangeState.Request(
            transition=Transition(id=transition))).success

    assert state() == "unconfigured"
    assert change(Transition.TRANSITION_CONFIGURE) and state() == "inactive"
    assert gc.get_freeze_count() > 0  # what configure built is out of the collector's full collections (collector)
    assert change(Transition.TRANSITION_ACTIVATE) and state() == "active"
    ros.wait_matched()
    for i in RECOGNISE[:5]:
        assert ros.feed(frames(i)), "an active node ticks on /clock"
    assert change(Transition.TRANSITION_DEACTIVATE) and state() == "inactive"
    ticks, published = node.skill.ticks.ticks, dict(node.skill.publisher.published)
    for i in RECOGNISE[5:20]:  # half a second of frames and clock: nothing ticks, nothing is published
        ros.camera.publish(frames(i))
        ros.spin(lambda: False, 0.02)
    assert node.skill.ticks.ticks == ticks and node.skill.publisher.published == published
    assert change(Transition.TRANSITION_CLEANUP) and state() == "unconfigured" and node.skill is None
    assert gc.get_freeze_count() == 0  # thawed with the released tree
    assert change(Transition.TRANSITION_CONFIGURE) and change(Transition.TRANSITION_ACTIVATE)  # again, cleanly


def test_an_unavailable_transition_is_refused_and_the_node_stays_up(ros, capfd):
    """rclpy's ~/change_state callback raised out of the executor's spin for a transition not available from the
    current state (ros2/rclpy#1209), ending the node: now refused with success=False and a warning."""
    node = ros.start(autostart=False)

    def state() -> str:
        return ros.call(GetState, "/ocular/get_state", GetState.Request()).current_state.label

    def change(transition: int = 0, label: str = "") -> bool:
        return ros.call(ChangeState, "/ocular/change_state", ChangeState.Request(
            transition=Transition(id=transition, label=label))).success

    assert not change(Transition.TRANSITION_ACTIVATE) and state() == "unconfigured"
    assert "~/change_state: transition 3 ('activate') refused: not available from state 'unconfigured'" in (
        capfd.readouterr().err)
    assert not change(label="activate") and state() == "unconfigured"
    assert not change(10) and state() == "unconfigured"  # a transition state's own transition ('transition_success')
    assert node.trigger_activate() == TransitionCallbackReturn.FAILURE and state() == "unconfigured"
    assert "trigger_activate: transition 'activate' refused" in capfd.readouterr().err
    assert change(Transition.TRANSITION_CONFIGURE) and state() == "inactive"
    assert not change(Transition.TRANSITION_CONFIGURE) and state() == "inactive"
    assert not change(Transition.TRANSITION_DEACTIVATE) and state() == "inactive"
    assert change(label="activate") and state() == "active"
    assert not change(Transition.TRANSITION_INACTIVE_SHUTDOWN) and state() == "active"  # the active one is 7
    assert node.trigger_configure() == TransitionCallbackReturn.FAILURE and state() == "active"


def test_an_activate_after_a_failed_configure_is_refused(ros):
    """What a lifecycle manager does after a configure failed: the node stays unconfigured and up."""
    node = ros.start(autostart=False, tree="/nonexistent/tree.yaml")
    change = ChangeState.Request(transition=Transition(id=Transition.TRANSITION_CONFIGURE))
    assert not ros.call(ChangeState, "/ocular/change_state", change).success and "parameter 'tree'" in node.error
    change.transition.id = Transition.TRANSITION_ACTIVATE
    assert not ros.call(ChangeState, "/ocular/change_state", change).success
    assert ros.call(GetState, "/ocular/get_state", GetState.Request()).current_state.label == "unconfigured"


def test_learns_over_topics_and_deactivate_mid_cycle_writes_nothing(ros, frames):
    ros.start(**{"learning.views": 3})
    ros.wait_matched()
    for i in LEARN:
        assert ros.feed(frames(i))
        if any(e["event"] == "view_captured" for e in ros.events):
            break
    started = [e for e in ros.events if e["event"] == "learn_started"]
    assert started and started[0]["total"] == 3, ros.events
    assert ros.call(ChangeState, "/ocular/change_state", ChangeState.Request(
        transition=Transition(id=Transition.TRANSITION_DEACTIVATE))).success  # as a lifecycle manager does
    assert ros.spin(lambda: any(e["event"] == "learn_aborted" for e in ros.events), 5.0), ros.events
    aborted = next(e for e in ros.events if e["event"] == "learn_aborted")
    assert aborted["reason"] == "node deactivated" and aborted["views"] >= 1  # no behaviour pre-empted it
    assert ObjectStore(ros.store_dir).load_all() == [] and len(ObjectStore(ros.store_dir)) == 0
    assert not ros.store_dir.exists() or not any(ros.store_dir.iterdir())


def test_markers_position_and_debug_image_only_while_subscribed(ros, frames):
    from geometry_msgs.msg import PointStamped
    from sensor_msgs.msg import Image
    from visualization_msgs.msg import Marker, MarkerArray

    node = ros.start()
    got: dict[str, list] = {"markers": [], "position": [], "image": []}
    ros.feeder.create_subscription(MarkerArray, "/ocular/markers", got["markers"].append, 10)
    ros.feeder.create_subscription(PointStamped, "/ocular/object_position", got["position"].append, 10)
    ros.wait_matched()
    for i in RECOGNISE[:10]:
        assert ros.feed(frames(i))
    assert ros.spin(lambda: got["markers"] and got["position"], 3.0)
    assert node.skill.publisher.published.get("debug_image", 0) == 0  # nobody watches: never drawn
    box = next(m for a in got["markers"] for m in a.markers if m.type == Marker.CUBE)
    text = next(m for a in got["markers"] for m in a.markers if m.type == Marker.TEXT_VIEW_FACING)
    assert box.header.frame_id == "camera_color_optical_frame" and text.text
    p = got["position"][-1].point
    for axis in "xyz":  # the held object's centroid lies inside the ROI box
        c, half = getattr(box.pose.position, axis), getattr(box.scale, axis) / 2
        assert c - half - 1e-6 <= getattr(p, axis) <= c + half + 1e-6
    ros.feeder.create_subscription(Image, "/ocular/debug_image", got["image"].append, 2)
    assert ros.spin(lambda: node.skill.publisher._pubs["debug_image"].get_subscription_count() > 0, 5.0)
    for i in RECOGNISE[10:14]:
        assert ros.feed(frames(i))
    assert ros.spin(lambda: got["image"], 3.0)
    img = got["image"][-1]
    assert (img.width, img.height, img.encoding) == (640, 480, "rgb8")


def test_bad_encoding_is_dropped_with_a_warning_and_in_diagnostics(ros, frames, capfd):
    node = ros.start()
    ros.wait_matched()
    m = frames(RECOGNISE[0])
    bad = raw_image(m.stamp_ns, np.zeros((480, 640), np.uint8), "mono8")
    ros.camera.info.publish(m.camera_info)
    ros.camera.color.publish(bad)
    ros.camera.publish_clock(m.stamp_ns)
    stats = node.skill.source.stats["colour"]
    assert ros.spin(lambda: stats.dropped, 5.0)
    reason = next(iter(stats.dropped))
    assert "unsupported colour encoding 'mono8'" in reason
    err = capfd.readouterr().err
    assert "/camera/color/image_raw: dropped: unsupported colour encoding 'mono8'" in err
    status = next(s for s in node.skill.diagnostic_statuses() if s.name == "ocular: input colour")
    assert status.level == status.WARN and "1 dropped" in status.message


def test_stalled_colour_topic_warns_and_ticking_goes_on(ros, frames, capfd):
    node = ros.start(**{"ros.stall_timeout": 0.3})
    ros.wait_matched()
    for i in RECOGNISE[:3]:
        assert ros.feed(frames(i))
    for i in RECOGNISE[3:20]:  # the colour camera stops; depth, skeleton and /clock go on for 0.6 s
        assert ros.feed(frames(i), color=False), "ticking must go on while a topic is stalled"
    statuses = {s.name: s for s in node.skill.diagnostic_statuses()}
    colour, depth = statuses["ocular: input colour"], statuses["ocular: input depth"]
    assert colour.level == colour.WARN and colour.message.startswith("stalled: no message for")
    assert depth.level == depth.OK
    assert "/camera/color/image_raw: stalled" in capfd.readouterr().err
    tick = statuses["ocular: tick"]
    assert {kv.key: kv.value for kv in tick.values}["state"] == "active"


def test_label_forget_list_and_set_learning(ros):
    store = ObjectStore(ros.store_dir)
    store.create("cup")
    store.create("ball")
    node = ros.start()

    def listed() -> list[dict]:
        r = ros.call(Trigger, "/ocular/list", Trigger.Request())
        assert r.success
        return json.loads(r.message)

    assert listed() == [{"name": "ball", "views": 0}, {"name": "cup", "views": 0}]
    forget = ros.feeder.create_publisher(String, "/ocular/forget", 10)
    label = ros.feeder.create_publisher(String, "/ocular/label", 10)
    assert ros.spin(lambda: forget.get_subscription_count() and label.get_subscription_count(), 10.0)
    forget.publish(String(data="cup"))
    assert ros.spin(lambda: any(e["event"] == "forgotten" for e in ros.events), 5.0)
    assert next(e for e in ros.events if e["event"] == "forgotten")["names"] == ["cup"]
    assert listed() == [{"name": "ball", "views": 0}]
    forget.publish(String(data="nothing"))
    assert ros.spin(lambda: any(e["event"] == "forget_failed" for e in ros.events), 5.0)
    assert "no such object" in next(e for e in ros.events if e["event"] == "forget_failed")["reason"]
    label.publish(String(data="mug"))
    bb = node.skill.control._client
    assert ros.spin(lambda: bb.exists("pending_label") and bb.get("pending_label") == "mug", 5.0)
    r = ros.call(SetBool, "/ocular/set_learning", SetBool.Request(data=True))
    assert r.success and bb.get("learning_enabled") is True
    forget.publish(String(data="*"))
    assert ros.spin(lambda: listed() == [], 5.0)


def test_overrunning_ticks_are_counted_never_queued(ros, frames):
    """At 1000 Hz a tick with a frame takes longer than its 1 ms period (even on a fast idle machine): counted as
    overruns, and the timer skips the missed periods instead of catching up (one tick per /clock step of a frame's
    33 ms, not 33)."""
    node = ros.start(**{"ros.rate_hz": 1000.0})
    ros.wait_matched()
    for i in RECOGNISE[:12]:
        assert ros.feed(frames(i))
        ros.spin(lambda: False, 0.05)  # time for any queued-up ticks to show
    stats = node.skill.ticks
    assert stats.ticks <= 12 + 3, f"{stats.ticks} ticks for 12 clock steps: missed periods were queued"
    assert stats.overruns >= 1 and stats.report(time.monotonic()).p95_ms > 1.0


def test_epoch_stamped_frame_gets_the_skeleton_stamped_exactly_like_it(frames):
    """Real epoch stamps (1.7e18 ns) do not survive a trip through float seconds: the frame must be matched with
    the skeleton of its exact stamp, not the tracker's previous sample (the one before it)."""
    from ocular_skill.config import OcularConfig
    from ocular_skill.ros.source import RosFrameSource

    stamp = 1_700_000_000_033_333_333
    assert round(stamp / 1e9 * 1e9) < stamp  # a stamp the float round trip moves earlier
    earlier, exact = frames(RECOGNISE[0]), frames(RECOGNISE[-1])
    before = restamped(earlier, stamp - 20_000_000)
    now = restamped(exact, stamp)
    source = RosFrameSource(OcularConfig())  # not attached: the callbacks are called directly
    source._on_camera_info(before.camera_info)
    source._on_raw_markers(serialize_message(before.markers))  # serialised, as the node's subscription takes them
    source._on_raw_markers(serialize_message(now.markers))
    source._on_color(now.color)
    source._on_depth(now.depth)
    frame, skeleton = source.latest()
    assert frame is not None and skeleton is not None
    want = skeleton_of(now.markers)
    np.testing.assert_allclose(skeleton.joints["head"], want.joints["head"])
    assert not np.allclose(skeleton_of(before.markers).joints["head"], want.joints["head"])


def skeleton_of(markers: Any) -> Any:
    from ocular_skill.messages import skeletons_from_markers

    (s,) = skeletons_from_markers(markers).skeletons
    return s


def test_a_callback_error_drops_the_message_and_the_node_goes_on(ros, frames, capfd):
    """An unexpected exception in a subscription or service callback is a counted drop with a warning, not the
    end of the executor's spin; strict mode (the tests' default) re-raises it."""
    from ocular_skill.behaviours.base import strict_mode

    node = ros.start()
    ros.wait_matched()
    source = node.skill.source

    def boom(*_: Any) -> None:
        raise RuntimeError("odd message")

    source._sync.add_camera_info = boom
    with strict_mode(False):
        ros.camera.info.publish(frames(RECOGNISE[0]).camera_info)
        assert ros.spin(lambda: source.stats["camera_info"].dropped, 5.0)
        node.skill.context.store.items = boom  # the guard wrapped the bound on_list at attach
        r = ros.call(Trigger, "/ocular/list", Trigger.Request())
    assert source.stats["camera_info"].dropped == {"callback error: RuntimeError": 1}
    assert not r.success and "internal error: RuntimeError: odd message" in r.message
    assert node.skill.control.dropped == {"list": 1}
    err = capfd.readouterr().err
    assert "/camera/color/camera_info: dropped: callback error: RuntimeError: odd message" in err
    assert "~/list: dropped: RuntimeError: odd message" in err
    with strict_mode(True), pytest.raises(RuntimeError, match="odd message"):
        ros.camera.info.publish(frames(RECOGNISE[1]).camera_info)
        ros.spin(lambda: False, 2.0)


def test_a_diagnostics_bug_is_not_taken_for_shutting_down(ros):
    node = ros.start()

    def boom(now: float) -> dict:
        raise RuntimeError("report bug")

    node.skill.source.reports = boom
    with pytest.raises(RuntimeError, match="report bug"):
        node.skill.publish_diagnostics()


def test_outputs_failing_as_the_context_shuts_down_mid_tick_are_not_a_warning(ros, capfd):
    """SIGINT shuts rclpy's context down while a tick runs; its publishing then fails ("publisher's context is
    invalid", seen in 1 of 4 SIGINTs mid-replay): that is the shutdown, not a bug to warn about or raise."""
    from ocular_skill.behaviours.base import strict_mode

    node = ros.start()

    def gone() -> None:
        raise RuntimeError("failed to get subscription count: publisher's context is invalid")

    node.skill.publisher.after_tick = gone
    with strict_mode(True):
        with pytest.raises(RuntimeError, match="context is invalid"):  # a live context: still a bug, raised
            node.skill._publish_outputs()
        node.context.ok = lambda: False  # as after rclpy's SIGINT handler
        try:
            node.skill._publish_outputs()
        finally:
            del node.context.ok
    with strict_mode(False):
        node.skill._publish_outputs()  # the live context again: production warns
    err = capfd.readouterr().err
    assert err.count("outputs not published") == 1


def test_debug_image_is_drawn_once_per_frame_not_per_tick(ros, frames):
    """Ticks on a repeated frame (the clock runs on, the camera is silent) do not redraw the debug image."""
    from sensor_msgs.msg import Image

    node = ros.start()
    got: list = []
    ros.feeder.create_subscription(Image, "/ocular/debug_image", got.append, 2)
    ros.wait_matched()
    pub = node.skill.publisher
    assert ros.spin(lambda: pub._pubs["debug_image"].get_subscription_count() > 0, 5.0)
    for i in RECOGNISE[:3]:  # a frame is complete once a later image shows its pairing is the nearest
        assert ros.feed(frames(i))
    m = frames(RECOGNISE[2])

    def tick_on(k: int) -> None:  # one tick at k clock steps after the frame, no new frame
        n = ros.ticks()
        ros.camera.publish_clock(m.stamp_ns + k * 33_333_333)
        assert ros.spin(lambda: ros.ticks() > n, 2.0)

    for k in range(1, 20):  # until a tick has drawn a frame (a tick may precede the images' callbacks)
        if pub.published.get("debug_image", 0):
            break
        tick_on(k)
    drawn = pub.published.get("debug_image", 0)
    assert drawn >= 1
    for j in range(k + 1, k + 6):  # five more ticks, no new frame
        tick_on(j)
    assert pub.published["debug_image"] == drawn
