"""The bus interface node logic talks to, and `InMemoryBus` for unit tests of node logic.

A `Bus` offers the few Zenoh primitives the protocol uses: publish/subscribe on key expressions,
liveliness tokens, and queryables with get. Node logic depends only on this module;
`protocol.zenoh_bus.ZenohBus` implements it on Zenoh, `InMemoryBus` in-process.

Contract shared by both implementations:

- Keys are Zenoh key expressions (``/``-separated non-empty chunks; a chunk ``*`` matches one
  chunk, ``**`` any number including zero) in canonical form (no ``**/**``, no ``**/*``).
  ``#``, ``?``, ``$`` and chunks starting with ``@`` are refused (the Zenoh DSL and verbatim
  chunks are not used by the protocol). `publish`, `declare_liveliness` and `declare_queryable`
  take concrete keys (no wildcard); subscriptions and queries take any expression.
- A session sees its own publications, tokens and queryables.
- User callbacks never raise into the bus: an exception is caught, logged, and counted in
  `Bus.callback_errors`; later messages are still delivered. A queryable handler that raises
  sends no reply.
- `close()` closes every handle the bus created, then the bus; using a closed bus raises
  `protocol.errors.BusClosed`. Closing a handle twice is a no-op. A bus is a context manager.
- Callbacks may publish; they must not call `query` (on Zenoh that would wait on the thread
  that delivers the replies).
"""

from __future__ import annotations

import functools
import logging
import math
import queue
import threading
from abc import ABC, abstractmethod
from collections import deque
from collections.abc import Callable
from typing import Any, Final, TypeVar

from protocol.errors import BusClosed, InvalidKey

__all__ = [
    "Bus",
    "drain",
    "Callback",
    "Handle",
    "InMemoryBus",
    "InMemoryHub",
    "LivelinessCallback",
    "QueryHandler",
    "Queryable",
    "Subscription",
    "Token",
    "intersects",
    "is_concrete",
    "validate_key_expr",
]

logger = logging.getLogger(__name__)

Callback = Callable[[str, bytes], Any]
"""``callback(key, payload)`` for a received publication (key is concrete)."""

LivelinessCallback = Callable[[str, bool], Any]
"""``callback(key, alive)``: a token appeared (True) or disappeared (False)."""

QueryHandler = Callable[[str, bytes], "bytes | None"]
"""``handler(query_key_expr, query_payload) -> reply payload`` (None: no reply)."""

_FORBIDDEN: Final = frozenset("#?$")

_T = TypeVar("_T")


def validate_key_expr(key_expr: str, *, concrete: bool = False) -> str:
    """Check a key expression against the rules in the module docstring.

    Args:
        key_expr: e.g. ``swarm/s1/query/alice/*``.
        concrete: also refuse wildcards (for keys that are put, declared or replied on).

    Returns:
        ``key_expr`` unchanged.

    Raises:
        InvalidKey: naming the rule broken.
    """
    if not isinstance(key_expr, str):
        raise InvalidKey(f"key expression must be a str, got {type(key_expr).__name__}")
    bad = _FORBIDDEN.intersection(key_expr)
    if bad:
        raise InvalidKey(f"key expression may not contain {sorted(bad)}, got {key_expr!r}")
    chunks = key_expr.split("/")
    previous = ""
    for chunk in chunks:
        if not chunk:
            raise InvalidKey(f"key expression has an empty chunk, got {key_expr!r}")
        if chunk.startswith("@"):
            raise InvalidKey(f"verbatim chunks ('@...') are not supported, got {key_expr!r}")
        if "*" in chunk:
            if chunk not in ("*", "**"):
                raise InvalidKey(f"'*' must be a whole chunk '*' or '**', got {key_expr!r}")
            if concrete:
                raise InvalidKey(f"expected a concrete key (no wildcard), got {key_expr!r}")
            if previous == "**":
                raise InvalidKey(
                    f"key expression is not canonical ('**/{chunk}' must be written "
                    f"'{'**' if chunk == '**' else '*/**'}'), got {key_expr!r}"
                )
        previous = chunk
    return key_expr


def is_concrete(key_expr: str) -> bool:
    """Whether a (valid) key expression has no wildcard chunk."""
    return "*" not in key_expr


@functools.lru_cache(maxsize=4096)
def _chunks(key_expr: str) -> tuple[str, ...]:
    return tuple(key_expr.split("/"))


