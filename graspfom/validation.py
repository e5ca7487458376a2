"""Validating the number fields of configs, with one message style for every layer.

    check_int("DatagenConfig", "views", 0, minimum=1)
    # ConfigError: DatagenConfig.views must be an integer >= 1, got 0
    check_number("SimConfig", "timestep", 0.05, low=0.0, high=0.02)
    # ConfigError: SimConfig.timestep must be a finite number in (0.0, 0.02), got 0.05

Booleans are not numbers here (``True`` is rejected where a number is expected). Both return the value
unchanged, so a config keeps what it was given.
"""

from __future__ import annotations

import math
from numbers import Integral, Real

from graspfom.errors import ConfigError


def _interval(low: float | None, high: float | None, low_inclusive: bool, high_inclusive: bool) -> str:
    if low is not None and high is not None:
        return f"in {'[' if low_inclusive else '('}{low}, {high}{']' if high_inclusive else ')'}"
    if low is not None:
        return f"{'>=' if low_inclusive else '>'} {low}"
    if high is not None:
        return f"{'<=' if high_inclusive else '<'} {high}"
    return ""


def check_number(owner: str, name: str, value: object, low: float | None = None, high: float | None = None, *,
                 low_inclusive: bool = False, high_inclusive: bool = False) -> float:
    """``value`` if it is a finite real number within the bounds (open unless ``*_inclusive``).

    Raises:
        ConfigError: "<owner>.<name> must be a finite number <bounds>, got <value>".
    """
    ok = isinstance(value, Real) and not isinstance(value, bool) and math.isfinite(float(value))
    if ok:
        v = float(value)
        ok = (low is None or (v >= low if low_inclusive else v > low)) and (
            high is None or (v <= high if high_inclusive else v < high))
    if not ok:
        bounds = _interval(low, high, low_inclusive, high_inclusive)
        raise ConfigError(f"{owner}.{name} must be a finite number{' ' + bounds if bounds else ''}, got {value!r}")
    return value  # type: ignore[return-value]


def check_int(owner: str, name: str, value: object, minimum: int | None = None, maximum: int | None = None) -> int:
    """``value`` if it is an integer (numpy integers included) in ``[minimum, maximum]``.

    Raises:
        ConfigError: "<owner>.<name> must be an integer <bounds>, got <value>".
    """
    ok = isinstance(value, Integral) and not isinstance(value, bool)
    if ok:
        ok = (minimum is None or int(value) >= minimum) and (maximum is None or int(value) <= maximum)
    if not ok:
        bounds = _interval(minimum, maximum, True, True)
        raise ConfigError(f"{owner}.{name} must be an integer{' ' + bounds if bounds else ''}, got {value!r}")
    return value  # type: ignore[return-value]


def check_choice(owner: str, name: str, value: object, choices: tuple) -> object:
    """``value`` if it is one of ``choices``; else ConfigError "<owner>.<name> must be one of [...], got ..."."""
    if value not in choices:
        raise ConfigError(f"{owner}.{name} must be one of {list(choices)}, got {value!r}")
    return value
