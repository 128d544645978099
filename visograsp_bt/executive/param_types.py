"""Type checks for parameter values from tree files and ``--set`` overrides.

Supported declared types: ``bool``, ``int``, ``float`` (ints accepted; never NaN; ``.inf`` is allowed,
e.g. to switch a threshold off), ``str``, ``Literal[...]``, ``tuple[T, ...]``, ``tuple[A, B]``,
``list[T]``, ``T | None``, ``Any``, ``Annotated[float, Range(...)]`` (or int) for a bounded number,
e.g. ``duration_s: Annotated[float, POSITIVE]``, and ``Annotated[str, FileOf(...)]`` for a file that must
exist and be readable as what it claims to be ("" names none), checked when the tree is loaded.
"""

from __future__ import annotations

import math
import types
import typing
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from visograsp_bt.errors import UserInputError

TRUE_WORDS = ("true", "yes", "on", "1")
FALSE_WORDS = ("false", "no", "off", "0")


@dataclass(frozen=True)
class Range:
    """Bounds of a numeric parameter, declared as ``Annotated[float, Range(...)]``.

    Attributes:
        low: smallest allowed value (None: unbounded).
        high: largest allowed value (None: unbounded).
        low_open: ``low`` itself is not allowed (e.g. a duration that must be > 0).

    """

    low: float | None = None
    high: float | None = None
    low_open: bool = False

    def check(self, value: float) -> None:
        """Raise TypeError "must be ..." when ``value`` is outside."""
        too_low = self.low is not None and (value <= self.low if self.low_open else value < self.low)
        too_high = self.high is not None and value > self.high
        if too_low or too_high:
            raise TypeError(f"must be {self}, got {value!r}")

    def __str__(self) -> str:
        if self.low is not None and self.high is not None:
            return f"in {'(' if self.low_open else '['}{self.low:g}, {self.high:g}]"
        if self.low is not None:
            return f"{'>' if self.low_open else '>='} {self.low:g}"
        return f"<= {self.high:g}" if self.high is not None else "any number"


@dataclass(frozen=True)
class FileOf:
    """A parameter naming a file, declared as ``Annotated[str, FileOf(...)]``; "" names none.

    Attributes:
        what: what the file holds, for messages ("grasp calibration").
        read: reads the file; raises :class:`~visograsp_bt.errors.UserInputError` when it cannot.

    """

    what: str
    read: Callable[[Path], object]

    def check(self, value: str) -> None:
        """Raise TypeError "must name ..." when ``value`` names a file ``read`` refuses."""
        if value == "":
            return
        try:
            self.read(Path(value))
        except UserInputError as err:
            raise TypeError(f"must name a {self.what} file: {err}") from err

    def __str__(self) -> str:
        return f"naming a {self.what} file"


POSITIVE = Range(0.0, low_open=True)
NON_NEGATIVE = Range(0.0)
UNIT_INTERVAL = Range(0.0, 1.0)


def type_label(tp: Any) -> str:
    """Readable name of a declared type (``float``, ``tuple[str, ...]``, ``float >= 0``)."""
    if typing.get_origin(tp) is typing.Annotated:
        base, *extras = typing.get_args(tp)
        return " ".join([type_label(base), *(str(e) for e in extras if isinstance(e, Range | FileOf))])
    if isinstance(tp, type) and not typing.get_args(tp):
        return tp.__name__
    return str(tp).replace("typing.", "")


def _describe(value: Any) -> str:
    return f"{value!r} ({type(value).__name__})"


def coerce(value: Any, tp: Any) -> Any:
    """Check ``value`` against the declared type ``tp`` and convert lists to tuples and ints to floats.

    Raises:
        TypeError: with a message "must be <type>, got <value> (<its type>)".
    """
    origin = typing.get_origin(tp)
    if tp is Any:
        return value
    if origin is typing.Annotated:
        return _coerce_annotated(value, tp)
    if origin in (typing.Union, types.UnionType):
        return _coerce_union(value, tp)
    if origin is typing.Literal:
        if value in typing.get_args(tp):
            return value
        options = ", ".join(repr(a) for a in typing.get_args(tp))
        raise TypeError(f"must be one of {options}, got {_describe(value)}")
    if origin in (tuple, list):
        return _coerce_sequence(value, tp)
    return _coerce_scalar(value, tp)


def _coerce_scalar(value: Any, tp: Any) -> Any:
    if tp is float:
        if isinstance(value, int | float) and not isinstance(value, bool):
            if math.isnan(value):
                raise TypeError(f"must be a number, got {value!r}")
            return float(value)
    elif tp is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
    elif isinstance(tp, type) and isinstance(value, tp):
        return value
    raise TypeError(f"must be {type_label(tp)}, got {_describe(value)}")


def _coerce_annotated(value: Any, tp: Any) -> Any:
    base, *extras = typing.get_args(tp)
    value = coerce(value, base)
    for extra in extras:
        if isinstance(extra, Range | FileOf):
            extra.check(value)
    return value


def _coerce_union(value: Any, tp: Any) -> Any:
    args = typing.get_args(tp)
    if value is None and type(None) in args:
        return None
    for option in (a for a in args if a is not type(None)):
        try:
            return coerce(value, option)
        except TypeError:
            continue
    raise TypeError(f"must be {type_label(tp)}, got {_describe(value)}")


def _coerce_sequence(value: Any, tp: Any) -> Any:
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if not isinstance(value, list | tuple):
        raise TypeError(f"must be a list ({type_label(tp)}), got {_describe(value)}")
    if origin is list:
        return [coerce(v, args[0]) for v in value] if args else list(value)
    if len(args) == 2 and args[1] is Ellipsis:
        return tuple(coerce(v, args[0]) for v in value)
    if args and len(args) != len(value):
        raise TypeError(f"must be a list of {len(args)} values ({type_label(tp)}), got {_describe(value)}")
    return tuple(coerce(v, a) for v, a in zip(value, args, strict=True)) if args else tuple(value)


def parse_override(text: str, default: Any) -> Any:
    """Parse a ``--set`` value typed by the parameter's default.

    Raises:
        ValueError: the text does not fit the default's type.
    """
    if isinstance(default, bool):
        word = text.strip().lower()
        if word in TRUE_WORDS:
            return True
        if word in FALSE_WORDS:
            return False
        raise ValueError(f"expected a boolean (true/false), got {text!r}")
    if isinstance(default, int):
        try:
            return int(text)
        except ValueError:
            raise ValueError(f"expected an integer, got {text!r}") from None
    if isinstance(default, float):
        try:
            number = float(text)
        except ValueError:
            raise ValueError(f"expected a number, got {text!r}") from None
        if math.isnan(number):
            raise ValueError(f"expected a number, got {text!r}")
        return number
    if isinstance(default, str) or default is None:
        return text
    value = yaml.safe_load(text)
    if type(value) is not type(default):
        raise ValueError(f"expected a {type(default).__name__} like {default!r}, got {text!r}")
    return value