def intersects(a: str, b: str) -> bool:
    """Whether two key expressions match at least one common key (Zenoh's ``intersects``).

    Args:
        a: a valid key expression.
        b: a valid key expression.

    Returns:
        True when some concrete key belongs to both sets.
    """
    ca, cb = _chunks(a), _chunks(b)
    if "*" not in a and "*" not in b:
        return ca == cb
    na, nb = len(ca), len(cb)
    memo: dict[tuple[int, int], bool] = {}

    def walk(i: int, j: int) -> bool:
        key = (i, j)
        if key in memo:
            return memo[key]
        if i == na or j == nb:
            # what is left on one side must be able to match zero chunks
            rest = ca[i:] if j == nb else cb[j:]
            result = all(c == "**" for c in rest)
        elif ca[i] == "**":
            result = walk(i + 1, j) or walk(i, j + 1)
        elif cb[j] == "**":
            result = walk(i, j + 1) or walk(i + 1, j)
        else:
            result = (ca[i] == "*" or cb[j] == "*" or ca[i] == cb[j]) and walk(i + 1, j + 1)
        memo[key] = result
        return result

    return walk(0, 0)


class Handle:
    """A subscription, liveliness token or queryable; `close()` undeclares it.

    Attributes:
        key_expr: the key expression it was declared on.
    """

    def __init__(self, key_expr: str, closer: Callable[[], None]) -> None:
        self.key_expr = key_expr
        self._closer: Callable[[], None] | None = closer
        self._lock = threading.Lock()

    @property
    def closed(self) -> bool:
        return self._closer is None

    def close(self) -> None:
        """Undeclare (idempotent)."""
        with self._lock:
            closer, self._closer = self._closer, None
        if closer is not None:
            closer()

    def __enter__(self) -> Handle:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        state = "closed" if self.closed else "open"
        return f"{type(self).__name__}({self.key_expr!r}, {state})"


Subscription = Handle
Token = Handle
Queryable = Handle


class Bus(ABC):
    """The transport node logic uses (see the module docstring for the contract)."""

    def __init__(self) -> None:
        self._state_lock = threading.Lock()
        self._closed = False
        self._handles: set[Handle] = set()
        self._callback_errors = 0
        self._last_callback_error: BaseException | None = None

    # -- the interface ------------------------------------------------------------------------

    @abstractmethod
    def publish(self, key: str, payload: bytes) -> None:
        """Put ``payload`` under the concrete ``key``."""

    @abstractmethod
    def subscribe(self, key_expr: str, callback: Callback) -> Handle:
        """Call ``callback(key, payload)`` for every publication whose key matches."""

    @abstractmethod
    def declare_liveliness(self, key: str) -> Handle:
        """Declare a liveliness token on the concrete ``key`` until the handle or bus closes."""

    @abstractmethod
    def subscribe_liveliness(
        self, key_expr: str, callback: LivelinessCallback, history: bool = True
    ) -> Handle:
        """Call ``callback(key, alive)`` when a matching token appears or disappears.

        Args:
            key_expr: the tokens to watch.
            callback: receives each token's key and True (appeared) or False (gone).
            history: also report the tokens alive at declaration time (as True).
        """

    @abstractmethod
    def declare_queryable(self, key: str, handler: QueryHandler) -> Handle:
        """Answer queries matching the concrete ``key`` with ``handler(key_expr, payload)``.

        The reply (if the handler returns bytes) is sent on ``key``.
        """

    @abstractmethod
    def query(
        self, key_expr: str, payload: bytes = b"", timeout_s: float = 1.0
    ) -> list[tuple[str, bytes]]:
        """Ask every matching queryable; wait for all replies or ``timeout_s`` [s].

        Returns:
            ``(reply key, reply payload)`` pairs, in no particular order.
        """

    @abstractmethod
    def close(self) -> None:
        """Close every handle, then the bus (idempotent)."""

    # -- shared plumbing ----------------------------------------------------------------------

    @property
    def closed(self) -> bool:
        return self._closed

    @property
    def callback_errors(self) -> int:
        """Number of exceptions raised by user callbacks and handlers (caught, logged)."""
        return self._callback_errors

    @property
    def last_callback_error(self) -> BaseException | None:
        """The most recent exception counted in `callback_errors`, or None."""
        return self._last_callback_error

    def _run_user(self, fn: Callable[..., Any], *args: Any) -> Any:
        """Run a user callback; catch, log and count what it raises (returns None then)."""
        try:
            return fn(*args)
        except Exception as err:  # the callback's error must not reach the transport thread
            with self._state_lock:
                self._callback_errors += 1
                self._last_callback_error = err
            logger.exception("bus callback %r raised on %r", fn, args[0] if args else None)
            return None

    def _check_open(self) -> None:
        if self._closed:
            raise BusClosed(f"{type(self).__name__} is closed")

    @staticmethod
    def _check_payload(payload: object) -> bytes:
        if not isinstance(payload, (bytes, bytearray, memoryview)):
            raise TypeError(f"payload must be bytes, got {type(payload).__name__}")
        return bytes(payload)

    @staticmethod
    def _check_callback(callback: object) -> None:
        if not callable(callback):
            raise TypeError(f"callback must be callable, got {type(callback).__name__}")

    @staticmethod
    def _check_timeout(timeout_s: object) -> float:
        if (type(timeout_s) is int or type(timeout_s) is float) and (  # exact: no bool
            math.isfinite(timeout_s) and timeout_s > 0
        ):
            return float(timeout_s)
        raise ValueError(f"timeout_s must be a positive finite number, got {timeout_s!r}")

    def _register(self, handle: Handle) -> Handle:
        with self._state_lock:
            if self._closed:
                closed = True
            else:
                closed = False
                self._handles.add(handle)
        if closed:
            handle.close()
            self._check_open()
        return handle

    def _forget(self, handle: Handle) -> None:
        with self._state_lock:
            self._handles.discard(handle)

    def _take_handles(self) -> list[Handle] | None:
        """Mark closed; return the open handles (None if already closed)."""
        with self._state_lock:
            if self._closed:
                return None
            self._closed = True
            handles, self._handles = list(self._handles), set()
        return handles

    def __enter__(self) -> Bus:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class _Entry:
    """One declaration on an `InMemoryHub`."""

    __slots__ = ("bus", "key_expr", "fn", "handle")

    def __init__(self, bus: InMemoryBus, key_expr: str, fn: Callable[..., Any]) -> None:
        self.bus = bus
        self.key_expr = key_expr
        self.fn = fn
        self.handle: Handle | None = None

    @property
    def live(self) -> bool:
        return self.handle is not None and not self.handle.closed and not self.bus.closed


