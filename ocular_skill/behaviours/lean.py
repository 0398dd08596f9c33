"""What a tick costs outside the behaviours' own work, made small (issue 12: the tree overhead, the same work
called directly vs through py_trees, was 9.5 % of the tick at 10 objects).

Two costs dominated, both per node and per tick:

- py_trees' blackboard client: every ``get`` / ``exists`` / ``set`` resolves the absolute name, checks the access
  sets and goes through ``__getattr__`` / ``__setattr__`` (``exists`` is a ``get``; our ``read`` is an
  ``exists`` and a ``get``): about 5 µs a read and 3 µs a write on one core here, with 40-50 accesses a tick.
  :class:`KeyClient` resolves each registered key once (absolute name, remapping, read/write access) and then
  reads and writes the blackboard's storage directly. It is still the py_trees client: keys are registered with
  ``register_key`` and show in py_trees' tools; a key the client did not register, nested names (``a.b``), a
  write without ``overwrite`` and any access while py_trees' activity stream is on take py_trees' own path, so
  access errors and the activity log are exactly py_trees'. :class:`~ocular_skill.behaviours.base.OcularBehaviour`
  goes one layer further: it keeps the storage key of each of its logical keys (:meth:`KeyClient.slot`, in dicts
  from :meth:`KeyClient.cache` that the client empties on every (un)registration) and reads and writes the storage
  itself, on the same conditions (hot, one core: a ``read`` 0.93 -> 0.33 us, a ``write`` 0.54 -> 0.34 us).
- ``Behaviour.tick`` / ``stop`` format two debug strings per node and tick (``f"{status}->{new_status}"``), even
  when py_trees' logging level drops them, and check the returned status against a fresh ``list(Status)``.
  :class:`LeanBehaviour` runs the same steps (initialise when not RUNNING, update, an invalid status becomes
  INVALID, stop when not RUNNING, set the status, yield) and defers to py_trees' own methods whenever py_trees'
  logging level is DEBUG, so debug output is unchanged.
- Every ``stop`` (a leaf is stopped twice a tick under a Sequence without memory: by the restarting parent and
  after its own tick) builds a fresh ``tick()`` generator for the ``iterator`` attribute, which py_trees never
  reads: :class:`LazyIterator` builds it when it is read.
- Each behaviour formats a feedback message every tick (floats with ``:.2f``: 0.3-0.6 us hot), which is read only
  by a display, a log or a test: :meth:`LeanBehaviour.defer_feedback` keeps the template and its arguments and
  ``feedback_message`` formats them on its first read, to the same string.
"""

from __future__ import annotations

import typing

import py_trees
from py_trees.blackboard import Blackboard, Client
from py_trees.common import Access, Status

from ocular_skill.allocator import tune

# Status members as module globals: ``Status.SUCCESS`` is an attribute lookup through the Enum metaclass, 0.20 us
# against 0.02 us for a global (Python 3.11, hot); the default tree's tick reads them about 80 times (issue 12)
SUCCESS, FAILURE, RUNNING, INVALID = Status.SUCCESS, Status.FAILURE, Status.RUNNING, Status.INVALID


