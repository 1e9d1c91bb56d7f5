"""Typed experiment settings: frozen dataclasses checked on construction against their declared types and
bounds, so every ``--set key=value`` is refused (one line naming the key, the value and what is allowed)
before any work starts."""

from __future__ import annotations

import dataclasses
import json
import math
import types
import typing
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Annotated, Any

from hlmdp.utils import to_jsonable

__all__ = [
    "Config",
    "ConfigLike",
    "Count",
    "Index",
    "Length",
    "NonEmpty",
    "NonNegative",
    "Positive",
    "Range",
    "Rate",
    "Settings",
    "SettingsError",
    "settings_dict",
]


class SettingsError(ValueError):
    """A setting that does not exist or has the wrong type or value; the message names it."""


@dataclass(frozen=True)
class Range:
    """Declared bounds of a number setting, checked with its type: ``Annotated[int, Range(1)]`` is a count,
    ``Annotated[float, Range(0, 1, lo_open=True)]`` a number in ``(0, 1]``. ``None`` leaves a side open."""

    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False

    def __str__(self) -> str:
        if self.hi is None:
            return f"> {self.lo:g}" if self.lo_open else f">= {self.lo:g}"
        if self.lo is None:
            return f"< {self.hi:g}" if self.hi_open else f"<= {self.hi:g}"
        return f"in {'(' if self.lo_open else '['}{self.lo:g}, {self.hi:g}{')' if self.hi_open else ']'}"

    def holds(self, x: float) -> bool:
        """Whether ``x`` lies within the bounds."""
        if self.lo is not None and (x <= self.lo if self.lo_open else x < self.lo):
            return False
        return self.hi is None or (x < self.hi if self.hi_open else x <= self.hi)


@dataclass(frozen=True)
class Length:
    """Declared bounds of the length of a list setting: ``Annotated[tuple[str, ...], Length(1)]`` is non-empty."""

    lo: int = 0
    hi: int | None = None

    def __str__(self) -> str:
        if self.hi is None:
            return f"with at least {self.lo} entr{'y' if self.lo == 1 else 'ies'}"
        return f"with {self.lo} to {self.hi} entries"

    def holds(self, n: int) -> bool:
        """Whether a list of ``n`` entries is allowed."""
        return n >= self.lo and (self.hi is None or n <= self.hi)


Count = Annotated[int, Range(1)]  # a positive count: runs, epochs, steps, sizes, ranks
Index = Annotated[int, Range(0)]  # a non-negative integer: an index, or a count that may be 0
Rate = Annotated[float, Range(0, 1, lo_open=True)]  # a learning rate alpha0 in (0, 1] (Eqn A.5)
NonNegative = Annotated[float, Range(0)]
Positive = Annotated[float, Range(0, lo_open=True)]
NonEmpty = Length(1)  # Annotated[tuple[T, ...], NonEmpty]: a list of at least one


@dataclass(frozen=True)
class Settings:
    """A frozen dataclass whose fields are checked against their declared types on construction.

    Subclasses declare typed fields with defaults (``int``, ``float``, ``bool``, ``str``, ``Literal[...]``,
    ``tuple[T, ...]``, ``tuple[A, B]``, ``dict[str, T]``, unions, ``Any`` and nested :class:`Settings`), and
    their bounds with ``Annotated[T, Range(...)]`` (numbers) or ``Annotated[tuple[...], Length(...)]``
    (lists). A ``float`` must be finite (no NaN or infinity). Values may arrive as JSON (``--set key=value``):
    lists become tuples, ints become floats where a float is declared, and a nested :class:`Settings` may be
    given as a dict. Any other mismatch, or a value out of bounds, raises :class:`SettingsError` naming the
    field, the value and what is allowed.
    """

    def __post_init__(self) -> None:
        hints = _hints(type(self))
        for f in dataclasses.fields(self):
            object.__setattr__(self, f.name, _coerce(getattr(self, f.name), hints[f.name], f.name))

    @classmethod
    def keys(cls) -> list[str]:
        """The setting names, in declaration order."""
        return [f.name for f in dataclasses.fields(cls)]


@dataclass(frozen=True)
class Config(Settings):
    """The base of every experiment's settings; ``seeds`` is the default number of seeds."""

    seeds: int = 1

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.seeds < 1:
            raise SettingsError(f"seeds must be at least 1, got {self.seeds}")


ConfigLike = Config | Mapping[str, object]  # an experiment's settings: a Config, or a plain dict of them


def _hints(cls: type) -> dict[str, object]:
    return typing.get_type_hints(cls, include_extras=True)  # extras: the Range / Length of Annotated fields


def _type_name(tp: object) -> str:
    origin = typing.get_origin(tp)
    if tp is Any:
        return "anything"
    if origin is Annotated:
        base, *marks = typing.get_args(tp)
        return " ".join([_type_name(base), *(str(m) for m in marks if isinstance(m, Range | Length))])
    if origin is typing.Literal:
        return "one of " + ", ".join(repr(a) for a in typing.get_args(tp))
    if origin in (types.UnionType, typing.Union):
        return " or ".join(_type_name(a) for a in typing.get_args(tp))
    if origin is tuple:
        args = typing.get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            return f"a list of ({_type_name(args[0])})"
        return f"a list of {len(args)} ({', '.join(_type_name(a) for a in args)})"
    if origin is dict:
        return f"an object of ({_type_name(typing.get_args(tp)[1])})"
    if tp is type(None):
        return "null"
    if dataclasses.is_dataclass(tp):
        return f"an object with keys {[f.name for f in dataclasses.fields(tp)]}"
    names = {bool: "true or false", int: "an int", float: "a finite number", str: "a string"}
    return names.get(tp, getattr(tp, "__name__", str(tp)))


