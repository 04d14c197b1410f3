"""`ZenohBus`: the `protocol.bus.Bus` interface on an eclipse-zenoh 1.x session.

The only module of the project that imports zenoh. Zenoh runs callbacks on its own threads and
only prints what they raise, so every user callback is wrapped: exceptions are caught, logged
and counted (`ZenohBus.callback_errors`), and the next sample is delivered as usual.

A callback subscriber or queryable left declared keeps the interpreter from exiting, so
`close()` undeclares every subscriber, queryable and token this bus created, then closes the
session; use the bus as a context manager (or close it in a test fixture).
"""

from __future__ import annotations

import json
import logging
import re
from collections.abc import Mapping
from typing import Any

import zenoh

from protocol.bus import Bus, Callback, Handle, LivelinessCallback, QueryHandler, validate_key_expr

__all__ = ["ZenohBus"]

logger = logging.getLogger(__name__)


_RUST_SOURCE = re.compile(r" at /\S+?\.rs:\d+\.?")
_HINTS = (
    (
        "Address already in use",
        "another process listens on that endpoint: choose another port (or, if that process "
        "is a hub of this swarm, join it instead of starting one)",
    ),
)


def zenoh_message(err: BaseException) -> str:
    """Zenoh's error text without its Rust source locations, with a hint for common causes."""
    text = _RUST_SOURCE.sub("", str(err)).strip()
    for needle, hint in _HINTS:
        if needle in text:
            text += f"; {hint}"
    return text


class ZenohBus(Bus):
    """A `Bus` on one Zenoh session.

    Args:
        config: a ``zenoh.Config``, or a config dict such as `protocol.config.session_config`
            returns.

    Raises:
        ValueError: zenoh refuses the config dict.
        ConnectionError: the session cannot open (no router reachable in client mode, wrong or
            missing credentials, a port in use, ...); the Zenoh message is included.
    """

    def __init__(self, config: zenoh.Config | Mapping[str, Any]) -> None:
        super().__init__()
        if isinstance(config, Mapping):
            try:
                config = zenoh.Config.from_json5(json.dumps(dict(config)))
            except zenoh.ZError as err:
                raise ValueError(f"zenoh refuses the config: {err}") from None
        elif not isinstance(config, zenoh.Config):
            raise TypeError(f"config must be a zenoh.Config or a dict, got {type(config).__name__}")
        try:
            self._session = zenoh.open(config)
        except zenoh.ZError as err:
            raise ConnectionError(f"could not open a zenoh session: {zenoh_message(err)}") from err

    @property
    def session(self) -> zenoh.Session:
        """The underlying session (for diagnostics; node logic uses the Bus methods)."""
        return self._session

    def publish(self, key: str, payload: bytes) -> None:
        self._check_open()
        validate_key_expr(key, concrete=True)
        self._session.put(key, self._check_payload(payload))

    def subscribe(self, key_expr: str, callback: Callback) -> Handle:
        self._check_open()
        validate_key_expr(key_expr)
        self._check_callback(callback)

        def on_sample(sample: zenoh.Sample) -> None:
            if sample.kind == zenoh.SampleKind.PUT:
                self._run_user(callback, str(sample.key_expr), sample.payload.to_bytes())

        subscriber = self._session.declare_subscriber(key_expr, on_sample)
        return self._wrap(key_expr, subscriber)

    def declare_liveliness(self, key: str) -> Handle:
        self._check_open()
        validate_key_expr(key, concrete=True)
        token = self._session.liveliness().declare_token(key)
        return self._wrap(key, token)

    def subscribe_liveliness(
        self, key_expr: str, callback: LivelinessCallback, history: bool = True
    ) -> Handle:
        self._check_open()
        validate_key_expr(key_expr)
        self._check_callback(callback)

        def on_sample(sample: zenoh.Sample) -> None:
            alive = sample.kind == zenoh.SampleKind.PUT
            self._run_user(callback, str(sample.key_expr), alive)

        subscriber = self._session.liveliness().declare_subscriber(
            key_expr, on_sample, history=bool(history)
        )
        return self._wrap(key_expr, subscriber)

    def declare_queryable(self, key: str, handler: QueryHandler) -> Handle:
        self._check_open()
        validate_key_expr(key, concrete=True)
        self._check_callback(handler)

        def on_query(query: zenoh.Query) -> None:
            with query:  # finalizes the query (the getter stops waiting for this queryable)
                payload = query.payload
                data = payload.to_bytes() if payload is not None else b""
                reply = self._run_user(handler, str(query.key_expr), data)
                if reply is None:
                    return
                if not isinstance(reply, (bytes, bytearray, memoryview)):
                    self._run_user(_bad_reply, key, reply)
                    return
                query.reply(key, bytes(reply))

        queryable = self._session.declare_queryable(key, on_query)
        return self._wrap(key, queryable)

    def query(
        self, key_expr: str, payload: bytes = b"", timeout_s: float = 1.0
    ) -> list[tuple[str, bytes]]:
        self._check_open()
        validate_key_expr(key_expr)
        data = self._check_payload(payload)
        timeout = self._check_timeout(timeout_s)
        replies = self._session.get(
            key_expr,
            payload=data if data else None,
            timeout=timeout,
            target=zenoh.QueryTarget.ALL,
            consolidation=zenoh.ConsolidationMode.NONE,  # every reply, even two on one key
        )
        out = []
        for reply in replies:  # ends when every queryable has finalized, or at the timeout
            sample = reply.ok
            if sample is not None:
                out.append((str(sample.key_expr), sample.payload.to_bytes()))
        return out

    def close(self) -> None:
        handles = self._take_handles()
        if handles is None:
            return
        try:
            for handle in handles:
                try:
                    handle.close()
                except zenoh.ZError:  # keep undeclaring the others; the session closes anyway
                    logger.exception("undeclaring %r failed", handle)
        finally:
            self._session.close()

    def _wrap(self, key_expr: str, entity: Any) -> Handle:
        handle: Handle

        def undeclare() -> None:
            self._forget(handle)
            if not self._session.is_closed():
                entity.undeclare()

        handle = Handle(key_expr, undeclare)
        return self._register(handle)


def _bad_reply(key: str, reply: object) -> None:
    raise TypeError(f"queryable on {key!r} must return bytes or None, got {type(reply).__name__}")