class KeyClient(Client):
    """A py_trees blackboard client with a direct path for the keys it registered (module docstring)."""

    def __init__(self, *, name: str | None = None, namespace: str | None = None) -> None:
        super().__init__(name=name, namespace=namespace)
        object.__setattr__(self, "_routes", {})  # Client.__setattr__ would write a blackboard variable
        object.__setattr__(self, "_caches", [])  # see cache()

    def cache(self) -> dict[str, str]:
        """A new, empty dict for its owner to keep storage keys from :meth:`slot` in; the client empties it whenever
        a key is (un)registered, as it does its own routes, so an owner never uses a stale route."""
        cache: dict[str, str] = {}
        object.__getattribute__(self, "_caches").append(cache)
        return cache

    def slot(self, name: str, write: bool) -> str | None:
        """The storage key a registered key ``name`` reads from (``write``: writes to, needing write access);
        None when py_trees' own path must decide (see :meth:`_route`). Valid only while the activity stream is
        off, as the direct path itself."""
        route = self._route(name)
        if route is None or (write and not route[1]):
            return None
        return route[0]

    def _route(self, name: str) -> tuple[str, bool] | None:
        """(storage key, writable) of a registered key ``name``; None: py_trees' own path decides."""
        routes: dict[str, tuple[str, bool]] = object.__getattribute__(self, "_routes")
        route = routes.get(name)
        if route is None:
            if "." in name:
                return None  # nested attribute access: py_trees resolves it
            key = Blackboard.absolute_name(self.namespace, name)
            writable = key in self.write or key in self.exclusive
            if not writable and key not in self.read:
                return None  # not registered: py_trees raises its access error
            route = routes[name] = (self.remappings[key], writable)
        return route

    def get(self, name: str) -> typing.Any:
        if Blackboard.activity_stream is None:
            route = self._route(name)
            if route is not None:
                try:
                    return Blackboard.storage[route[0]]
                except KeyError:
                    raise KeyError(f"client '{self.name}' tried to access '{route[0]}' but it does not yet exist "
                                   "on the blackboard") from None
        return super().get(name)

    def exists(self, name: str) -> bool:
        if Blackboard.activity_stream is None:
            route = self._route(name)
            if route is not None:
                return route[0] in Blackboard.storage
        return super().exists(name)

    def set(self, name: str, value: typing.Any, overwrite: bool = True) -> bool:
        if overwrite and Blackboard.activity_stream is None:
            route = self._route(name)
            if route is not None and route[1]:
                Blackboard.storage[route[0]] = value
                return True
        return super().set(name, value, overwrite)

    def register_key(self, key: str, access: Access, required: bool = False, remap_to: str | None = None) -> None:
        super().register_key(key=key, access=access, required=required, remap_to=remap_to)
        self._forget_routes()

    def unregister_key(self, key: str, clear: bool = True, update_namespace_cache: bool = True) -> None:
        super().unregister_key(key, clear=clear, update_namespace_cache=update_namespace_cache)
        self._forget_routes()

    def _forget_routes(self) -> None:
        object.__getattribute__(self, "_routes").clear()
        for cache in object.__getattribute__(self, "_caches"):
            cache.clear()


_logging = py_trees.logging  # read as _logging.level < _INFO in the tick: debugging() without the call
_INFO = py_trees.logging.Level.INFO


def debugging() -> bool:
    """Whether py_trees logs at DEBUG (then its own tick and stop run, with their debug strings)."""
    return bool(_logging.level < _INFO)


_OWN_TICK_ONCE: dict[type, bool] = {}  # _stands_for_tick's answer for a class, once worked out


def _stands_for_tick(kind: type) -> bool:
    """Whether ``kind``'s ``_tick_once`` (the steps of its ``tick()`` without generators) comes from a class at
    least as derived as its ``tick`` does; False when it has none."""
    own = _OWN_TICK_ONCE.get(kind)
    if own is None:
        mro = kind.__mro__
        once = next((i for i, c in enumerate(mro) if "_tick_once" in vars(c)), None)
        tick = next(i for i, c in enumerate(mro) if "tick" in vars(c))
        own = _OWN_TICK_ONCE[kind] = once is not None and once <= tick
    return own


def lean_tick_once(node: py_trees.behaviour.Behaviour) -> bool:
    """Whether ``node``'s ``_tick_once`` stands for iterating its ``tick()``: py_trees does not log at DEBUG, the
    instance has no ``tick`` of its own, and in its class's MRO ``_tick_once`` comes from a class at least as
    derived as ``tick`` does. So a subclass that overrides ``tick`` alone, also under a class that overrides both
    (as ``RosSkill`` does), and any plain py_trees node, is ticked through its ``tick``."""
    if _logging.level < _INFO or "tick" in node.__dict__:
        return False
    return _stands_for_tick(type(node))


def tick_child(child: py_trees.behaviour.Behaviour, deciding: typing.Callable[[Status], bool]) -> None:
    """Tick ``child`` of a composite's ``_tick_once`` as that composite's generator tick would: by the child's
    ``_tick_once`` when :func:`lean_tick_once`, else by iterating its ``tick()`` until it yields itself with a
    status the composite decides on (``deciding``), where py_trees' composite stops iterating it (code after that
    yield never runs). A composite calls its children's ``_tick_once``, not ``tick_once``, as py_trees' call
    their ``tick()``: a ``tick_once`` override matters at the root only, there as in py_trees."""
    if _logging.level >= _INFO and "tick" not in child.__dict__:  # lean_tick_once without the call
        own = _OWN_TICK_ONCE.get(type(child))
        if own or (own is None and _stands_for_tick(type(child))):
            child._tick_once()  # type: ignore[attr-defined]
            return
    for node in child.tick():
        if node is child and deciding(node.status):
            break


