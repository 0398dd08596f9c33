"""The bare ticks of ``ocular bench speed``: the profiler files samples by the stack they interrupt, the blocks
alternate outside learning, and the probe's wrappers come off and back on (no timing asserted: the shares below
are of CPU time spent in busy loops, which a loaded machine slows alike)."""

from __future__ import annotations

import time

import pytest

from ocular_skill.evaluation.speed_probe import Probe
from ocular_skill.evaluation.speed_sampler import (
    BareBlocks,
    ModeSplit,
    TickSampler,
    UpdateTimer,
    in_core,
    sampled_overhead,
)


def _busy(ms: float) -> None:
    end = time.process_time() + ms / 1000.0
    while time.process_time() < end:
        pass


def _busy_in_c(ms: float) -> None:
    """Busy for ``ms`` of CPU time in C calls of a few ms each (``sum`` over a range checks for no signal)."""
    end = time.process_time() + ms / 1000.0
    while time.process_time() < end:
        sum(range(200_000))


def stage() -> None:
    _busy_in_c(30.0)  # a sample due meanwhile is taken as the call returns: it must weigh the time it waited


def step() -> None:
    _busy(30.0)  # glue: in the step, outside its stage
    stage()


def test_samples_are_filed_by_the_frame_they_interrupt():
    with TickSampler({stage.__code__}, {step.__code__}, interval_s=0.001) as sampler:
        _busy(20.0)  # inactive: not counted
        assert sampler.samples == 0
        sampler.start()
        for _ in range(5):
            step()  # 150 ms in the stage, 150 ms of glue
        _busy(50.0)  # sampled, outside any step: the tree's
        sampler.stop()
        _busy(20.0)  # not sampled
        sampler.start()
        _busy(50.0)
        sampler.stop()
    shares = sampler.shares()
    assert shares is not None and sampler.samples > 100
    assert sampler.counts["stage"] < sampler.counts["glue"]  # fewer samples in the C calls, as many seconds
    assert shares["stage"] == pytest.approx(0.375, abs=0.1)
    assert shares["glue"] == pytest.approx(0.375, abs=0.1)
    assert shares["tree"] == pytest.approx(0.25, abs=0.1)
    assert sampler.overhead_ratio() == pytest.approx(shares["glue"] + shares["tree"])


def core_helper() -> None:
    _busy(30.0)  # the core's own Python, called by the step besides its stages
    stage()


def step_with_core() -> None:
    _busy(30.0)  # glue
    core_helper()


def test_the_core_called_from_a_step_is_work_not_glue():
    """Time in a core function the step calls (and not in a stage) is ``core``; a stage inside it stays ``stage``;
    the step's own code is still glue: the overhead is glue + tree only."""
    with TickSampler({stage.__code__}, {step_with_core.__code__}, interval_s=0.001,
                     core=lambda code: code is core_helper.__code__) as sampler:
        sampler.start()
        for _ in range(4):
            step_with_core()  # 120 ms each of glue, core and stage
        sampler.stop()
    shares = sampler.shares()
    assert shares is not None
    for kind in ("stage", "core", "glue"):
        assert shares[kind] == pytest.approx(1 / 3, abs=0.1)
    assert sampler.overhead_ratio() == pytest.approx(shares["glue"] + shares["tree"])
    assert sampled_overhead({"stage": 1.0, "core": 1.0, "glue": 1.0, "tree": 1.0}) == pytest.approx(0.5)


def test_the_core_is_the_package_outside_the_tree_layer_and_the_bench():
    from ocular_skill.behaviours.base import OcularBehaviour
    from ocular_skill.clock import ManualClock
    from ocular_skill.perception.pipeline import describe_colour
    from ocular_skill.tree.composites import Sequence

    assert in_core(describe_colour.__code__) and in_core(ManualClock.now.__code__)
    for code in (OcularBehaviour.write.__code__, Sequence._tick_once.__code__, TickSampler.start.__code__,
                 step.__code__, pytest.approx.__code__):
        assert not in_core(code), code.co_filename


def test_the_previous_handler_comes_back():
    import signal

    before = signal.getsignal(signal.SIGALRM)
    with TickSampler(set(), set()) as sampler:
        assert signal.getsignal(signal.SIGALRM) is not before
        sampler.start()
        assert signal.getitimer(signal.ITIMER_REAL)[1] > 0
    assert signal.getsignal(signal.SIGALRM) == before
    assert signal.getitimer(signal.ITIMER_REAL) == (0.0, 0.0)


