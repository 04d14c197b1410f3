"""Argument types and shared flags of the ``swarm`` command's subcommands."""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
from collections.abc import Callable
from dataclasses import field, fields
from pathlib import Path
from typing import Any

__all__ = [
    "DESCRIPTOR_NAMES",
    "add_dataclass_args",
    "add_descriptor_args",
    "add_rerun",
    "arg_field",
    "blur_cells",
    "check_out_dir",
    "counted",
    "id_list",
    "MergeKeyValues",
    "key_values",
    "nonnegative_float",
    "nonnegative_int",
    "open_unit",
    "unit",
    "positive_float",
    "positive_int",
    "seconds",
    "seed",
]


#: the learners' descriptors (`swarm.learners.problem.DESCRIPTORS`, which a test compares;
#: written out so that ``--help`` does not import the learners)
DESCRIPTOR_NAMES = ("sensorimotor", "occupancy", "both", "parametric")


def add_descriptor_args(p: argparse.ArgumentParser, whose: str = "the learner's") -> None:
    """``--descriptor`` and ``--occupancy-smooth``, as `swarm learn`, `swarm run` and `swarm
    robots` take them (defaults: ``sensorimotor``, no blur)."""
    p.add_argument(
        "--descriptor",
        choices=DESCRIPTOR_NAMES,
        default="sensorimotor",
        help=f"{whose} descriptor: talk 1's sensori-motor histogram, a spatial occupancy "
        "histogram, both concatenated, or the controller's weights (parametric: talk 1's PPL_D "
        "baseline)",
    )
    p.add_argument(
        "--occupancy-smooth",
        type=blur_cells,
        default=0.0,
        help="blur the occupancy histogram with a Gaussian kernel of this many grid cells",
    )


def check_descriptor_args(
    descriptor: str,
    occupancy_smooth: float,
    flags: tuple[str, str] = ("--descriptor", "--occupancy-smooth"),
) -> None:
    """Refuse a blur for a descriptor without the occupancy histogram (the learners would drop
    it without a word); ``flags`` are the command's names for the two options."""
    from swarm.learners.problem import OCCUPANCY_DESCRIPTORS

    if occupancy_smooth and descriptor not in OCCUPANCY_DESCRIPTORS:
        d_flag, s_flag = flags
        raise ValueError(
            f"{s_flag} {occupancy_smooth:g} blurs the occupancy histogram, which "
            f"{d_flag} {descriptor} does not hold: add {d_flag} "
            f"{' or '.join(OCCUPANCY_DESCRIPTORS)}"
        )


def id_list(text: str) -> list[str]:
    """``a,b,c`` -> ``["a", "b", "c"]`` (blank items dropped)."""
    return [t.strip() for t in text.split(",") if t.strip()]


def _says_nothing(default: object) -> bool:
    """A default not worth naming in ``--help``: None, False, SUPPRESS or an empty container."""
    return (
        default is None
        or default is False
        or default is argparse.SUPPRESS
        or (isinstance(default, (dict, list, tuple, str)) and not default)
    )


class DefaultsHelpFormatter(argparse.HelpFormatter):
    """`--help` that ends each option's help with its default, unless the default says nothing
    (`_says_nothing`) or the help already names it."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        if not action.option_strings or "%(default)" in text or _says_nothing(action.default):
            return action.help
        return f"{text} (default: %(default)s)"


class RawDescriptionDefaultsHelpFormatter(
    DefaultsHelpFormatter, argparse.RawDescriptionHelpFormatter
):
    """`DefaultsHelpFormatter` that keeps the description's own line breaks."""


def with_defaults(formatter: type[argparse.HelpFormatter]) -> type[argparse.HelpFormatter]:
    """The formatter that adds the defaults to ``formatter``'s help (a parser's own choice)."""
    if issubclass(formatter, DefaultsHelpFormatter):
        return formatter
    if issubclass(formatter, argparse.RawDescriptionHelpFormatter):
        return RawDescriptionDefaultsHelpFormatter
    return DefaultsHelpFormatter


def show_defaults(parser: argparse.ArgumentParser, defaults: dict[str, Any]) -> None:
    """Name ``defaults`` (dest -> value) in the help of ``parser``'s arguments whose parsed
    default is None, because a value given must be told from none (e.g. `swarm run --resume`);
    the command fills them in from ``defaults``."""
    for action in parser._actions:
        if action.dest in defaults and action.help and not _says_nothing(defaults[action.dest]):
            action.help = f"{action.help} (default: {defaults[action.dest]})"