def _bad(value: object, tp: object, key: str) -> SettingsError:
    return SettingsError(f"{key} must be {_type_name(tp)}, got {value!r}")


_UNIONS = (types.UnionType, typing.Union)
_SCALARS = {bool: (bool,), int: (int,), float: (int, float), str: (str,), type(None): (type(None),)}


def _coerce(value: object, tp: object, key: str) -> object:
    """``value`` checked against (and, for JSON shapes, converted to) the declared type ``tp``."""
    origin = typing.get_origin(tp)
    if tp is Any:
        return value
    if origin is Annotated:
        return _coerce_annotated(value, tp, key)
    if origin is typing.Literal:
        if not any(type(value) is type(a) and value == a for a in typing.get_args(tp)):
            raise _bad(value, tp, key)
        return value
    if origin in _UNIONS:
        return _coerce_union(value, tp, key)
    if origin is tuple:
        return _coerce_tuple(value, tp, key)
    if origin is dict:
        if not isinstance(value, Mapping):
            raise _bad(value, tp, key)
        k_tp, v_tp = typing.get_args(tp)
        return {_coerce(k, k_tp, key): _coerce(v, v_tp, f"{key}.{k}") for k, v in value.items()}
    if dataclasses.is_dataclass(tp):
        return _coerce_nested(value, tp, key)
    if tp not in _SCALARS:
        raise TypeError(f"setting {key}: unsupported declared type {tp!r}")
    if not isinstance(value, _SCALARS[tp]) or (isinstance(value, bool) and tp is not bool):
        raise _bad(value, tp, key)  # (bool is an int subclass, but true is no count)
    if tp is float and not math.isfinite(value):
        raise _bad(value, tp, key)
    return float(value) if tp is float else value


def _coerce_annotated(value: object, tp: object, key: str) -> object:
    """``Annotated[T, Range | Length ...]``: ``value`` as a ``T``, then within every declared bound."""
    base, *marks = typing.get_args(tp)
    try:
        out = _coerce(value, base, key)
    except SettingsError:
        if base is float and isinstance(value, int | float) and not isinstance(value, bool):
            raise _bad(
                value, tp, key
            ) from None  # NaN or infinity: say the bounds, "a finite number in (0, 1)"
        raise
    for mark in marks:
        if isinstance(mark, Range) and not mark.holds(out):
            raise _bad(value, tp, key)
        if isinstance(mark, Length) and not mark.holds(len(out)):
            raise _bad(value, tp, key)
    return out


def _coerce_union(value: object, tp: object, key: str) -> object:
    """The first arm of the union that accepts ``value``."""
    args = typing.get_args(tp)
    errors = []
    for arg in args:
        try:
            return _coerce(value, arg, key)
        except SettingsError as err:
            errors.append(err)
    arms = [i for i, a in enumerate(args) if a is not type(None)]
    if value is not None and len(arms) == 1:
        raise errors[arms[0]]  # ``X | None`` given a wrong X: say what is wrong with it
    raise _bad(value, tp, key)


def _coerce_tuple(value: object, tp: object, key: str) -> tuple:
    """A JSON list (or a tuple) as ``tuple[T, ...]`` or the fixed-length ``tuple[A, B, ...]``."""
    if not isinstance(value, list | tuple):
        raise _bad(value, tp, key)
    args = typing.get_args(tp)
    if len(args) == 2 and args[1] is Ellipsis:
        args = (args[0],) * len(value)
    elif len(value) != len(args):
        raise _bad(value, tp, key)
    return tuple(_coerce(v, a, f"{key}[{i}]") for i, (v, a) in enumerate(zip(value, args, strict=True)))


def _coerce_nested(value: object, tp: type, key: str) -> object:
    """A nested settings dataclass, or a JSON object of its fields."""
    if isinstance(value, tp):
        return value
    if not isinstance(value, Mapping):
        raise _bad(value, tp, key)
    names = [f.name for f in dataclasses.fields(tp)]
    unknown = sorted(set(value) - set(names))
    if unknown:
        raise SettingsError(f"{key} has no setting(s) {unknown}; settings: {names}")
    try:
        return tp(**value)
    except SettingsError as err:
        raise SettingsError(f"{key}.{err}") from None
    except TypeError as err:  # a required field is missing
        raise SettingsError(f"{key}: {err}") from None


def settings_dict(config: ConfigLike) -> dict:
    """Settings as plain JSON data: ``dataclasses.asdict`` of a :class:`Settings` (tuples as lists)."""
    raw = dataclasses.asdict(config) if dataclasses.is_dataclass(config) else dict(config)
    return json.loads(json.dumps(to_jsonable(raw)))