class InMemoryHub:
    """The in-process "router" several `InMemoryBus` sessions share.

    Deliveries are queued and run in order, synchronously: the outermost `publish` (or token
    change) returns after every callback it caused (including those caused by publications
    from inside callbacks) has run. A publish from another thread while one thread is
    delivering is queued and delivered by that thread.
    """

    def __init__(self) -> None:
        self._lock = threading.RLock()
        self._subscribers: list[_Entry] = []
        self._liveliness_subscribers: list[_Entry] = []
        self._queryables: list[_Entry] = []
        self._tokens: list[_Entry] = []
        self._pending: deque[Callable[[], None]] = deque()
        self._delivering = False

    def alive_keys(self, key_expr: str = "**") -> list[str]:
        """Sorted keys of the live tokens matching ``key_expr`` (for inspection in tests)."""
        validate_key_expr(key_expr)
        with self._lock:
            return sorted({e.key_expr for e in self._tokens if intersects(key_expr, e.key_expr)})

    def _enqueue(self, jobs: list[Callable[[], None]]) -> None:
        with self._lock:
            self._pending.extend(jobs)
            if self._delivering:
                return
            self._delivering = True
        while True:
            with self._lock:
                if not self._pending:
                    self._delivering = False
                    return
                job = self._pending.popleft()
            try:
                job()  # user exceptions are caught inside; this is for KeyboardInterrupt & co.
            except BaseException:
                with self._lock:
                    self._delivering = False
                raise

    def _add(self, registry: list[_Entry], entry: _Entry) -> None:
        with self._lock:
            registry.append(entry)

    def _remove(self, registry: list[_Entry], entry: _Entry) -> None:
        with self._lock:
            if entry in registry:
                registry.remove(entry)

    def _token_count(self, key: str) -> int:
        return sum(1 for e in self._tokens if e.key_expr == key)


def _deliver(entry: _Entry, *args: Any) -> Callable[[], None]:
    def job() -> None:
        if entry.live:
            entry.bus._run_user(entry.fn, *args)

    return job


