"""The base of every ocular behaviour: declared parameters, declared (remappable) blackboard keys, a shared
context, and a tick that never raises.

Each concrete behaviour declares

- ``PARAMS``: parameter name -> :class:`~ocular_skill.tree.params.Param` (type, default, one-line doc). The
  YAML loader validates and coerces ``params:`` against these, and they are the behaviour's constructor keywords.
- ``KEYS``: logical blackboard key -> access (``"r"``, ``"w"`` or ``"rw"``). ``remap`` maps a logical key to
  another blackboard key; every key lives under the context's namespace (default ``/ocular``).

and implements :meth:`OcularBehaviour.step` instead of ``update``. State and resources have one place each:

- :meth:`~OcularBehaviour.configure`: check params, set constant per-instance values (in ``__init__``);
- :meth:`~OcularBehaviour.reset`: (re)create the per-run state (classifier, vote buffer, schedules): in
  ``__init__`` and again at every ``setup()``;
- :meth:`~OcularBehaviour.prepare`: heavy resources (OpenCV/Open3D imports, the store), from ``setup()``. A class
  with ``NEEDS_SETUP = True`` fails every tick before ``setup()`` ran with :data:`NOT_SET_UP`.

A behaviour whose outputs must not outlive a failed tick names them in ``CLEARED_ON_FAILURE``: every tick that
fails sets them to None, and every tick that succeeds writes them.

Failures: ``step`` returns FAILURE with a reason (:meth:`~OcularBehaviour.fail`) or raises
:class:`BehaviourFailure`, e.g. through the typed reads :meth:`~OcularBehaviour.read_as` /
:meth:`~OcularBehaviour.require`; either way FAILURE with the reason as ``feedback_message``. Any other exception
is a programming error: in production it becomes FAILURE with the exception as ``feedback_message`` (and a
warning: the first, then one per :data:`EXCEPTION_LOG_PERIOD` with the count), so one bad frame never takes
the tree down; in strict mode (:func:`set_strict`, or the environment variable ``OCULAR_STRICT=1``; the test
suite turns it on) it propagates, so a test fails on it. Each behaviour
counts the ticks it failed (``failures``, ``last_failure``) and of those the exceptions (``exceptions``,
``last_exception``): the ROS node's ``/diagnostics`` reports them per period, so a bug is told from control-flow
FAILURE.
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
import typing
from collections import deque
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar, TypeVar

from py_trees.blackboard import Blackboard
from py_trees.common import Access, Status

# py_trees' tick and blackboard client, leaner; the Status members as globals (lean.py says why)
from ocular_skill.behaviours.lean import FAILURE, SUCCESS, KeyClient, LeanBehaviour
from ocular_skill.clock import CLOCK_BACK_TOLERANCE, Clock, MonotonicClock
from ocular_skill.config import OcularConfig
from ocular_skill.events import Event
from ocular_skill.sources import FrameSource
from ocular_skill.tree.params import Param  # behaviour authors import it from here
from ocular_skill.yamlsupport import coerce

if TYPE_CHECKING:  # the store module pulls in numpy; the context only names the type
    from ocular_skill.store import ObjectStore

EVENTS_KEPT = 1000
"""Events an :class:`OcularContext` keeps in memory (about a quarter of an hour of answers)."""

# py_trees WRITE access may read too; "rw" documents that a behaviour reads back what it (or others) wrote.
ACCESS = {"r": Access.READ, "w": Access.WRITE, "rw": Access.WRITE}

EXCEPTION_LOG_PERIOD = 5.0
"""Seconds (wall time) between two log lines of one behaviour's unexpected exceptions in production."""

NOT_SET_UP = (
    "not set up: call py_trees.trees.setup(root) before ticking (a composite's own setup() does not set up "
    "its children)"
)
"""The feedback of a behaviour with ``NEEDS_SETUP`` ticked before its ``setup()`` (its resources do not exist)."""

STRICT_ENV = "OCULAR_STRICT"
"""Environment variable turning strict mode on (``1``, ``true``, ``yes``, ``on``) unless :func:`set_strict` decided."""

_strict: bool | None = None

T = TypeVar("T")


def set_strict(on: bool | None) -> None:
    """Strict mode on or off for this process; None: follow the :data:`STRICT_ENV` environment variable."""
    global _strict
    _strict = on


