"""The robot's tree (a higher-priority branch plus the skill) on the built-in synthetic session."""

import py_trees
from py_trees.common import Status

from ocular_skill.testing import replay
from ocular_skill.tree.subtree import build_subtree


class Docking(py_trees.behaviour.Behaviour):
    """The robot's own, more important branch: it holds the robot (SUCCESS) until the clock reaches `until`."""

    def __init__(self, clock, until: float) -> None:
        super().__init__("Docking")
        self.clock, self.until = clock, until

    def update(self) -> Status:
        return Status.SUCCESS if self.clock.now() < self.until else Status.FAILURE


def robot(context):
    """Built by replay with its clock, frame source and store; the skill is one branch of the robot's tree."""
    docking = Docking(context.clock, until=3.0)
    return py_trees.composites.Selector("Robot", memory=False, children=[docking, build_subtree(context)])


def test_the_robot_learns_the_box_and_names_it_within_a_second(ocular_session):
    result = replay(ocular_session, tree=robot, labels=["box"])
    assert result.learned == ["box"]
    assert result.first_answer().t >= 3.0  # nothing was said while docking had the robot
    shown = next(iv for iv in ocular_session.intervals
                 if iv.gesture == "recognise" and iv.object == "red_box" and iv.start > result.learned_at("box"))
    answer = result.first_answer("box", after=shown.start)
    assert answer is not None and answer.t - shown.start < 1.0
    assert result.answer_at(shown.end).name == "box"
    assert result.evaluation.fused.macro_f1 >= 0.9
