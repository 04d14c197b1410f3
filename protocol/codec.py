"""msgpack codec for the v1 messages and the batch extension: `encode`, a strict `decode`, and
Demonstration conversion.

`decode` is the receiving boundary: whatever bytes arrive, it returns a validated message of an
expected kind or raises a `protocol.errors.ProtocolError` subclass, never anything else:

==========================  =================================================================
`OversizedMessage`          more than `MAX_PAYLOAD_BYTES` bytes (checked before decoding)
`MalformedMessage`          not msgpack, not a map, missing ``v``/``kind``, missing, unknown or
                            mistyped fields, inconsistent shapes, values out of range
`InvalidIdentifier`         an id or label outside its charset (a `MalformedMessage`)
`WrongVersion`              ``v`` is not `SCHEMA_VERSION` (top level or nested)
`WrongKind`                 a ``kind`` that is unknown or not among the expected ones
`NonFiniteValue`            NaN or +-inf anywhere
==========================  =================================================================

When several problems coexist the first in this order wins: size, msgpack, map, version, kind,
non-finite, the rest.

The batches (`QueryBatch`, `AnswerBatch`, `docs/protocol.md` 5.6) nest complete v1 messages,
each with its own ``kind`` and ``v``; a problem inside one names its place, e.g.
``QueryBatch.queries[1].a: DemonstrationMsg.tracks[0][2][1] must be finite``.

Every field is required on the wire except those with a default in `protocol.messages`
(``summary``, ``query_id`` of Gossip, ``true_utility`` and ``extra`` of Status); ``v`` is
required although Python constructors default it. Decoding goes through private mirror structs
with ``v`` required, then constructs the public struct, whose ``__post_init__`` applies the
semantic rules.
"""

from __future__ import annotations

import math
import types
from typing import Any, Final, TypeVar, Union, overload

import msgspec
import numpy as np

from protocol.demonstration import Demonstration
from protocol.errors import (
    MalformedMessage,
    NonFiniteValue,
    OversizedMessage,
    ProtocolError,
    WrongKind,
    WrongVersion,
)
from protocol.messages import (
    MESSAGE_TYPES,
    SCHEMA_VERSION,
    Answer,
    AnswerBatch,
    DemonstrationMsg,
    Gossip,
    Message,
    Query,
    QueryBatch,
    Status,
)

__all__ = ["MAX_PAYLOAD_BYTES", "decode", "demo_to_msg", "encode", "kind_of", "msg_to_demo"]

MAX_PAYLOAD_BYTES: Final = 4 * 1024 * 1024
"""Largest payload accepted or produced [bytes] (4 MiB; a 2 x 500-step Query is ~60 kB)."""

_M = TypeVar("_M", bound=Message)
_M2 = TypeVar("_M2", bound=Message)


def _tag_of(cls: type[msgspec.Struct]) -> str:
    tag = cls.__struct_config__.tag
    if not isinstance(tag, str):  # every message class has a str tag (protocol.messages)
        raise RuntimeError(f"message class {cls.__name__} must have a str tag, got {tag!r}")
    return tag


_KINDS: Final[dict[type, str]] = {cls: _tag_of(cls) for cls in MESSAGE_TYPES}
_BY_KIND: Final[dict[str, type]] = {kind: cls for cls, kind in _KINDS.items()}


def kind_of(cls: type) -> str:
    """The ``kind`` tag of a message class, e.g. ``kind_of(Answer) == "answer"``."""
    try:
        return _KINDS[cls]
    except KeyError:
        raise TypeError(f"expected a message class from protocol.messages, got {cls!r}") from None


class _NotExpected(
    msgspec.Struct,
    tag_field="kind",
    tag="\x00none",
    frozen=True,
    forbid_unknown_fields=True,
    gc=False,
):
    """Union partner that makes ``kind`` required in nested messages (never valid)."""