def is_strict() -> bool:
    """Whether an unexpected exception inside a behaviour's tick propagates instead of becoming FAILURE."""
    if _strict is not None:
        return _strict
    return os.environ.get(STRICT_ENV, "").strip().lower() in ("1", "true", "yes", "on")


@contextmanager
def strict_mode(on: bool) -> Iterator[None]:
    """Strict mode ``on`` (or off) inside a ``with`` block, restored afterwards (for tests of either mode)."""
    global _strict
    before = _strict
    _strict = on
    try:
        yield
    finally:
        _strict = before


class BehaviourFailure(Exception):
    """An expected failure of one tick (missing or ill-typed input, an unavailable resource): the tick returns
    FAILURE with this message as ``feedback_message``, in strict mode too."""


def _a(type_name: str) -> str:
    """``type_name`` with its indefinite article: "a Roi", "an RGBDFrame", "an int", "an ndarray"."""
    vowel = type_name[:1].lower() in "aeiou"
    spelled = type_name[:2].isupper() and type_name[:1] in "AEFHILMNORSX"  # an acronym read letter by letter
    return f"{'an' if vowel or spelled or type_name.startswith('nd') else 'a'} {type_name}"


@dataclass
class OcularContext:
    """What the behaviours of one skill instance share that is not blackboard data.

    ``config`` holds the tunables, ``clock`` the injected time, ``store`` the object store (created lazily from
    ``config.store.directory`` if None), ``source`` the :class:`~ocular_skill.sources.FrameSource` (anything with
    ``latest()`` returning ``(RGBDFrame | None, Skeleton | None)``), ``publish`` the hook called with each
    published result, and ``namespace`` the blackboard namespace of this skill instance. ``background`` holds
    the work the behaviours left running off the tick (the store calibration, see
    :mod:`~ocular_skill.perception.calibration_worker`): anything with ``settle(timeout) -> bool``.
    """

    config: OcularConfig = field(default_factory=OcularConfig)
    clock: Clock = field(default_factory=MonotonicClock)
    store: ObjectStore | None = None
    source: FrameSource | None = None
    publish: typing.Callable[[Any], None] | None = None
    namespace: str = "/ocular"
    events: deque[tuple[float, str, dict[str, Any]]] = field(default_factory=lambda: deque(maxlen=EVENTS_KEPT))
    event_hook: typing.Callable[[float, str, dict[str, Any]], None] | None = None
    background: list[Any] = field(default_factory=list)

    def emit(self, kind: str, **data: Any) -> None:
        """Record an event (learn started/finished, answer published, ...) with the clock's time.

        Only the last :data:`EVENTS_KEPT` are kept (a robot runs for days); ``event_hook`` sees every one."""
        t = self.clock.now()
        self.events.append(Event(t, kind, data))
        if self.event_hook is not None:
            self.event_hook(t, kind, data)

    def settle(self, timeout: float | None = None) -> bool:
        """Wait for the background work of this skill instance (what a replay does after every tick, so each
        result lands on the same tick on every run); False if ``timeout`` seconds passed first."""
        deadline = None if timeout is None else time.monotonic() + timeout
        for work in list(self.background):
            left = None if deadline is None else max(0.0, deadline - time.monotonic())
            if not work.settle(left):
                return False
        return True


def cleared_keys_problem(cls: type[OcularBehaviour]) -> str | None:
    """What is wrong with ``cls.CLEARED_ON_FAILURE`` (a key its ``KEYS`` do not declare written, or a bare string
    instead of a tuple of keys), None when nothing is: the registry and ``__init__`` refuse such a class."""
    cleared = cls.CLEARED_ON_FAILURE
    if isinstance(cleared, str):
        return f"{cls.__qualname__}.CLEARED_ON_FAILURE must be a tuple of keys, got the string {cleared!r}"
    for key in cleared:
        if cls.KEYS.get(key) not in ("w", "rw"):
            return (f"{cls.__qualname__}.CLEARED_ON_FAILURE names '{key}', which its KEYS do not declare written "
                    "('w' or 'rw')")
    return None