SET_HELP = (
    "scenario overrides k=v,... (values read as JSON: numbers, true/false, [x, y]; other text "
    "is a string), e.g. horizon=600,camera=true; repeatable, each key once; a wrong name or "
    "type is refused"
)
"""The help of every command's ``--set``."""


def json_object(text: str) -> dict[str, Any]:
    """An argparse type: a JSON object, e.g. ``'{"horizon": 600}'``."""
    try:
        v = json.loads(text)
    except json.JSONDecodeError as e:
        raise argparse.ArgumentTypeError(f"expected a JSON object, got {text!r} ({e})") from None
    if not isinstance(v, dict):
        raise argparse.ArgumentTypeError(f"expected a JSON object, got {text!r}")
    return v


def _top_level_items(text: str) -> list[str]:
    """``text`` split at the commas outside brackets, braces and double quotes (blank items
    dropped), so that a JSON list or object stays one value: ``a=[1,2],b=3``."""
    items, depth, quoted, start = [], 0, False, 0
    for i, ch in enumerate(text):
        if quoted:
            quoted = ch != '"' or text[i - 1] == "\\"
        elif ch == '"':
            quoted = True
        elif ch in "[{":
            depth += 1
        elif ch in "]}":
            depth = max(0, depth - 1)
        elif ch == "," and depth == 0:
            items.append(text[start:i])
            start = i + 1
    items.append(text[start:])
    return [t.strip() for t in items if t.strip()]


def check_out_dir(path: Path | str, flag: str = "--out") -> Path:
    """``path`` as an output directory: an existing directory, or one that can be created (it
    is made and removed again, with any missing parents, so nothing is left behind).

    Raises:
        ValueError: ``path`` is a file, or cannot be created; the message names ``flag``.
    """
    out = Path(path)
    if out.exists():
        if not out.is_dir():
            raise ValueError(f"{flag} must be a directory, got the file {str(out)!r}")
        return out
    missing = [Path(os.path.normpath(out.absolute()))]  # "a/b/.." is "a"
    while not missing[-1].parent.exists() and missing[-1].parent != missing[-1]:
        missing.append(missing[-1].parent)
    try:
        missing[0].mkdir(parents=True)
    except OSError as err:
        reason = err.strerror or str(err)
        for d in missing:  # whatever part of the chain was made, deepest first
            with contextlib.suppress(OSError):
                d.rmdir()
        raise ValueError(
            f"{flag} must be a directory that can be created, got {str(out)!r} ({reason})"
        ) from None
    for d in missing:  # deepest first: each is empty once its child is gone
        d.rmdir()
    return out


def counted(n: int, word: str, plural: str | None = None) -> str:
    """``"1 query"``, ``"2 queries"``: ``n`` and ``word``, in the plural unless ``n`` is 1
    (``plural`` default: ``word + "s"``, or ``"ies"`` for a word ending in a consonant + y)."""
    if isinstance(n, bool):
        raise ValueError(f"n must be a count, got {n!r}")
    if n == 1:
        return f"{n} {word}"
    if plural is None:
        plural = (
            word[:-1] + "ies" if word.endswith("y") and word[-2:-1] not in "aeiou" else word + "s"
        )
    return f"{n} {plural}"


def key_values(text: str) -> dict[str, Any]:
    """``key=value,key=value`` with values read as JSON when they parse (numbers, booleans,
    lists such as ``target=[0.5,0.6]``); other values are strings."""
    out: dict[str, Any] = {}
    for item in _top_level_items(text):
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep or not key:
            hint = " (a list in brackets: k=[1,0.5])" if "=" not in item and out else ""
            raise argparse.ArgumentTypeError(f"expected key=value items{hint}, got {item!r}")
        if key in out:
            raise argparse.ArgumentTypeError(f"{key} given twice, in {text!r}")
        try:
            out[key] = json.loads(value)
        except json.JSONDecodeError:
            out[key] = value
    return out