def _mirror(cls: type, nested: dict[Any, Any]) -> type:
    """A decoding twin of ``cls`` whose ``v`` is required and nested messages are tag-checked.

    ``nested`` maps a public field type (``DemonstrationMsg``, ``list[Query]``, ...) to the type
    its mirror decodes instead.
    """
    fields: list[tuple[Any, ...]] = []
    for f in msgspec.structs.fields(cls):
        tp = nested.get(f.type, f.type)
        if f.name == "v":
            fields.append(("v", int))
        elif f.default_factory is not msgspec.NODEFAULT:
            fields.append((f.name, tp, msgspec.field(default_factory=f.default_factory)))
        elif f.default is not msgspec.NODEFAULT:
            fields.append((f.name, tp, f.default))
        else:
            fields.append((f.name, tp))
    return msgspec.defstruct(
        f"_Wire{cls.__name__}",
        fields,
        tag_field="kind",
        tag=_KINDS[cls],
        frozen=True,
        forbid_unknown_fields=True,
        kw_only=True,
        gc=False,  # like the public messages (protocol.messages._Message)
        module=__name__,
    )


def _tag_checked(wire: type) -> Any:
    """``wire`` as a nested field type whose ``kind`` is required and checked."""
    return Union[wire, _NotExpected]  # noqa: UP007 (a runtime value)


_WIRE: Final[dict[type, type]] = {DemonstrationMsg: _mirror(DemonstrationMsg, {})}
_WIRE_DEMO: Final = _WIRE[DemonstrationMsg]
for _cls in (Query, Answer, Gossip, Status):
    _WIRE[_cls] = _mirror(_cls, {DemonstrationMsg: _tag_checked(_WIRE_DEMO)})
# types.GenericAlias(list, (x,)) is what list[x] builds, for a runtime value x
_WIRE[QueryBatch] = _mirror(
    QueryBatch, {list[Query]: types.GenericAlias(list, (_tag_checked(_WIRE[Query]),))}
)
_WIRE[AnswerBatch] = _mirror(
    AnswerBatch, {list[Answer]: types.GenericAlias(list, (_tag_checked(_WIRE[Answer]),))}
)
if set(_WIRE) != set(MESSAGE_TYPES):  # a new message class needs its mirror here
    raise RuntimeError(f"codec mirrors {sorted(c.__name__ for c in _WIRE)}, not MESSAGE_TYPES")
_PUBLIC: Final[dict[type, type]] = {wire: cls for cls, wire in _WIRE.items()}
_NESTED_DEMOS: Final[dict[type, tuple[str, ...]]] = {
    wire: tuple(f.name for f in msgspec.structs.fields(cls) if f.type is DemonstrationMsg)
    for cls, wire in _WIRE.items()
}
"""The fields of each mirror that hold a nested demonstration."""
_NESTED_LISTS: Final[dict[type, str]] = {
    _WIRE[QueryBatch]: "queries",
    _WIRE[AnswerBatch]: "answers",
}
"""The field of a batch mirror that holds nested messages."""
_DECODER: Final = msgspec.msgpack.Decoder(Union[tuple(_WIRE.values())])  # noqa: UP007
_asdict: Final = msgspec.structs.asdict
_ENCODER: Final = msgspec.msgpack.Encoder()


def encode(msg: Message) -> bytes:
    """Serialize a message to msgpack bytes.

    Args:
        msg: a message from `protocol.messages` (validated when it was constructed).

    Returns:
        the msgpack map, ``kind`` first, then ``v`` and the fields in declaration order.

    Raises:
        TypeError: ``msg`` is not a protocol message.
        OversizedMessage: the encoding exceeds `MAX_PAYLOAD_BYTES`.
    """
    if type(msg) not in _KINDS:
        raise TypeError(
            f"expected one of {[c.__name__ for c in MESSAGE_TYPES]}, got {type(msg).__name__}"
        )
    payload = _ENCODER.encode(msg)
    if len(payload) > MAX_PAYLOAD_BYTES:
        raise OversizedMessage(
            f"encoded {type(msg).__name__} is {len(payload)} bytes, more than the "
            f"{MAX_PAYLOAD_BYTES} allowed"
        )
    return payload


def _expected_classes(expected: type | tuple[type, ...]) -> tuple[type, ...]:
    classes = expected if isinstance(expected, tuple) else (expected,)
    if not classes or any(c not in _KINDS for c in classes):
        raise TypeError(
            f"expected must be a message class or a non-empty tuple of them, got {expected!r}"
        )
    return classes