class OcularBehaviour(LeanBehaviour):
    """Base class: validated params, remappable declared keys, exception-safe ticks. See the module doc."""

    PARAMS: ClassVar[dict[str, Param]] = {}
    KEYS: ClassVar[dict[str, str]] = {}
    NEEDS_SETUP: ClassVar[bool] = False
    """True: the behaviour's resources come from :meth:`prepare`, so a tick before ``setup()`` fails with
    :data:`NOT_SET_UP` (``step`` never runs without them)."""
    CLEARED_ON_FAILURE: ClassVar[tuple[str, ...]] = ()
    """Written keys set to None by every tick that fails (FAILURE, an exception included, in strict mode too before
    it propagates, as before a KeyboardInterrupt or SystemExit does), so nothing downstream works on the value of an
    earlier frame; a tick that succeeds writes each of them itself. One write of each a tick, where clearing them
    first and writing them again was two (issue 12)."""

    def __init__(
        self,
        name: str | None = None,
        context: OcularContext | None = None,
        remap: dict[str, str] | None = None,
        **params: Any,
    ) -> None:
        super().__init__(name or type(self).__name__)
        self.context = context if context is not None else OcularContext()
        self.params = self.validate_params(params)
        remap = dict(remap or {})
        problem = cleared_keys_problem(type(self))
        if problem is not None:  # a class built without the registry: refused here, not on its first failing tick
            raise ValueError(problem)
        unknown = set(remap) - set(self.KEYS)
        if unknown:
            raise ValueError(f"{type(self).__name__}: cannot remap undeclared key(s) {sorted(unknown)}; "
                             f"declared: {sorted(self.KEYS)}")
        self.key_names = {k: remap.get(k, k) for k in self.KEYS}
        self.configure()  # before any key is registered: a bad value leaves no blackboard client behind
        self._check_config_overrides()  # after the behaviour's own checks, which name its param
        self.is_set_up = False
        self.failures = 0
        """Ticks that returned FAILURE, ever (``/diagnostics`` reports the change over each period)."""
        self.exceptions = 0
        """Ticks whose unexpected exception became FAILURE (production mode), ever; ``last_exception`` the last's
        ``feedback_message``. A count, so a monitor tells a bug from a plain FAILURE without parsing messages."""
        self.last_exception = ""
        self._exception_logged_at = -math.inf  # monotonic time of the last exception logged (_log_exception)
        self._exceptions_logged = 0  # self.exceptions then
        self._failed: str | tuple[str, tuple[Any, ...]] = ""  # see last_failure
        self._clock_floor = -math.inf  # the last clock_now() reading - CLOCK_BACK_TOLERANCE
        self.reset()
        self.blackboard = self.attach_blackboard_client(name=self.name, namespace=self.context.namespace)
        for logical, access in self.KEYS.items():
            self.blackboard.register_key(key=self.key_names[logical], access=ACCESS[access])
        # logical key -> blackboard storage key, filled on first use (the client empties them on a re-registration):
        # read() / write() then touch the storage directly instead of through the client's layers (issue 12)
        bb = self.blackboard
        self._reads: dict[str, str] = bb.cache() if isinstance(bb, KeyClient) else {}
        self._writes: dict[str, str] = bb.cache() if isinstance(bb, KeyClient) else {}

    def configure(self) -> None:
        """Check the params against the config and set cheap per-instance state (no I/O: that is setup()).

        Runs inside ``__init__`` once ``self.params`` and ``self.context`` are set; raise ``ValueError`` for a
        bad value so the tree fails when it is built, not mid-run."""

    def reset(self) -> None:
        """(Re)create the per-run state: the cores, buffers and schedules a run starts afresh with.

        Runs at the end of ``__init__`` (so a behaviour is usable without ``setup()`` unless it ``NEEDS_SETUP``) and
        again at every ``setup()``, after :meth:`prepare`. No blackboard access and no I/O here."""

    def prepare(self, **kwargs: Any) -> None:
        """Acquire heavy resources (imports of OpenCV/Open3D, the store, files); called by ``setup()``.

        Raise to refuse: ``setup()`` fails with the error, so a broken installation shows before the first tick."""

    def setup(self, **kwargs: Any) -> None:
        """py_trees' setup: :meth:`prepare` the resources, then :meth:`reset` the per-run state.

        Subclasses override those two hooks, not this method."""
        self.is_set_up = False
        self.prepare(**kwargs)
        self.reset()
        self._clock_floor = -math.inf
        self.is_set_up = True

    @classmethod
    def validate_params(cls, params: dict[str, Any]) -> dict[str, Any]:
        """Fill defaults and coerce types; unknown or ill-typed params raise ``ValueError`` naming them."""
        unknown = set(params) - set(cls.PARAMS)
        if unknown:
            raise ValueError(f"{cls.__name__}: unknown parameter(s) {sorted(unknown)}; known: {sorted(cls.PARAMS)}")
        out = {}
        for pname, spec in cls.PARAMS.items():
            if pname not in params:
                out[pname] = spec.default  # defaults are trusted; only user values are coerced
            else:
                out[pname] = coerce(params[pname], spec.type, f"{cls.__name__}.{pname}")
        return out

    def _check_config_overrides(self) -> None:
        """Hold the params set in place of a config key (``Param.config``) to that config section's own checks (its
        bounds and the rules between its keys, e.g. a learning cycle that can finish before its timeout): a value
        ``load_config`` would refuse in a config file is refused in a tree file too, when the tree is built."""
        sections: dict[str, dict[str, Any]] = {}
        for pname, spec in self.PARAMS.items():
            if spec.config is not None and self.params[pname] is not None:
                section, key = spec.config.split(".")
                sections.setdefault(section, {})[key] = self.params[pname]
        for section, values in sections.items():
            try:
                dataclasses.replace(getattr(self.context.config, section), **values)
            except ValueError as exc:
                names = ", ".join(p for p, spec in self.PARAMS.items() if (spec.config or "").startswith(f"{section}."))
                raise ValueError(f"{type(self).__name__} params ({names}): {exc}") from None

    def clock_now(self) -> float:
        """The injected clock's time. A reading more than :data:`~ocular_skill.clock.CLOCK_BACK_TOLERANCE` below this
        behaviour's last one is a new time base (a looped bag played with ``--clock``, a simulator reset): the run
        restarts (:func:`~ocular_skill.behaviours.timebase.restart_run`) before the time is returned. A behaviour
        whose state depends on time reads it here."""
        now: float = self.context.clock.now()
        if now < self._clock_floor:
            from ocular_skill.behaviours.timebase import restart_run

            restart_run(self, now, self._clock_floor, CLOCK_BACK_TOLERANCE)
        self._clock_floor = now - CLOCK_BACK_TOLERANCE
        return now

    def param_or(self, name: str, default: Any) -> Any:
        """The parameter ``name`` if the tree set it, else ``default`` (typically the config's value)."""
        value = self.params[name]
        return default if value is None else value

    # -- blackboard access by logical key name (remaps applied) -------------------------------------
    def read(self, key: str, default: Any = None) -> Any:
        """The value of declared key ``key``, or ``default`` when it was never written."""
        if Blackboard.activity_stream is None:
            slot = self._reads.get(key) or self._slot(key, False)
            if slot is not None:
                return Blackboard.storage.get(slot, default)
        name = self.key_names[key]
        return self.blackboard.get(name) if self.blackboard.exists(name) else default

    def _slot(self, key: str, write: bool) -> str | None:
        """The storage key of declared key ``key`` (:meth:`KeyClient.slot`), remembered; None: the client's own
        path (a key it did not register, no write access, not a :class:`KeyClient`: py_trees' errors)."""
        bb = self.blackboard
        slot = bb.slot(self.key_names[key], write) if isinstance(bb, KeyClient) else None
        if slot is not None:
            (self._writes if write else self._reads)[key] = slot
        return slot

    def read_as(self, key: str, cls: type[T]) -> T | None:
        """The value of declared key ``key`` if it is a ``cls``, None when it is unset or None.

        Anything else raises :class:`BehaviourFailure` naming the key and both types (the tick fails with it):
        a broken producer upstream is a failure of this tick, never a crash deeper in the core. As in typing,
        an ``int`` (not a ``bool``) is accepted where a ``float`` is asked for, and returned as a float."""
        slot = self._reads.get(key)  # read() inlined, as in require(): the typed reads are most of a tick's reads
        value = Blackboard.storage.get(slot) if slot is not None and Blackboard.activity_stream is None \
            else self.read(key)
        if value is None or isinstance(value, cls):
            return value
        return self._typed(key, value, cls)

    def require(self, key: str, cls: type[T], missing: str | None = None) -> T:
        """Like :meth:`read_as`, but an unset or None value is a :class:`BehaviourFailure` too, with the reason
        ``missing`` (default ``"no <key>"``)."""
        slot = self._reads.get(key)
        value = Blackboard.storage.get(slot) if slot is not None and Blackboard.activity_stream is None \
            else self.read(key)
        if value is None:
            raise BehaviourFailure(missing if missing is not None else f"no {key}")
        return value if isinstance(value, cls) else self._typed(key, value, cls)

    @staticmethod
    def _typed(key: str, value: Any, cls: type[T]) -> T:
        """``value`` (of ``key``, not None and not a ``cls``) as a ``cls``: an int where a float is asked for, else a
        :class:`BehaviourFailure` naming the key and both types."""
        if cls is float and isinstance(value, int) and not isinstance(value, bool):
            return float(value)  # type: ignore[return-value]
        raise BehaviourFailure(f"{key} is {_a(type(value).__name__)}, not {_a(cls.__name__)}")

    def write(self, key: str, value: Any) -> None:
        if Blackboard.activity_stream is None:
            slot = self._writes.get(key) or self._slot(key, True)
            if slot is not None:
                Blackboard.storage[slot] = value
                return
        self.blackboard.set(self.key_names[key], value, overwrite=True)

    # -- tick -------------------------------------------------------------------------------------
    def update(self) -> Status:
        if self.NEEDS_SETUP and not self.is_set_up:
            self.failures += 1
            self._failed = NOT_SET_UP
            self._clear_outputs()
            return self.fail(NOT_SET_UP)
        try:
            status = self.step()
        except BehaviourFailure as failure:  # expected: bad input, unavailable resource
            status = self.fail(str(failure))
        except Exception as exc:  # a programming error: re-raised in strict mode, else the tree goes on
            if is_strict():
                self._clear_outputs()
                raise
            self._count_exception(exc)
            status = FAILURE
        except BaseException:  # Ctrl-C, SystemExit mid-step: gone, but no earlier frame's value left behind
            self._clear_outputs()
            raise
        if status is FAILURE:  # for /diagnostics: an identity check a tick; on FAILURE an increment and a store
            self.failures += 1
            self._failed = self._feedback  # a deferred feedback stays unformatted until last_failure is read
            self._clear_outputs()
        return status

    def _clear_outputs(self) -> None:
        """None under every key of :attr:`CLEARED_ON_FAILURE` (this tick failed)."""
        for key in self.CLEARED_ON_FAILURE:
            self.write(key, None)

    def _count_exception(self, exc: Exception) -> None:
        """An unexpected exception of this tick (production mode): its ``Type: message`` as the feedback and
        ``last_exception``, counted, logged (:meth:`_log_exception`)."""
        self.feedback_message = self.last_exception = f"{type(exc).__name__}: {exc}"
        self.exceptions += 1
        self._log_exception()

    def _log_exception(self) -> None:
        """Log the exception just counted: the first one, then at most one line per :data:`EXCEPTION_LOG_PERIOD`
        with how many were raised since (a behaviour raising on every tick would log 30 lines a second; the
        ``<node>: tree`` status in ``/diagnostics`` counts every one)."""
        now = time.monotonic()
        if now - self._exception_logged_at < EXCEPTION_LOG_PERIOD:
            return
        raised = self.exceptions - self._exceptions_logged
        since = f" ({raised} raised since the last such line)" if self._exceptions_logged and raised > 1 else ""
        self._exception_logged_at, self._exceptions_logged = now, self.exceptions
        self.logger.warning(f"{self.name}: {self.feedback_message}{since}")

    @property
    def last_failure(self) -> str:
        """The feedback of the last tick that failed ("" if none yet): why a behaviour failed now and then, once
        later ticks said something else."""
        failed = self._failed
        if not isinstance(failed, str):
            failed = self._failed = failed[0].format(*failed[1])
        return failed

    def step(self) -> Status:
        """One non-blocking tick; subclasses implement this (raise :class:`BehaviourFailure` or return
        :meth:`fail` for an expected failure)."""
        raise NotImplementedError

    def fail(self, reason: str) -> Status:
        """Return FAILURE with ``reason`` as the feedback message."""
        self.feedback_message = reason
        return FAILURE

    def succeed(self, message: str = "", *args: Any) -> Status:
        """Return SUCCESS with ``message`` as the feedback message: ``message.format(*args)`` when ``args`` are
        given, formatted only when the message is read (:meth:`LeanBehaviour.defer_feedback`)."""
        self._feedback = (message, args) if args else message  # defer_feedback() without the call
        return SUCCESS
