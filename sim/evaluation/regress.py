"""The regression gate: a metrics.json compared with the metrics.json of an earlier run.

``ppgp regress METRICS.json --baseline BASELINE.json [--tolerance T]`` (ppgp/cli/regress_cmd.py).
Both files are ``ppgp.metrics/1`` (written by ``ppgp evaluate``). For every part of the
baseline (matched by ``name``) and every method of that part, :data:`PART_METRICS` are
compared, and for every method of the baseline's ``table1``, :data:`TABLE_METRICS`. Each is a
fraction in [0, 1] where higher is better. A :class:`Change` is a regression when

- the current value is below the baseline's by more than the tolerance ``T`` (absolute; a
  drop of exactly ``T`` passes, with :data:`SLACK` for the rounding of the difference);
- the current value is null where the baseline has a number;
- the part, or the method of a part or of ``table1``, is missing from the current metrics.

A null in the baseline holds nothing (nothing is compared). Parts, methods and metrics that
only the current file has are ignored. Rises by more than ``T`` are reported as improvements
(a hint to refresh the baseline); they never fail the gate.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field

from planner.errors import PpgpError
from planner.jsonio import loads_strict

FORMAT = "ppgp.metrics/1"
DEFAULT_TOLERANCE = 0.05
PART_METRICS = ("lift_success", "coverage_top_pose")
"""Compared per part and method (``per_part[i].methods[METHOD]``)."""
TABLE_METRICS = ("mean_coverage", "lift_success")
"""Compared per method of ``table1``."""
SLACK = 1e-9
"""Added to the tolerance: ``0.8 - 0.75`` is 0.050000000000000044 in floating point."""

TABLE1 = "table1"


@dataclass(frozen=True)
class Change:
    """One finding of the gate. ``where`` is a part name, or :data:`TABLE1` for the table;
    ``method`` and ``metric`` are None when the whole part (or method) is missing."""

    kind: str  # "drop" | "null" | "missing" | "improved"
    where: str
    method: str | None = None
    metric: str | None = None
    baseline: float | None = None
    current: float | None = None

    def describe(self, tolerance: float) -> str:
        """One line naming the part (or table1), method, metric and both values."""
        label = "improved" if self.kind == "improved" else "regression"
        place = TABLE1 if self.where == TABLE1 else f"part {self.where}"
        if self.method is not None:
            place += f", method {self.method}"
        if self.kind == "missing":
            return f"{label}: {place}: missing from the current metrics"
        values = f"{self.metric} baseline {_show(self.baseline)}, current {_show(self.current)}"
        if self.kind == "null":
            return f"{label}: {place}: {values} (no value now)"
        delta = self.current - self.baseline
        return (f"{label}: {place}: {values} ({'down' if delta < 0 else 'up'} "
                f"{abs(delta):.6g}, tolerance {tolerance:g})")


@dataclass
class Comparison:
    """What :func:`compare` found: ``compared`` baseline values (or parts and methods looked
    for), the ``regressions`` and the ``improvements``, each in file order (parts, then
    table1)."""

    tolerance: float
    compared: int = 0
    regressions: list[Change] = field(default_factory=list)
    improvements: list[Change] = field(default_factory=list)

    def lines(self) -> list[str]:
        """One line per regression, then one per improvement."""
        return [c.describe(self.tolerance) for c in self.regressions + self.improvements]

    def summary(self) -> str:
        """The final line: pass or fail, counts and the tolerance."""
        verdict = "FAIL" if self.regressions else "OK"
        text = (f"ppgp regress: {verdict}: {len(self.regressions)} regression"
                f"{'' if len(self.regressions) == 1 else 's'} in {self.compared} values "
                f"compared (tolerance {self.tolerance:g})")
        if self.improvements:
            text += (f"; {len(self.improvements)} improved beyond the tolerance (consider "
                     f"refreshing the baseline)")
        return text


def _show(value: float | None) -> str:
    """A metric value for a report line."""
    return "null" if value is None else f"{value:.6g}"


def compare(current: dict, baseline: dict, tolerance: float = DEFAULT_TOLERANCE) -> Comparison:
    """Compare two metrics documents read by :func:`read_metrics` (see the module docstring).

    tolerance : absolute, in [0, 1] (the metrics are fractions)
    """
    if not 0.0 <= tolerance <= 1.0:
        raise PpgpError(f"--tolerance must be in [0, 1] (the metrics are fractions), "
                        f"got {tolerance:g}")
    result = Comparison(tolerance)
    now = {part["name"]: part["methods"] for part in current["per_part"]}
    for part in baseline["per_part"]:
        _compare_methods(result, part["name"], part["methods"], now.get(part["name"]),
                         PART_METRICS)
    _compare_methods(result, TABLE1, baseline["table1"], current["table1"], TABLE_METRICS)
    return result


def _compare_methods(result: Comparison, where: str, before: dict, after: dict | None,
                     metrics: tuple[str, ...]) -> None:
    """Add the changes of one part (or of table1): methods ``before`` -> ``after``."""
    result.compared += 1
    if after is None:
        result.regressions.append(Change("missing", where))
        return
    for method, old in before.items():
        result.compared += 1
        new = after.get(method)
        if new is None:
            result.regressions.append(Change("missing", where, method))
            continue
        for metric in metrics:
            was, now = old[metric], new[metric]
            if was is None:
                continue
            result.compared += 1
            if now is None:
                result.regressions.append(Change("null", where, method, metric, was, now))
            elif was - now > result.tolerance + SLACK:
                result.regressions.append(Change("drop", where, method, metric, was, now))
            elif now - was > result.tolerance + SLACK:
                result.improvements.append(Change("improved", where, method, metric, was, now))


# ----------------------------------------------------------------------------- reading


def read_metrics(path: str | os.PathLike, role: str = "metrics") -> dict:
    """Read and check a ``ppgp.metrics/1`` file; ``role`` names it in errors ("baseline").

    Checks what the gate reads: ``format``; ``per_part``, a list of objects with a unique
    ``name`` and a ``methods`` object whose method objects have :data:`PART_METRICS`; ``table1``,
    an object of method objects with :data:`TABLE_METRICS`; each metric a finite number or
    null. Anything else raises PpgpError (one line naming the file and the field).
    """
    where = f"{role} file {os.fspath(path)}"
    try:
        with open(path, "rb") as fh:
            text = fh.read()
    except OSError as err:
        raise PpgpError(f"cannot read the {where}: {err.strerror or err}") from None
    try:
        doc = loads_strict(text)
    except (ValueError, UnicodeDecodeError) as err:
        raise PpgpError(f"{where} is not valid JSON ({' '.join(str(err).split())}); give the "
                        f"metrics.json written by 'ppgp evaluate'") from None

    def fail(field_name: str, expected: str, got) -> None:
        raise PpgpError(f"{where}: {field_name} must be {expected}, got {_brief(got)} (is it a "
                        f"metrics.json written by 'ppgp evaluate'?)")

    if not isinstance(doc, dict):
        fail("the document", "a JSON object", doc)
    if doc.get("format") != FORMAT:
        raise PpgpError(f"{where}: format is {_brief(doc.get('format'))}, expected {FORMAT!r} "
                        f"(the metrics.json written by 'ppgp evaluate')")
    parts = doc.get("per_part")
    if not isinstance(parts, list):
        fail("per_part", "a list", parts)
    names = set()
    for i, part in enumerate(parts):
        if not isinstance(part, dict) or not isinstance(part.get("name"), str):
            fail(f"per_part[{i}]", "an object with a string 'name'", part)
        if part["name"] in names:
            raise PpgpError(f"{where}: part {part['name']!r} appears twice in per_part")
        names.add(part["name"])
        _check_methods(part.get("methods"), f"per_part[{i}].methods", PART_METRICS, fail)
    _check_methods(doc.get("table1"), "table1", TABLE_METRICS, fail)
    return doc


def _check_methods(methods, name: str, metrics: tuple[str, ...], fail) -> None:
    """``methods`` (at ``name``) is an object of method objects, each with ``metrics``."""
    if not isinstance(methods, dict):
        fail(name, "an object of methods", methods)
    for method, values in methods.items():
        if not isinstance(values, dict):
            fail(f"{name}.{method}", "an object", values)
        for metric in metrics:
            if metric not in values:
                fail(f"{name}.{method}", f"an object with {metric!r}", values)
            value = values[metric]
            if value is not None and (isinstance(value, bool)
                                      or not isinstance(value, (int, float))
                                      or not math.isfinite(value)):
                fail(f"{name}.{method}.{metric}", "a number or null", value)


def _brief(value) -> str:
    """A short display of a JSON value for an error message."""
    text = repr(value) if isinstance(value, str) else json.dumps(value)
    return text if len(text) <= 40 else text[:37] + "..."
