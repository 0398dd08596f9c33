"""``ocular replay BAG``: tick a skill tree once per recorded frame and report what it did.

The clock is set to each frame's stamp, so the run is deterministic; ``--speed max`` (default) runs as fast as
the tree ticks, ``realtime`` keeps the recorded pace. Progress goes to stderr (one refreshed line on a terminal,
a line every few seconds of session time otherwise); events (learning started/finished, answers) to stdout.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import TYPE_CHECKING, TextIO

from ocular_skill.behaviours.intake import skeleton_origins
from ocular_skill.cli import Interrupted, UserError, sigint_deferred
from ocular_skill.cli.outputs import check_output_directory, check_store_directory, writing
from ocular_skill.cli.topics import add_topic_options, topics_from_args
from ocular_skill.config import OcularConfig, load_config
from ocular_skill.evaluation.report import format_report, write_report
from ocular_skill.events import EventKind
from ocular_skill.paths import DEFAULT_TREE_FILE
from ocular_skill.replay.driver import (
    ReplayAborted,
    Replayer,
    ReplayInterrupted,
    ReplayResult,
    SetupError,
    StepInfo,
    make_tree,
    replay_context,
)
from ocular_skill.session import SessionFrame
from ocular_skill.sources import SKELETON_SOURCES, origin_summary, with_skeleton_source
from ocular_skill.store import ObjectStore
from ocular_skill.yamlsupport import YamlError

if TYPE_CHECKING:
    from ocular_skill.bag.reader import BagReader


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("replay", help="tick a tree against a recorded rosbag2 (MCAP or sqlite3) session")
    p.add_argument("bag", type=Path, help="rosbag2 directory or .mcap file")
    add_run_options(p)
    add_topic_options(p)
    p.set_defaults(func=_main)


def add_run_options(p: argparse.ArgumentParser, *, labels_default: str = "object_1, object_2, ...",
                    report_default: str = "none: no report files") -> None:
    """Options shared by ``replay`` and ``demo`` (each saying its own defaults for ``--labels`` and ``--report``)."""
    p.add_argument("--tree", type=Path, default=DEFAULT_TREE_FILE,
                   help="YAML tree to tick (default: trees/ocular.yaml)")
    p.add_argument("--config", type=Path, default=None, help="YAML config overriding config/ocular.yaml defaults")
    p.add_argument("--store", type=Path, default=None,
                   help="object store directory (default: a fresh temporary one, so runs do not mix)")
    p.add_argument("--speed", choices=("max", "realtime"), default="max", help="replay speed (default: max)")
    p.add_argument("--report", type=Path, default=None, metavar="DIR",
                   help=f"write timeline.json (+ evaluation and plots) here (default: {report_default})")
    p.add_argument("--labels", default="", metavar="NAME[,NAME...]",
                   help=f"names for the objects learned, in order (default: {labels_default})")
    p.add_argument("--quiet", action="store_true", help="no progress line")
    p.add_argument("--skeleton", choices=SKELETON_SOURCES, default=None,
                   help="skeleton source (default: config skeleton.source): markers/tf = the recorded tracker's, "
                        "depth = found in the depth image (a recorded skeleton is ignored), auto = the tracker's "
                        "when fresh, else depth")


class Progress:
    """Progress display: frames, fps, mode, views captured and the current answer."""

    def __init__(self, total: int | None, stream: TextIO, quiet: bool) -> None:
        self.total, self.stream, self.quiet = total, stream, quiet
        self.tty = stream.isatty()
        self.last_print_t = -1e9

    def __call__(self, info: StepInfo) -> None:
        if self.quiet:
            return
        r, wall = info.record, info.wall
        if self.tty or r.t - self.last_print_t >= 10.0:
            self.last_print_t = r.t
            fps = (info.index + 1) / wall if wall > 0 else 0.0
            of = f"/{self.total}" if self.total else ""
            views = f" views {r.views}" if r.learning else ""
            line = (f"frame {info.index + 1}{of}  t={r.t:6.1f}s  {fps:5.1f} fps  mode {r.mode:<9}{views}"
                    f"  answer {r.fused or '-'}")
            if self.tty:
                self.stream.write("\r" + line.ljust(100))
            else:
                self.stream.write(line + "\n")
            self.stream.flush()

    def clear(self) -> None:
        """Blank the progress line so an event line can be printed in its place."""
        if self.tty and not self.quiet:
            self.stream.write("\r" + " " * 100 + "\r")

    def close(self) -> None:
        if self.tty and not self.quiet:
            self.stream.write("\n")


def describe_event(t: float, kind: str, data: dict) -> str | None:
    """One readable line per event worth telling the user about."""
    if kind == EventKind.LEARN_STARTED:
        return f"[{t:7.2f}s] learning started: '{data.get('name')}' ({data.get('total', '?')} views)"
    if kind == EventKind.VIEW_CAPTURED:
        return f"[{t:7.2f}s]   view {data.get('captured')}/{data.get('total')} of '{data.get('name')}' captured"
    if kind == EventKind.LEARN_FINISHED:
        return f"[{t:7.2f}s] learned '{data.get('name')}' with {data.get('views')} views (saved to the store)"
    if kind == EventKind.LEARN_ABORTED:
        return f"[{t:7.2f}s] learning of '{data.get('name')}' aborted: {data.get('reason')}"
    if kind == EventKind.ANSWER:
        conf = data.get("confidence")
        conf_s = f" (confidence {conf:.2f})" if isinstance(conf, float) else ""
        return f"[{t:7.2f}s] answer: {data.get('name')}{conf_s}"
    return None


def run_session(
    frames: Iterable[SessionFrame],
    *,
    tree: Path,
    config: OcularConfig,
    store_dir: Path,
    speed: str = "max",
    total: int | None = None,
    quiet: bool = False,
    labels: Iterable[str] = (),
    out: TextIO | None = None,
    err: TextIO | None = None,
    store_kept: bool = True,
    before_run: Callable[[], None] | None = None,
) -> ReplayResult:
    """Build the tree with a replay clock and source, tick it over ``frames`` with the replay driver (the one
    :func:`ocular_skill.testing.replay` runs too), print events and progress.

    ``before_run()`` is called once the tree is built and set up (the demo's introduction: not printed before a
    tree file's error). Ctrl-C prints on ``err`` where the run stopped and what of it is kept (``store_kept``:
    whether ``store_dir`` outlives the command) and raises :class:`SessionInterrupted` with the partial result.
    The frames failing to read after one was replayed raise :class:`SessionAborted` with the partial result.
    ``out`` / ``err`` default to the streams current at the call (not at import: tests redirect them)."""
    out = out if out is not None else sys.stdout
    err = err if err is not None else sys.stderr
    context = replay_context(config, ObjectStore(store_dir))
    try:
        with sigint_deferred():  # building and setting up import OpenCV and Open3D: Ctrl-C waits for them
            try:
                root = make_tree(tree, context)
            except YamlError as exc:
                raise UserError(str(exc)) from None
            replayer = Replayer(root, context, labels=labels)
            try:
                replayer.set_up(settle=False)
            except SetupError as exc:
                raise UserError(str(exc)) from None
        replayer.set_up()  # waits for the store's calibration (seconds for a large store): Ctrl-C goes through
    except KeyboardInterrupt:
        err.write("ocular: interrupted while setting up the tree: nothing was replayed or learned\n")
        raise Interrupted from None
    if before_run is not None:
        before_run()
    progress = Progress(total, err, quiet)

    def on_event(t: float, kind: str, data: dict) -> None:
        line = describe_event(t - (replayer.t0 or 0.0), kind, data)
        if line:
            progress.clear()
            out.write(line + "\n")
            out.flush()

    try:
        return replayer.run(frames, speed=speed, on_step=progress, on_event=on_event)  # type: ignore[arg-type]
    except SetupError as exc:
        raise UserError(str(exc)) from None
    except ReplayInterrupted as exc:
        progress.close()
        err.write(interrupted_line(exc.result, total, store_dir, store_kept) + "\n")
        raise SessionInterrupted(exc.result) from None
    except ReplayAborted as exc:
        raise SessionAborted(exc.result, exc.error, total) from None
    finally:
        progress.close()


class SessionAborted(UserError):
    """The frames failed to read after some were replayed (a bag damaged or invalid further on): an error (exit 2)
    naming the error and where the run stopped; ``result`` is the frames replayed until then."""

    def __init__(self, result: ReplayResult, error: Exception, total: int | None = None) -> None:
        records = result.timeline.records
        at = f", {records[-1].t:.1f} s into the session" if records else ""
        of = f" of {total}" if total else ""
        super().__init__(f"{error} (the replay stopped there, after frame {result.frames}{of}{at})")
        self.result = result


class SessionInterrupted(Interrupted):
    """Ctrl-C during :func:`run_session`, said on stderr already; ``result`` is the frames replayed until then."""

    def __init__(self, result: ReplayResult) -> None:
        super().__init__()
        self.result = result


def interrupted_line(result: ReplayResult, total: int | None, store_dir: Path, store_kept: bool) -> str:
    """Where the run stopped, what it learned and where that is, and the learning cycle it cut short."""
    records = result.timeline.records
    of = f" of {total}" if total else ""
    at = f" ({records[-1].t:.1f} s into the session)" if records else ""
    line = f"ocular: interrupted after frame {result.frames}{of}{at}"
    learned = list(dict.fromkeys(result.learned))
    if not learned:
        line += "; nothing was learned"
    elif store_kept:
        line += f"; the {len(learned)} object(s) learned ({', '.join(learned)}) are in {store_dir}"
    else:
        line += (f"; the {len(learned)} object(s) learned ({', '.join(learned)}) were in a temporary store and are "
                 "discarded (--store DIR keeps them)")
    if records and records[-1].learning and records[-1].learning not in learned[-1:]:
        line += (f"; learning '{records[-1].learning}' at {records[-1].views} view(s) was cut short: an object is "
                 "stored only with all its views")
    return line


def finish_interrupted(exc: SessionInterrupted | SessionAborted, report_dir: Path | None,
                       out: TextIO | None = None) -> None:
    """With ``--report``, the report of the frames replayed before Ctrl-C or a read error (said to be partial)."""
    out = out if out is not None else sys.stdout
    if report_dir is not None and exc.result.frames:
        why = "the interrupt" if isinstance(exc, SessionInterrupted) else "the read error"
        out.write(f"\nPartial report: the {exc.result.frames} frame(s) replayed before {why}.\n")
        try:
            finish(exc.result, report_dir, out=out)
        except UserError as error:  # said here: after an interrupt, main() reports only the interrupt
            print(f"ocular: {error}", file=sys.stderr)


def parse_labels(text: str) -> list[str]:
    """``a,b,c`` -> names checked as the store will (no path separators, no ``..``), each once: the store
    compares names NFC-normalised and case-folded, and learning a name again replaces that object."""
    from ocular_skill.store import sanitise_name

    names = [part.strip() for part in text.split(",") if part.strip()]
    try:
        canonical = [sanitise_name(name) for name in names]
    except ValueError as exc:
        raise UserError(f"--labels: {exc}") from None
    seen: dict[str, str] = {}
    for given, name in zip(names, canonical, strict=True):
        first = seen.get(name.casefold())
        seen.setdefault(name.casefold(), given)
        if first is not None:
            same = f"'{given}' is given twice" if first == given else f"'{first}' and '{given}' are the same name"
            raise UserError(f"--labels: {same} (names must differ, ignoring case and Unicode normalisation: "
                            "learning a name again replaces the object learned under it)")
    return canonical


def note_relearned(labels: Iterable[str], store: Path | None, given_by: str = "--labels") -> None:
    """A note for each name the run will learn (``given_by``: where the names come from) already an object in
    ``--store``: learning it replaces that object."""
    from ocular_skill.store import file_name

    if store is None:
        return
    for name in labels:
        if (store / file_name(name)).exists():
            print(f"ocular: note: {given_by} '{name}' is an object in {store} already: learning it replaces that "
                  "object", file=sys.stderr)


def check_outputs(args: argparse.Namespace, config: OcularConfig) -> None:
    """``--report`` and ``--store`` checked before the run (a long one must not end in a write error); a
    ``store.directory`` from ``--config`` told to be unused (the run learns into a temporary store)."""
    check_output_directory(args.report, "--report")
    check_store_directory(args.store)
    from ocular_skill.config import StoreConfig

    if args.store is None and config.store.directory != StoreConfig().directory:
        print(f"ocular: note: store.directory from --config ({config.store.directory}) is not used: this run learns "
              "into a fresh temporary store; pass --store DIR to learn into that one", file=sys.stderr)


def finish(result: ReplayResult, report_dir: Path | None, out: TextIO | None = None) -> None:
    """Print the evaluation (when the session has ground truth) and write the report files."""
    out = out if out is not None else sys.stdout
    report_dir = report_dir.resolve() if report_dir is not None else None  # say exactly where the files went
    timeline = result.timeline
    out.write(f"\nReplayed {result.frames} frames in {result.wall_seconds:.1f} s ({result.fps:.1f} frames/s).\n")
    if result.exceptions:  # a bug in a behaviour: the run went on (production mode), the logged lines say what
        raised = ", ".join(f"{name} {n}" for name, n in result.exceptions.items())
        out.write(f"Unexpected exceptions in behaviours (each failed its tick; the warnings above say what): "
                  f"{raised}.\n")
    origins = skeleton_origins(result.tree) if result.tree is not None else None
    if origins is not None:
        out.write(f"Skeleton source {origins[0]}: {origin_summary(origins[1])}.\n")
    evaluation = result.evaluation  # None without ground truth
    if evaluation is not None:  # printed first: a report that cannot be written does not take the results along
        out.write(format_report(evaluation, report_dir=report_dir) + "\n")
        out.flush()
        if report_dir is not None:
            with writing("--report", report_dir):
                write_report(evaluation, timeline, report_dir)
    elif report_dir is not None:
        with writing("--report", report_dir):
            report_dir.mkdir(parents=True, exist_ok=True)
            path = timeline.save_json(report_dir / "timeline.json")
        out.write(f"The bag has no ground truth, so nothing was scored; the timeline is in {path}\n")


def _main(args: argparse.Namespace) -> int:
    from ocular_skill.bag.reader import CLI_SKELETON_HINTS, BagError, BagReader

    labels = parse_labels(args.labels)
    try:
        config = with_skeleton_source(load_config(args.config), args.skeleton)
    except YamlError as exc:
        raise UserError(str(exc)) from None
    check_outputs(args, config)
    note_relearned(labels, args.store)
    try:
        reader = BagReader.for_config(args.bag, config, topics_from_args(args), skeleton_hints=CLI_SKELETON_HINTS)
        frames = reader.frames()
        with tempfile.TemporaryDirectory(prefix="ocular-store-") as tmp:
            store_dir = args.store if args.store is not None else Path(tmp)
            try:
                result = run_session(frames, tree=args.tree, config=config, store_dir=store_dir,
                                     speed=args.speed, quiet=args.quiet, labels=labels,
                                     store_kept=args.store is not None)
            except SessionInterrupted as exc:
                finish_interrupted(exc, args.report)
                raise
            except SessionAborted as exc:  # the report of what was replayed, then the error (exit 2)
                print_skipped(reader, args.bag)
                finish_interrupted(exc, args.report)
                raise
    except BagError as exc:
        raise UserError(str(exc)) from None
    print_skipped(reader, args.bag)
    finish(result, args.report)
    damage = getattr(reader, "damage", None)
    if damage:  # read past: the report covers the rest, but the run is not a whole bag's
        lost = sum(d.count for d in damage)
        parts = len({(d.file, d.where) for d in damage})  # a part met by both of the reader's passes: once
        raise UserError(f"{args.bag} is damaged: {parts} unreadable part(s), {lost} message(s) lost "
                        f"(the warnings above say where); the results cover the {result.frames} frame(s) read")
    return 0


def print_skipped(reader: BagReader, bag: Path) -> None:
    """What the reader skipped, by reason (a line on stdout, before the results)."""
    if getattr(reader, "skipped", None):
        skipped = ", ".join(f"{n} x {why}" for why, n in reader.skipped.items())
        print(f"Skipped while reading {bag}: {skipped}")