@overload
def decode(payload: bytes | bytearray | memoryview, expected: type[_M]) -> _M: ...
@overload
def decode(
    payload: bytes | bytearray | memoryview, expected: tuple[type[_M], type[_M2]]
) -> _M | _M2: ...
@overload
def decode(
    payload: bytes | bytearray | memoryview, expected: tuple[type[Message], ...]
) -> Message: ...
def decode(payload: bytes | bytearray | memoryview, expected: type | tuple[type, ...]) -> Message:
    """Decode and validate one message of an expected kind.

    Args:
        payload: the received bytes (bytes, bytearray or memoryview).
        expected: the message class accepted here, or a tuple of them.

    Returns:
        the message, an instance of one of ``expected``.

    Raises:
        ProtocolError: (a subclass, see the module table) for anything but a valid message of
            an expected kind.
        TypeError: ``expected`` is not a message class or tuple of them (a programming error).
    """
    classes = _expected_classes(expected)
    if not isinstance(payload, (bytes, bytearray, memoryview)):
        raise MalformedMessage(f"payload must be bytes, got {type(payload).__name__}")
    size = len(payload) if not isinstance(payload, memoryview) else payload.nbytes
    if size > MAX_PAYLOAD_BYTES:
        raise OversizedMessage(
            f"payload is {size} bytes, more than the {MAX_PAYLOAD_BYTES} allowed"
        )
    try:
        wire = _DECODER.decode(payload)
    except (msgspec.DecodeError, RecursionError) as err:
        raise _diagnose(payload, classes, err) from None
    cls = _PUBLIC[type(wire)]
    if wire.v != SCHEMA_VERSION:
        raise WrongVersion(f"expected schema version {SCHEMA_VERSION}, got v={wire.v!r}")
    if cls not in classes:
        raise WrongKind(f"expected kind in {_kind_names(classes)}, got {_KINDS[cls]!r}")
    return _to_public(wire, cls.__name__)


def _kind_names(classes: tuple[type, ...]) -> tuple[str, ...]:
    return tuple(_KINDS[c] for c in classes)


def _to_public(wire: Any, path: str) -> Any:
    """Build the public struct of a decoded mirror (this runs the semantic validation)."""
    wire_type = type(wire)
    cls = _PUBLIC[wire_type]
    kwargs = _asdict(wire)  # not recursive: nested mirrors are converted below
    for name in _NESTED_DEMOS.get(wire_type, ()):
        value = kwargs[name]
        if type(value) is _NotExpected:
            raise MalformedMessage(f"{path}.{name} must have kind 'demonstration'")
        kwargs[name] = _to_public(value, f"{path}.{name}")
    list_name = _NESTED_LISTS.get(wire_type)
    if list_name is not None:
        kwargs[list_name] = _nested_list(kwargs[list_name], f"{path}.{list_name}")
    try:
        return cls(**kwargs)
    except ProtocolError as err:
        if path == cls.__name__:
            raise
        raise type(err)(f"{path}: {err}") from None


def _nested_list(items: list[Any], path: str) -> list[Any]:
    """Public forms of the messages of a batch's list (tag-checked by the decoder's union).

    Messages without nested demonstrations (answers) are built directly; the place of a
    problem (``path[i]``) is only formatted when there is one.
    """
    out = []
    for i, item in enumerate(items):
        wire_type = type(item)
        if wire_type is _NotExpected:
            raise MalformedMessage(f"{path}[{i}] has the wrong kind")
        if wire_type in _NESTED_DEMOS and _NESTED_DEMOS[wire_type]:
            out.append(_to_public(item, f"{path}[{i}]"))
            continue
        try:
            out.append(_PUBLIC[wire_type](**_asdict(item)))
        except ProtocolError as err:
            raise type(err)(f"{path}[{i}]: {err}") from None
    return out


