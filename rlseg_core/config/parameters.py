"""Checked plugin parameters: each value given (in the registry, a manifest, a policy file
or a call) is converted to its type and range, or refused with a
:class:`~rlseg_core.errors.ParameterError` that names the parameter, what it must be and what
was given.

A plugin declares its parameters as a table of :class:`Rule` by name, each with its default
(e.g. :data:`~rlseg_core.segmenter.boosted_crf.PARAMETERS`); :func:`checked_parameters` reads a
call's keyword arguments against it.
"""

from __future__ import annotations

import itertools
import numbers
from collections.abc import Callable, Mapping, Sequence
from dataclasses import MISSING, dataclass, fields
from typing import Any

import numpy as np

from rlseg_core.errors import ParameterError


class _Refused(Exception):
    """A value a rule does not accept (caught by :func:`checked_parameters`)."""


@dataclass(frozen=True)
class Rule:
    """What one parameter accepts: ``expected`` describes it for error messages, ``convert``
    returns the stored value or raises :class:`_Refused`."""

    expected: str
    convert: Callable[[Any], Any]


def _is_integer(value) -> bool:
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)


#: Largest magnitude of a number a model or policy file feeds into arithmetic (sigmoid and
#: posterior coefficients, CRF weights and scales, policy weights): far beyond any learned
#: value, and small enough that no sum or product of them overflows.
MAX_MAGNITUDE = 1e6


def is_bounded_number(value) -> bool:
    """Whether ``value`` is a finite real number of magnitude at most :data:`MAX_MAGNITUDE`."""
    return is_finite_number(value) and abs(value) <= MAX_MAGNITUDE


def is_finite_number(value) -> bool:
    """Whether ``value`` is a finite real number (not a bool), as JSON and YAML give them."""
    if not isinstance(value, numbers.Real) or isinstance(value, bool):
        return False
    try:
        return bool(np.isfinite(float(value)))
    except OverflowError:  # an integer too large for a float
        return False


def _range_text(low, high, low_open: bool, high_open: bool) -> str:
    if low is not None and high is not None:
        return f"in {'(' if low_open else '['}{low}, {high}{')' if high_open else ']'}"
    if low is not None:
        return f"{'>' if low_open else '>='} {low}"
    if high is not None:
        return f"{'<' if high_open else '<='} {high}"
    return ""


def _in_range(value, low, high, low_open: bool, high_open: bool) -> bool:
    above = low is None or (value > low if low_open else value >= low)
    below = high is None or (value < high if high_open else value <= high)
    return above and below


def integer(low: int | None = None, high: int | None = None, never: Sequence[int] = ()) -> Rule:
    """A whole number (not a bool) in ``[low, high]``, none of ``never``."""
    text = " ".join(filter(None, ["an integer", _range_text(low, high, False, False)]))
    if never:
        text += ", not " + " or ".join(str(v) for v in never)

    def convert(value):
        if not _is_integer(value) or not _in_range(value, low, high, False, False):
            raise _Refused
        if int(value) in never:
            raise _Refused
        return int(value)

    return Rule(text, convert)


def number(
    low: float | None = None,
    high: float | None = None,
    low_open: bool = False,
    high_open: bool = False,
) -> Rule:
    """A finite real number (not a bool) in the range given, as a float."""
    text = " ".join(filter(None, ["a number", _range_text(low, high, low_open, high_open)]))

    def convert(value):
        if not is_finite_number(value) or not _in_range(value, low, high, low_open, high_open):
            raise _Refused
        return float(value)

    return Rule(text, convert)


def flag() -> Rule:
    """``true`` or ``false``."""

    def convert(value):
        if not isinstance(value, (bool, np.bool_)):
            raise _Refused
        return bool(value)

    return Rule("true or false", convert)


def choice(options: Sequence[str]) -> Rule:
    """One of the strings ``options``."""

    def convert(value):
        if not isinstance(value, str) or value not in options:
            raise _Refused
        return value

    return Rule("one of " + ", ".join(f"'{o}'" for o in options), convert)


def names() -> Rule:
    """A list of strings (a sequence other than a string), as a list."""

    def convert(value):
        if isinstance(value, (str, bytes)) or not isinstance(value, Sequence):
            raise _Refused
        if not all(isinstance(v, str) for v in value):
            raise _Refused
        return list(value)

    return Rule("a list of names", convert)


def grid(element: Rule, increasing: bool = False) -> Rule:
    """A non-empty list of values, each accepted by ``element`` (a :func:`number` or
    :func:`integer` rule), and with ``increasing`` each larger than the one before."""

    def convert(value):
        if isinstance(value, (str, bytes)) or not isinstance(value, Sequence) or not value:
            raise _Refused
        out = [element.convert(v) for v in value]
        if increasing and any(b <= a for a, b in itertools.pairwise(out)):
            raise _Refused
        return out

    order = ", strictly increasing" if increasing else ""
    return Rule(f"a non-empty list{order}, each {element.expected}", convert)


def optional(rule: Rule) -> Rule:
    """``null`` (None) or a value ``rule`` accepts."""

    def convert(value):
        return None if value is None else rule.convert(value)

    return Rule(f"{rule.expected}, or null", convert)


def dataclass_table(cls, rules: Mapping[str, Rule]) -> dict[str, tuple[Any, Rule]]:
    """A :func:`checked_parameters` table of a dataclass of settings: each field's default
    and its rule in ``rules``."""
    return {
        f.name: (f.default if f.default is not MISSING else f.default_factory(), rules[f.name])
        for f in fields(cls)
    }


def checked_parameters(
    where: str, given: Mapping[str, Any], table: Mapping[str, tuple[Any, Rule]]
) -> dict[str, Any]:
    """Every parameter of ``table`` (``name: (default, rule)``), in its order, from ``given``
    or its default, converted by its rule.

    Raises
    ------
    ParameterError
        For a name the table does not hold, or a value its rule refuses; the message starts
        with ``where`` and the error's ``parameter`` is the name.
    """
    unknown = [name for name in given if name not in table]
    if unknown:
        raise ParameterError(
            f"{where}: unknown parameter '{unknown[0]}'; known: {', '.join(table)}",
            parameter=unknown[0],
        )
    out = {}
    for name, (default, rule) in table.items():
        value = given.get(name, default)
        try:
            out[name] = rule.convert(value)
        except _Refused:
            raise ParameterError(
                f"{where}: parameter '{name}' must be {rule.expected}, got {value!r:.60}",
                parameter=name,
            ) from None
    return out


def without_retired(where: str, params: Mapping, retired: Mapping) -> dict:
    """``params`` without the ``retired`` ones (parameters of earlier versions, measured no
    better and removed, each with the one value that behaves as this version does) that hold
    that value; a retired parameter with another value is refused with a
    :class:`~rlseg_core.errors.ParameterError` naming it."""
    for name in sorted(set(params) & set(retired)):
        value = params[name]
        value = list(value) if isinstance(value, (list, tuple)) else value
        accepted = retired[name]
        if value != accepted or isinstance(value, bool) != isinstance(accepted, bool):
            raise ParameterError(
                f"{where}: parameter '{name}' was removed (measured no better, see "
                f"docs/measured_choices.md); only {accepted!r}, what this version does, "
                f"is accepted, got {params[name]!r:.60}",
                name,
            )
    return {k: v for k, v in params.items() if k not in retired}
