"""Checks of numbers entering a config (scenario, datagen): finite, positive, in a range.

Every check raises :class:`~station.errors.ScenarioError` with one line that names the field,
says what is valid and shows the value it got. NaN and inf fail every check; so do bools
where numbers are expected (YAML ``yes`` is not a number) and non-integers where integers are.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from station.errors import ScenarioError

#: Seeds are used as numpy/Drake generator seeds: non-negative and below 2**32 everywhere.
SEED_MAX = 2**32 - 1


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def finite(name: str, v: Any, unit: str = "") -> float:
    """``v`` as a float if it is a finite number; else a ScenarioError."""
    if not (_is_number(v) and math.isfinite(v)):
        raise ScenarioError(f"{name} must be a finite number{_unit(unit)}, got {v!r}")
    return float(v)


def positive(name: str, v: Any, unit: str = "") -> float:
    """``v`` if it is a finite number > 0."""
    if not (_is_number(v) and math.isfinite(v) and v > 0):
        raise ScenarioError(f"{name} must be a positive number{_unit(unit)}, got {v!r}")
    return float(v)


def non_negative(name: str, v: Any, unit: str = "", note: str = "") -> float:
    """``v`` if it is a finite number >= 0; ``note`` explains 0 (e.g. "0 = off")."""
    if not (_is_number(v) and math.isfinite(v) and v >= 0):
        extra = f" ({note})" if note else ""
        raise ScenarioError(f"{name} must be a finite number >= 0{_unit(unit)}{extra}, got {v!r}")
    return float(v)


def in_range(
    name: str,
    v: Any,
    lo: float,
    hi: float,
    *,
    unit: str = "",
    lo_open: bool = False,
    hi_open: bool = False,
) -> float:
    """``v`` if it is a finite number in [lo, hi] (open at an end when asked)."""
    ok = _is_number(v) and math.isfinite(v)
    ok = ok and (v > lo if lo_open else v >= lo) and (v < hi if hi_open else v <= hi)
    if not ok:
        left, right = ("<" if lo_open else "<="), ("<" if hi_open else "<=")
        raise ScenarioError(
            f"{name} must be a number with {lo:g} {left} {name.rsplit('.', 1)[-1]} {right} "
            f"{hi:g}{_unit(unit)}, got {v!r}"
        )
    return float(v)


def integer(name: str, v: Any, lo: int = 0, hi: int | None = None, note: str = "") -> int:
    """``v`` if it is an integer in [lo, hi] (hi None: no upper limit)."""
    ok = isinstance(v, int) and not isinstance(v, bool) and v >= lo and (hi is None or v <= hi)
    if not ok:
        extra = f" ({note})" if note else ""
        if hi is None:
            raise ScenarioError(f"{name} must be >= {lo} (an integer){extra}, got {v!r}")
        short = name.rsplit(".", 1)[-1]
        raise ScenarioError(
            f"{name} must be an integer with {lo} <= {short} <= {hi}{extra}, got {v!r}"
        )
    return int(v)


def seed(name: str, v: Any) -> int:
    """A random seed: an integer in [0, 2**32 - 1]."""
    return integer(name, v, 0, SEED_MAX)


def finite_list(name: str, v: Sequence[Any], length: int | None = None, what: str = "") -> None:
    """``v`` holds only finite numbers (exactly ``length`` of them when given)."""
    ok = isinstance(v, (list, tuple)) and (length is None or len(v) == length)
    ok = ok and all(_is_number(x) and math.isfinite(x) for x in v)
    if not ok:
        count = f"{length} " if length is not None else ""
        shape = f" {what}" if what else ""
        raise ScenarioError(f"{name} needs {count}finite numbers{shape}, got {v!r}")


def _unit(unit: str) -> str:
    return f" [{unit}]" if unit else ""