def _diagnose(payload: Any, classes: tuple[type, ...], err: Exception) -> ProtocolError:
    """Name the first problem of a payload the typed decoder refused."""
    if isinstance(err, RecursionError):
        return MalformedMessage("payload is nested too deeply")
    try:
        raw = msgspec.msgpack.decode(payload)
    except RecursionError:
        return MalformedMessage("payload is nested too deeply")
    except msgspec.DecodeError as raw_err:
        return MalformedMessage(f"payload is not valid msgpack: {raw_err}")
    if not isinstance(raw, dict):
        return MalformedMessage(f"expected a msgpack map, got {type(raw).__name__}")
    if "v" not in raw:
        return MalformedMessage("message has no 'v' (schema version) field")
    v = raw["v"]
    if type(v) is not int or v != SCHEMA_VERSION:
        return WrongVersion(f"expected schema version {SCHEMA_VERSION}, got v={v!r}")
    if "kind" not in raw:
        return MalformedMessage("message has no 'kind' field")
    kind = raw["kind"]
    if not isinstance(kind, str) or _BY_KIND.get(kind) not in classes:
        return WrongKind(f"expected kind in {_kind_names(classes)}, got {kind!r}")
    where = _first_non_finite(raw)
    if where is not None:
        return NonFiniteValue(f"{kind} message has a non-finite float at {where}")
    return MalformedMessage(f"invalid {kind} message: {err}")


def _first_non_finite(obj: Any) -> str | None:
    """Path (``$.a.tracks[0][3][1]``) of the first NaN/inf in a decoded msgpack tree, or None."""
    stack: list[tuple[Any, str]] = [(obj, "$")]
    while stack:
        node, path = stack.pop()
        if type(node) is float:
            if not math.isfinite(node):
                return path
        elif type(node) is dict:
            for k, val in node.items():
                if type(k) is float and not math.isfinite(k):
                    return f"{path} (a key)"
                stack.append((val, f"{path}.{k}" if isinstance(k, str) else f"{path}[{k!r}]"))
        elif type(node) is list:
            stack.extend((val, f"{path}[{i}]") for i, val in reversed(list(enumerate(node))))
    return None


def demo_to_msg(demo: Demonstration) -> DemonstrationMsg:
    """Wire form of a Demonstration (drops ``scenario``, ``sensors`` and ``actions``).

    Args:
        demo: tracks ``(n_robots >= 1, steps + 1 >= 1, 3)`` and descriptor ``(d >= 1,)``.

    Returns:
        the message; floats are the same float64 values, so `msg_to_demo` inverts it exactly.

    Raises:
        ProtocolError: the demonstration has no robot, no row or an empty descriptor, or its
            policy or a summary key is outside the label charset.
    """
    return DemonstrationMsg(
        policy=demo.policy,
        descriptor=demo.descriptor.tolist(),
        dt=float(demo.dt),
        tracks=demo.tracks.tolist(),
        summary=dict(demo.summary),
    )


def msg_to_demo(msg: DemonstrationMsg, scenario: str) -> Demonstration:
    """In-memory Demonstration of a wire message (e.g. ``msg_to_demo(q.a, q.scenario)``).

    The message was validated when it was built or decoded (rectangular tracks of finite
    ``[x, y, heading]`` rows, a non-empty finite descriptor, ``dt > 0``, finite summary values),
    which are the invariants `Demonstration.__post_init__` checks, so they are not checked a
    second time here (a teacher converts two demonstrations per query).

    Args:
        msg: a validated DemonstrationMsg.
        scenario: the scenario name (carried by the enclosing Query).

    Returns:
        Demonstration with float64 ``tracks (n_robots, steps + 1, 3)`` and ``descriptor (d,)``;
        ``sensors`` and ``actions`` are None.
    """
    if not isinstance(msg, DemonstrationMsg):
        raise TypeError(f"expected a DemonstrationMsg, got {type(msg).__name__}")
    demo = object.__new__(Demonstration)
    demo.__dict__.update(
        scenario=scenario,
        policy=msg.policy,
        tracks=np.array(msg.tracks, dtype=np.float64),
        descriptor=np.array(msg.descriptor, dtype=np.float64),
        dt=float(msg.dt),
        summary={k: float(v) for k, v in msg.summary.items()},
        sensors=None,
        actions=None,
    )
    return demo