class MergeKeyValues(argparse.Action):
    """A repeatable ``k=v,...`` flag (`key_values`): ``--set a=1 --set b=2`` is ``--set
    a=1,b=2``; a key given twice is refused, naming both values. Its default (None or an
    empty dict) is never modified."""

    def __init__(self, option_strings: Any, dest: str, **kwargs: Any) -> None:
        kwargs.setdefault("type", key_values)
        super().__init__(option_strings, dest, **kwargs)

    def __call__(
        self,
        parser: argparse.ArgumentParser,
        namespace: argparse.Namespace,
        values: Any,
        option_string: str | None = None,
    ) -> None:
        current = getattr(namespace, self.dest, None)
        merged = dict(current) if isinstance(current, dict) else {}
        for key, value in values.items():
            if key in merged:
                raise argparse.ArgumentError(
                    self, f"{key} given twice ({merged[key]!r}, then {value!r})"
                )
            merged[key] = value
        setattr(namespace, self.dest, merged)


def _checked(
    convert: Callable[[str], Any], ok: Callable[[Any], bool], what: str, in_range: str = ""
) -> Callable[[str], Any]:
    """An argparse type: ``convert(text)``, refused unless ``ok``; the error says what was
    expected (``what``, or ``in_range`` for a value out of range) and what came."""

    def parse(text: str) -> Any:
        try:
            v = convert(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
        if not ok(v):
            raise argparse.ArgumentTypeError(f"expected {in_range or what}, got {v}")
        return v

    return parse


positive_int = _checked(int, lambda v: v >= 1, "a positive integer")
"""An integer >= 1."""
nonnegative_int = _checked(int, lambda v: v >= 0, "a non-negative integer")
"""An integer >= 0."""
seed = _checked(
    int, lambda v: 0 <= v < 2**63, "a non-negative integer seed", "a seed in [0, 2**63)"
)
"""A seed: an integer in [0, 2**63) (what numpy's generators take)."""
positive_float = _checked(
    float, lambda v: v > 0 and math.isfinite(v), "a positive number", "a finite positive number"
)
"""A finite number > 0."""
nonnegative_float = _checked(
    float,
    lambda v: v >= 0 and math.isfinite(v),
    "a non-negative number",
    "a finite non-negative number",
)
"""A finite number >= 0."""
blur_cells = _checked(
    float,
    lambda v: 0 <= v <= 100.0,
    "a number of grid cells",
    "a number of grid cells in [0, 100]",
)
"""An occupancy blur [cells] in [0, 100] (`swarm.descriptors.MAX_OCCUPANCY_SMOOTH`)."""
seconds = _checked(
    float,
    lambda v: 0 < v <= 1e6,
    "a positive number of seconds",
    "a positive number of seconds up to 1e6",
)
"""A duration [s]: a number in (0, 1e6] (Zenoh refuses timeouts beyond about 1.8e10 s)."""
open_unit = _checked(float, lambda v: 0.0 < v < 1.0, "a number in (0, 1)")
"""A number in (0, 1), e.g. a failure probability or a quantile."""
unit = _checked(float, lambda v: 0.0 < v <= 1.0, "a number in (0, 1]")
"""A number in (0, 1], e.g. a discount factor or a success probability."""


def arg_field(default: object, help: str) -> Any:
    """A dataclass field that is also a flag of :func:`add_dataclass_args` (``help`` is its
    ``--help`` text; a list default gets a fresh copy per instance)."""
    if isinstance(default, list):
        return field(default_factory=lambda: list(default), metadata={"help": help})
    return field(default=default, metadata={"help": help})


def add_dataclass_args(
    p: argparse.ArgumentParser, cls: type, types: dict[str, Callable[[str], Any]]
) -> None:
    """One flag per field of the dataclass ``cls`` (``--name-with-dashes``, made with
    :func:`arg_field`), typed by ``types`` or by its default's type; a list default takes one
    or more values, typed as its items."""
    defaults = cls()
    for f in fields(cls):
        value = getattr(defaults, f.name)
        flag = "--" + f.name.replace("_", "-")
        if isinstance(value, list):
            kind = types[f.name] if f.name in types else type(value[0])
            p.add_argument(flag, type=kind, nargs="+", default=value, help=f.metadata["help"])
        else:
            kind = types.get(f.name, type(value))
            p.add_argument(flag, type=kind, default=value, help=f.metadata["help"])


def add_rerun(p: argparse.ArgumentParser, default: str, every: bool = False) -> None:
    """``--rerun MODE...`` (and ``--rerun-every K`` when the command logs simulation steps)."""
    p.add_argument(
        "--rerun",
        nargs="+",
        metavar="MODE",
        default=None,
        help=f"spawn | save [PATH] | serve [HOST[:PORT]] | none ({default}; serve binds to "
        "127.0.0.1 unless told)",
    )
    if every:
        p.add_argument("--rerun-every", type=positive_int, default=5, help="log every k-th step")