def test_no_samples_no_ratio():
    assert TickSampler(set(), set()).overhead_ratio() is None
    with pytest.raises(ValueError, match="interval_s"):
        TickSampler(set(), set(), interval_s=0)


def test_blocks_alternate_only_while_allowed():
    blocks = BareBlocks(block=3)
    blocks.allow(True)
    assert [blocks.next_is_bare() for _ in range(9)] == [False] * 3 + [True] * 3 + [False] * 3
    blocks.allow(False)  # learning: the next block's ticks are timed
    assert [blocks.next_is_bare() for _ in range(3)] == [False] * 3
    blocks.allow(True)
    assert blocks.next_is_bare() is False  # tick 12: a timed block
    with pytest.raises(ValueError, match="block"):
        BareBlocks(block=0)


def test_bare_blocks_alternate_between_sampled_and_exact():
    blocks = BareBlocks(block=2)
    blocks.allow(True)
    kinds = []
    for _ in range(16):
        bare = blocks.next_is_bare()
        kinds.append("exact" if blocks.exact else "sampled" if bare else "timed")
    assert kinds == (["timed"] * 2 + ["sampled"] * 2 + ["timed"] * 2 + ["exact"] * 2) * 2


class FakeClock:
    def __init__(self) -> None:
        self.t = 0.0

    def now(self) -> float:
        return self.t


class Leaf:
    def __init__(self, clock: FakeClock, fails: bool = False) -> None:
        self.clock, self.fails = clock, fails

    def update(self) -> str:
        self.clock.t += 2.0
        if self.fails:
            raise RuntimeError("broken leaf")
        return "done"


def test_the_update_timer_splits_the_tick_at_the_updates_and_takes_its_wrappers_off():
    clock = FakeClock()
    leaves = [Leaf(clock), Leaf(clock, fails=True)]
    timer = UpdateTimer(leaves, clock=clock.now)
    assert timer.outside_ratio is None
    timer.start()
    assert all("update" in vars(leaf) for leaf in leaves)  # wrapped on the instance, the class untouched
    clock.t += 1.0  # the tree's machinery
    assert leaves[0].update() == "done"
    with pytest.raises(RuntimeError, match="broken"):
        leaves[1].update()  # counted all the same
    clock.t += 1.0
    timer.stop()
    assert not any("update" in vars(leaf) for leaf in leaves) and leaves[0].update() == "done"
    assert (timer.ticks, timer.seconds, timer.in_update_s) == (1, 6.0, 4.0)
    assert timer.outside_ratio == pytest.approx(1 / 3)
    timer.stop()  # no tick going on: nothing changes
    timer.start()
    timer.start()  # ends the tick going on first: the wrappers are never stacked
    leaves[0].update()
    timer.stop()
    assert (timer.ticks, timer.in_update_s) == (3, 6.0) and "update" not in vars(leaves[0])
    own = leaves[0].update = lambda: "stubbed"  # type: ignore[method-assign]  # set on the instance before
    timer.start()
    assert leaves[0].update() == "stubbed" and leaves[0].update is not own  # timed, the instance's own inside
    timer.stop()
    assert leaves[0].update is own  # put back, not deleted


class Costly:
    """A value whose freeing takes 3 s of the fake clock."""

    def __init__(self, clock: FakeClock) -> None:
        self.clock = clock

    def __del__(self) -> None:
        self.clock.t += 3.0


class Writer(Leaf):
    """A leaf with an OcularBehaviour's read / write: each update replaces its output."""

    def __init__(self, clock: FakeClock) -> None:
        super().__init__(clock)
        self.store: dict[str, object] = {"out": Costly(clock)}

    def read(self, key: str, default: object = None) -> object:
        return self.store.get(key, default)

    def write(self, key: str, value: object) -> None:
        self.store[key] = value

    def update(self) -> str:
        self.write("out", None)  # frees the previous output: 3 s
        self.clock.t += 1.0
        self.write("out", Costly(self.clock))
        return "done"


