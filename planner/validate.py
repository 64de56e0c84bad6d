"""Checks of user-given numbers, shared by every parameter dataclass and command.

Each check raises :class:`planner.errors.PpgpError` with one line that names the option (the
CLI option where there is one, e.g. ``--tau``, else the setting's name, e.g. ``trial setting
clearance``), the value given and what to give instead. Booleans are never numbers here
(``True`` is refused where a number is asked for), nor are NaN and infinities.

:func:`pool_size` is the one cap on worker processes: never more than the tasks, nor than the
CPUs this process may run on.
"""

from __future__ import annotations

import math
import os
from numbers import Integral, Real

from planner.errors import PpgpError


def is_real(value) -> bool:
    """A finite real number that is not a bool (int, float, numpy scalar)."""
    return isinstance(value, Real) and not isinstance(value, bool) and math.isfinite(value)


def is_int(value) -> bool:
    """An integer that is not a bool (int or numpy integer)."""
    return isinstance(value, Integral) and not isinstance(value, bool)


def _range_text(low, high, low_open: bool, high_open: bool) -> str:
    if low is not None and high is not None:
        return f"in {'(' if low_open else '['}{low:g}, {high:g}{')' if high_open else ']'}"
    if low is not None:
        return f"{'>' if low_open else '>='} {low:g}"
    if high is not None:
        return f"{'<' if high_open else '<='} {high:g}"
    return ""


def check_real(value, option: str, what: str, low: float | None = None,
               high: float | None = None, low_open: bool = False, high_open: bool = False,
               hint: str = "") -> float:
    """``value`` as a float if it is a finite number in the range, else PpgpError.

    option : how the user gave it (``--tau``, ``trial setting clearance``)
    what : what it is, for the message (``the robustness threshold``)
    low, high : bounds (None: unbounded); ``low_open`` / ``high_open`` exclude them
    hint : appended to the message, e.g. ``e.g. 0.01``
    """
    ok = is_real(value)
    if ok and low is not None:
        ok = value > low if low_open else value >= low
    if ok and high is not None:
        ok = value < high if high_open else value <= high
    if not ok:
        bounds = _range_text(low, high, low_open, high_open)
        raise PpgpError(f"{option} {value!r}: give {what} as a finite number"
                        f"{' ' + bounds if bounds else ''}{f' ({hint})' if hint else ''}")
    return float(value)


def check_int(value, option: str, what: str, low: int | None = None, high: int | None = None,
              hint: str = "") -> int:
    """``value`` as an int if it is an integer (not a bool) in ``[low, high]``, else PpgpError."""
    ok = is_int(value) and (low is None or value >= low) and (high is None or value <= high)
    if not ok:
        bounds = _range_text(low, high, False, False)
        raise PpgpError(f"{option} {value!r}: give {what} as an integer"
                        f"{' ' + bounds if bounds else ''}{f' ({hint})' if hint else ''}")
    return int(value)


def check_bool(value, option: str) -> bool:
    """``value`` if it is a bool, else PpgpError."""
    if not isinstance(value, bool):
        raise PpgpError(f"{option} {value!r}: give true or false")
    return value


def available_cpus() -> int:
    """CPUs this process may run on (its affinity where the OS has one)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # macOS, Windows
        return max(1, os.cpu_count() or 1)


def pool_size(workers, tasks: int, option: str = "--workers") -> int:
    """The number of worker processes to start: ``workers`` (an integer >= 1, else PpgpError)
    capped at ``tasks`` and at :func:`available_cpus` (more would only compete for them)."""
    check_int(workers, option, "the number of worker processes", low=1)
    return max(1, min(int(workers), int(tasks), available_cpus()))
