"""The base of every ocular behaviour: declared parameters, declared (remappable) blackboard keys, a shared
context, and a tick that never raises.

Each concrete behaviour declares

- ``PARAMS``: parameter name -> :class:`~ocular_skill.tree.params.Param` (type, default, one-line doc). The
  YAML loader validates and coerces ``params:`` against these, and they are the behaviour's constructor keywords.
- ``KEYS``: logical blackboard key -> access (``"r"``, ``"w"`` or ``"rw"``). ``remap`` maps a logical key to
  another blackboard key; every key lives under the context's namespace (default ``/ocular``).

and implements :meth:`OcularBehaviour.step` instead of ``update``: an exception escaping ``step`` becomes
FAILURE with the exception as ``feedback_message``, so one bad frame never takes the tree down.
"""

from __future__ import annotations

import typing
from collections import deque
from dataclasses import dataclass, field
from typing import Any, ClassVar

import py_trees
from py_trees.common import Access, Status

from ocular_skill.clock import Clock, MonotonicClock
from ocular_skill.config import OcularConfig
from ocular_skill.events import Event
from ocular_skill.tree.params import Param  # behaviour authors import it from here
from ocular_skill.yamlsupport import coerce

# py_trees WRITE access may read too; "rw" documents that a behaviour reads back what it (or others) wrote.
EVENTS_KEPT = 1000
"""Events an :class:`OcularContext` keeps in memory (about a quarter of an hour of answers)."""

ACCESS = {"r": Access.READ, "w": Access.WRITE, "rw": Access.WRITE}


@dataclass
class OcularContext:
    """What the behaviours of one skill instance share that is not blackboard data.

    ``config`` holds the tunables, ``clock`` the injected time, ``store`` the object store (created lazily from
    ``config.store.directory`` if None), ``source`` the frame source (anything with ``latest()`` returning
    ``(RGBDFrame | None, Skeleton | None)``), ``publish`` the hook called with each published result, and
    ``namespace`` the blackboard namespace of this skill instance.
    """

    config: OcularConfig = field(default_factory=OcularConfig)
    clock: Clock = field(default_factory=MonotonicClock)
    store: Any = None
    source: Any = None
    publish: typing.Callable[[Any], None] | None = None
    namespace: str = "/ocular"
    events: deque[tuple[float, str, dict[str, Any]]] = field(default_factory=lambda: deque(maxlen=EVENTS_KEPT))
    event_hook: typing.Callable[[float, str, dict[str, Any]], None] | None = None

    def emit(self, kind: str, **data: Any) -> None:
        """Record an event (learn started/finished, answer published, ...) with the clock's time.

        Only the last :data:`EVENTS_KEPT` are kept (a robot runs for days); ``event_hook`` sees every one."""
        t = self.clock.now()
        self.events.append(Event(t, kind, data))
        if self.event_hook is not None:
            self.event_hook(t, kind, data)


class OcularBehaviour(py_trees.behaviour.Behaviour):
    """Base class: validated params, remappable declared keys, exception-safe ticks. See the module doc."""

    PARAMS: ClassVar[dict[str, Param]] = {}
    KEYS: ClassVar[dict[str, str]] = {}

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
        unknown = set(remap) - set(self.KEYS)
        if unknown:
            raise ValueError(f"{type(self).__name__}: cannot remap undeclared key(s) {sorted(unknown)}; "
                             f"declared: {sorted(self.KEYS)}")
        self.key_names = {k: remap.get(k, k) for k in self.KEYS}
        self.configure()  # before any key is registered: a bad value leaves no blackboard client behind
        self.blackboard = self.attach_blackboard_client(name=self.name, namespace=self.context.namespace)
        for logical, access in self.KEYS.items():
            self.blackboard.register_key(key=self.key_names[logical], access=ACCESS[access])

    def configure(self) -> None:
        """Check the params against the config and set cheap per-instance state (no I/O: that is setup()).

        Runs inside ``__init__`` once ``self.params`` and ``self.context`` are set; raise ``ValueError`` for a
        bad value so the tree fails when it is built, not mid-run."""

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

    def param_or(self, name: str, default: Any) -> Any:
        """The parameter ``name`` if the tree set it, else ``default`` (typically the config's value)."""
        value = self.params[name]
        return default if value is None else value

    # -- blackboard access by logical key name (remaps applied) -------------------------------------
    def read(self, key: str, default: Any = None) -> Any:
        """The value of declared key ``key``, or ``default`` when it was never written."""
        name = self.key_names[key]
        return self.blackboard.get(name) if self.blackboard.exists(name) else default

    def write(self, key: str, value: Any) -> None:
        self.blackboard.set(self.key_names[key], value, overwrite=True)

    # -- tick -------------------------------------------------------------------------------------
    def update(self) -> Status:
        try:
            return self.step()
        except Exception as exc:  # a tick never raises out of the tree
            self.feedback_message = f"{type(exc).__name__}: {exc}"
            self.logger.warning(f"{self.name}: {self.feedback_message}")
            return Status.FAILURE

    def step(self) -> Status:
        """One non-blocking tick; subclasses implement this."""
        raise NotImplementedError

    def fail(self, reason: str) -> Status:
        """Return FAILURE with ``reason`` as the feedback message."""
        self.feedback_message = reason
        return Status.FAILURE

    def succeed(self, message: str = "") -> Status:
        self.feedback_message = message
        return Status.SUCCESS