def test_the_update_timer_times_freeing_what_the_writes_overwrite():
    """The time spent freeing an overwritten value is counted apart (it is the data's, not the tree's), inside the
    update's time; the write wrappers come off after the tick, a node's own instance write put back."""
    clock = FakeClock()
    writer = Writer(clock)
    timer = UpdateTimer([writer, Leaf(clock)], clock=clock.now)
    assert timer.release_ratio is None
    timer.start()
    assert "write" in vars(writer)
    clock.t += 1.0  # the machinery
    assert writer.update() == "done"
    timer.stop()
    assert "write" not in vars(writer) and "update" not in vars(writer)
    assert (timer.seconds, timer.in_update_s, timer.release_s) == (5.0, 4.0, 3.0)
    assert timer.release_ratio == pytest.approx(0.6)
    own = writer.write = lambda key, value: None  # type: ignore[method-assign]  # a spy set on the instance
    timer.start()
    timer.stop()
    assert writer.write is own  # put back, not deleted


class Work:
    def run(self) -> int:
        return 1


def test_suspended_wrappers_leave_the_original_functions():
    probe = Probe("wall")
    original = Work.run
    probe.wrap(Work, "run", "work")
    wrapped = Work.run
    assert wrapped is not original and Work.run.__code__ is not original.__code__
    assert probe.stage_code == {original.__code__} and not probe.step_code
    probe.suspend()
    assert Work.run is original
    Work().run()
    assert "work" not in probe.ran  # not timed while suspended
    probe.resume()
    assert Work.run is wrapped
    Work().run()
    assert "work" in probe.ran
    probe.restore()
    assert "run" in vars(Work) and Work.run is original


def test_a_function_without_python_code_cannot_be_wrapped():
    import math

    class Owner:
        sqrt = staticmethod(math.sqrt)

    with pytest.raises(TypeError, match="no Python code"):
        Probe("wall").wrap(Owner, "sqrt", "sqrt")


def tick() -> None:
    step()


def test_a_sample_outside_the_tick_is_not_filed_and_its_time_goes_to_the_next():
    with TickSampler({stage.__code__}, {step.__code__}, interval_s=0.001, inside=tick.__code__) as sampler:
        t0 = time.perf_counter()
        sampler.start()
        _busy(40.0)  # sampled, but not inside the tick: nothing filed
        assert sampler.samples == 0
        tick()
        sampler.stop()
        elapsed = time.perf_counter() - t0
    assert sampler.counts["tree"] == 0 and sampler.counts["stage"] > 0 and sampler.counts["glue"] > 0
    assert sum(sampler.seconds.values()) == pytest.approx(elapsed, abs=0.01)  # the 40 ms went to the tick's samples


def test_the_mode_split_files_each_bare_tick_under_its_mode():
    """What the sampler and the update timer gathered over a bare tick lands under that tick's mode only, so the
    recognise ticks' overhead is not averaged with the idle ticks' (which do little work with as many nodes)."""
    clock = FakeClock()
    leaves = [Leaf(clock)]
    timer = UpdateTimer(leaves, clock=clock.now)
    sampler = TickSampler(set(), set())
    split = ModeSplit(sampler, timer)
    assert split.ratios() == {}
    sampler.seconds.update(stage=9.0, glue=0.5, tree=0.5)  # a sampled recognise tick: 10 % overhead
    sampler.counts.update(stage=90, glue=5, tree=5)
    split.add("recognise")
    timer.start()
    clock.t += 1.0  # the machinery, outside update()
    leaves[0].update()  # 2 s inside
    timer.stop()
    split.add("idle")  # an exact idle tick: 1 of 3 s outside update()
    sampler.seconds["stage"] += 1.0
    sampler.seconds["tree"] += 1.0  # a sampled idle tick: 50 %
    sampler.counts["stage"] += 10
    sampler.counts["tree"] += 10
    split.add("idle")
    ratios = split.ratios()
    assert ratios["recognise"] == {"sampled_overhead_ratio": pytest.approx(0.1), "samples": 100,
                                   "outside_update_ratio": None, "release_ratio": None, "exact_ticks": 0}
    assert ratios["idle"] == {"sampled_overhead_ratio": pytest.approx(0.5), "samples": 20,
                              "outside_update_ratio": pytest.approx(1 / 3), "release_ratio": 0.0, "exact_ticks": 1}