def take_status(node: py_trees.behaviour.Behaviour, new_status: typing.Any) -> None:
    """The end of py_trees' ``Behaviour.tick`` without its debug strings: a status that is not one is logged and
    becomes INVALID, a finished one stops ``node``, and ``node`` takes it (lean behaviours and decorators)."""
    if not isinstance(new_status, Status):
        node.logger.error(f"A behaviour returned an invalid status, setting to INVALID [{new_status}][{node.name}]")
        new_status = INVALID
    if new_status != RUNNING:
        node.stop(new_status)
    node.status = new_status


class LazyIterator:
    """py_trees' ``iterator`` attribute (a fresh ``tick()`` generator, set at every ``stop()``) made on first read
    instead: a node stopped twice a tick builds no generator nobody iterates (py_trees never reads it). A stop sets
    ``_iterator`` to None; reading ``iterator`` then gives ``self.tick()``, as py_trees' would be, kept until the
    next stop."""

    _iterator: typing.Iterator[py_trees.behaviour.Behaviour] | None = None

    @property
    def iterator(self) -> typing.Iterator[py_trees.behaviour.Behaviour]:
        it = self._iterator
        if it is None:
            it = self._iterator = self.tick()  # type: ignore[attr-defined]
        return it

    @iterator.setter
    def iterator(self, value: typing.Iterator[py_trees.behaviour.Behaviour] | None) -> None:
        self._iterator = value


class LeanTickOnce:
    """``tick_once`` for the lean nodes: their ``_tick_once`` (the steps of their ``tick`` without generators)
    when :func:`lean_tick_once`, else py_trees' own (iterating ``tick()``)."""

    def tick_once(self) -> None:
        if lean_tick_once(self):  # type: ignore[arg-type]
            self._tick_once()  # type: ignore[attr-defined]
        else:
            super().tick_once()  # type: ignore[misc]


class LeanBehaviour(LazyIterator, LeanTickOnce, py_trees.behaviour.Behaviour):
    """A py_trees behaviour whose blackboard clients are :class:`KeyClient` s and whose tick formats no debug
    strings unless py_trees logs at DEBUG (module docstring). Building one tunes the process's malloc for the
    tick once (:func:`ocular_skill.allocator.tune`)."""

    def __init__(self, name: str) -> None:
        tune()
        self._feedback: str | tuple[str, tuple[typing.Any, ...]] = ""
        super().__init__(name)

    @property
    def feedback_message(self) -> str:
        """py_trees' feedback message; one given to :meth:`defer_feedback` is formatted on the first read."""
        message = self._feedback
        if not isinstance(message, str):
            message = self._feedback = message[0].format(*message[1])
        return message

    @feedback_message.setter
    def feedback_message(self, value: str) -> None:
        self._feedback = value

    def defer_feedback(self, template: str, *args: typing.Any) -> None:
        """Set the feedback message to ``template.format(*args)``, formatted when (if ever) it is read; ``args``
        must be values that do not change in the meantime (numbers, strings)."""
        self._feedback = (template, args) if args else template

    def attach_blackboard_client(self, name: str | None = None, namespace: str | None = None) -> Client:
        if name is None:
            count = len(self.blackboards)
            name = self.name if count == 0 else f"{self.name}-{count}"
        client = KeyClient(name=name, namespace=namespace)
        self.blackboards.append(client)
        return client

    def tick(self) -> typing.Iterator[py_trees.behaviour.Behaviour]:
        if _logging.level < _INFO:
            yield from super().tick()
            return
        if self.status != RUNNING:
            self.initialise()
        take_status(self, self.update())
        yield self

    def _tick_once(self) -> None:
        """The steps of :meth:`tick` without the generator."""
        if self.status != RUNNING:
            self.initialise()
        take_status(self, self.update())

    def stop(self, new_status: Status) -> None:
        if _logging.level < _INFO:
            super().stop(new_status)
            return
        self.terminate(new_status)
        self.status = new_status
        self._iterator = None  # LazyIterator: the next read of iterator gives a fresh tick()