class InMemoryBus(Bus):
    """A `Bus` in one process, with Zenoh's key-expression matching, for unit tests.

    Several buses sharing one `InMemoryHub` behave like client sessions of one router: closing
    a bus removes its tokens (liveliness subscribers elsewhere see ``alive=False``), its
    subscriptions and its queryables. Several tokens on one key count as one: the key is
    reported alive when the first appears and gone when the last disappears.

    Args:
        hub: the hub to join; a new private one when None.
    """

    def __init__(self, hub: InMemoryHub | None = None) -> None:
        super().__init__()
        self.hub = hub if hub is not None else InMemoryHub()

    def publish(self, key: str, payload: bytes) -> None:
        self._check_open()
        validate_key_expr(key, concrete=True)
        data = self._check_payload(payload)
        hub = self.hub
        with hub._lock:
            targets = [e for e in hub._subscribers if e.live and intersects(e.key_expr, key)]
        hub._enqueue([_deliver(e, key, data) for e in targets])

    def subscribe(self, key_expr: str, callback: Callback) -> Handle:
        self._check_open()
        validate_key_expr(key_expr)
        self._check_callback(callback)
        return self._declare(self.hub._subscribers, key_expr, callback)

    def declare_liveliness(self, key: str) -> Handle:
        self._check_open()
        validate_key_expr(key, concrete=True)
        hub = self.hub
        entry = _Entry(self, key, lambda: None)
        handle = Handle(key, lambda: self._drop_token(entry))
        entry.handle = handle
        with hub._lock:
            first = hub._token_count(key) == 0
            hub._tokens.append(entry)
            targets = self._liveliness_targets(key) if first else []
        self._register(handle)
        hub._enqueue([_deliver(e, key, True) for e in targets])
        return handle

    def _drop_token(self, entry: _Entry) -> None:
        hub = self.hub
        with hub._lock:
            if entry not in hub._tokens:
                return
            hub._tokens.remove(entry)
            last = hub._token_count(entry.key_expr) == 0
            targets = self._liveliness_targets(entry.key_expr) if last else []
        if entry.handle is not None:  # set by declare_liveliness before the token can drop
            self._forget(entry.handle)
        hub._enqueue([_deliver(e, entry.key_expr, False) for e in targets])

    def _liveliness_targets(self, key: str) -> list[_Entry]:
        entries = self.hub._liveliness_subscribers
        return [e for e in entries if e.live and intersects(e.key_expr, key)]

    def subscribe_liveliness(
        self, key_expr: str, callback: LivelinessCallback, history: bool = True
    ) -> Handle:
        self._check_open()
        validate_key_expr(key_expr)
        self._check_callback(callback)
        hub = self.hub
        with hub._lock:  # no token may change between the snapshot and the declaration
            handle = self._declare(hub._liveliness_subscribers, key_expr, callback)
            entry = hub._liveliness_subscribers[-1]
            alive = sorted({e.key_expr for e in hub._tokens if intersects(key_expr, e.key_expr)})
        if history:
            hub._enqueue([_deliver(entry, key, True) for key in alive])
        return handle

    def declare_queryable(self, key: str, handler: QueryHandler) -> Handle:
        self._check_open()
        validate_key_expr(key, concrete=True)
        self._check_callback(handler)
        return self._declare(self.hub._queryables, key, handler)

    def query(
        self, key_expr: str, payload: bytes = b"", timeout_s: float = 1.0
    ) -> list[tuple[str, bytes]]:
        self._check_open()
        validate_key_expr(key_expr)
        data = self._check_payload(payload)
        self._check_timeout(timeout_s)
        with self.hub._lock:
            entries = self.hub._queryables
            targets = [e for e in entries if e.live and intersects(e.key_expr, key_expr)]
        replies = []
        for entry in targets:
            reply = entry.bus._run_user(entry.fn, key_expr, data)
            if reply is None:
                continue
            if not isinstance(reply, (bytes, bytearray, memoryview)):
                entry.bus._run_user(_bad_reply, entry.key_expr, reply)
                continue
            replies.append((entry.key_expr, bytes(reply)))
        return replies

    def close(self) -> None:
        handles = self._take_handles()
        if handles is None:
            return
        # the bus is already marked closed, so its own callbacks no longer run: closing its
        # tokens notifies only the other sessions of the hub
        for handle in handles:
            handle.close()

    def _declare(self, registry: list[_Entry], key_expr: str, fn: Callable[..., Any]) -> Handle:
        entry = _Entry(self, key_expr, fn)
        handle = Handle(key_expr, lambda: self._undeclare(registry, entry))
        entry.handle = handle
        self.hub._add(registry, entry)
        return self._register(handle)

    def _undeclare(self, registry: list[_Entry], entry: _Entry) -> None:
        self.hub._remove(registry, entry)
        if entry.handle is not None:  # set by _declare before it can be undeclared
            self._forget(entry.handle)


def _bad_reply(key: str, reply: object) -> None:
    raise TypeError(f"queryable on {key!r} must return bytes or None, got {type(reply).__name__}")


def drain(inbox: queue.Queue[_T] | queue.SimpleQueue[_T], timeout: float) -> list[_T]:
    """Everything queued in ``inbox``, waiting up to ``timeout`` [s] for the first item; an
    item queued while a callback answers is taken by the next call."""
    try:
        items = [inbox.get(timeout=timeout) if timeout > 0 else inbox.get_nowait()]
    except queue.Empty:
        return []
    while True:
        try:
            items.append(inbox.get_nowait())
        except queue.Empty:
            return items
