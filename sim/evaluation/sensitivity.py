"""``ppgp evaluate --sensitivity`` and ``--convergence``: the calibration set run again under
changed physics, and what moved.

Both rerun the trials of the calibration set (the same grasps of the same tau = 0 plans, the
same trial seeds, so the same drawn perturbations wherever the noise sigmas are the same),
one change at a time against the campaign's own run, each into a trial log of its own
(``work/<part>/sensitivity/<method>.<name>.trials.jsonl``, ``work/<part>/convergence/...``,
resumed like every trial log). What a change is, as :func:`sim.simulate.simulate` keywords
(:func:`point_changes`, :func:`variant_changes`):

- sensitivity ``grip_force`` x: the gripper's ``max_grip_force`` times x, and the trial
  setting ``flight_speed`` times x, which keeps the fingers' drive mass
  (``max_grip_force * time_step / flight_speed``, :func:`sim.gripper_body.drive_mass`) that of
  the real gripper: a weaker grip, not a lighter finger;
- sensitivity ``mu`` v: the part's mean friction coefficient v (the plan's ``sigma_mu`` still
  drawn about it); P_F was computed at the plan's ``mu``, so this is a world that differs
  from P_F's model;
- sensitivity ``noise_scale`` s: the plan's sigmas times s;
- convergence ``time_step`` dt: the step dt, and every setting counted in steps scaled so that
  it lasts as long in seconds (``check_every`` 12 steps = 50 ms, ``stall_steps`` 3 = 12.5 ms,
  rounded up) and ``flight_speed`` scaled by dt / (1/240) (the same drive mass); every other
  duration is in seconds already (:class:`sim.trial.TrialSettings`);
- convergence ``solver_iterations`` n; convergence ``coacd_threshold`` t: the part body
  decomposed at t (a coacd run of its own, cached).

:func:`study_summary` is the statistics of one set of rows (a grid point, or the campaign's
run as the baseline): lift rate with its Wilson interval, P_F's AUC pooled and within part,
Spearman and the Brier scores (each with its cluster-bootstrap interval and perfect-predictor
ceiling, :func:`sim.evaluation.calibration.calibration_report`; P_F is the only score a plan
records per grasp, so these are every metric the calibration set has), the per-part and
per-method AUCs and the failure causes. :func:`sensitivity_metrics` adds each point's change
from the baseline and its comparators (every score of the calibration grasps against the
point's trials, :func:`sim.evaluation.comparators.comparator_metrics`: the same grasps, so the
same scores, against other outcomes); :func:`flips` counts, trial by trial (matched by part, method, pose, grasp
and repeat), the outcomes a convergence variant changes. Pure functions of rows (no physics).
"""

from __future__ import annotations

import math
from collections import Counter

from sim.evaluation.calibration_set import calibration_metrics
from sim.evaluation.comparators import comparator_metrics
from sim.stats import wilson_interval

STATISTICS = ("auc", "auc_within_part", "spearman", "brier_trials", "brier_rates")
"""The statistics of :func:`study_summary` (each ``{value, lo, hi, ceiling}``)."""


def study_name(variable: str, value: float) -> str:
    """The file-name part of a grid point or variant: ``grip_force-0.05``, ``time_step-0.001``."""
    return f"{variable}-{value:g}"


def point_changes(variable: str, value: float, max_grip_force: float) -> dict:
    """The :func:`sim.simulate.simulate` keywords of a sensitivity grid point (module
    docstring); ``max_grip_force`` (N) is the plan's gripper's."""
    if variable == "grip_force":
        from sim.trial import TrialSettings  # on use: the module loads PyBullet

        return {"grip_force": value * max_grip_force,
                "settings_changes": {"flight_speed": TrialSettings().flight_speed * value}}
    if variable in ("mu", "noise_scale"):
        return {variable: value}
    raise ValueError(f"unknown sensitivity variable {variable!r}")


def variant_changes(variant: str, value: float) -> dict:
    """The :func:`sim.simulate.simulate` keywords of a convergence variant (module docstring)."""
    from sim.trial import TrialSettings  # on use: the module loads PyBullet

    base = TrialSettings()
    if variant == "time_step":
        ratio = base.time_step / value  # steps per harness step

        def steps(count: int) -> int:
            return max(1, math.ceil(count * ratio - 1e-9))

        return {"settings_changes": {"time_step": value, "check_every": steps(base.check_every),
                                     "stall_steps": steps(base.stall_steps),
                                     "flight_speed": base.flight_speed / ratio}}
    if variant == "solver_iterations":
        return {"settings_changes": {"solver_iterations": int(value)}}
    if variant == "coacd_threshold":
        return {"coacd_threshold": value}
    raise ValueError(f"unknown convergence variant {variant!r}")


def _rate(count: int, total: int) -> dict:
    """``{count, of, share, lo, hi}``: a count out of a total with its Wilson 95 % interval
    (share and interval None for a total of 0)."""
    if not total:
        return {"count": count, "of": 0, "share": None, "lo": None, "hi": None}
    lo, hi = wilson_interval(count, total)
    return {"count": count, "of": total, "share": count / total, "lo": float(lo),
            "hi": float(hi)}


def study_summary(rows, methods, seed: int, bins: int) -> dict:
    """The statistics of one set of calibration rows (module docstring): ``trials, grasps,
    successes, sim_errors, lift_rate {value, lo, hi}``, the :data:`STATISTICS`, ``per_part
    {part: auc}``, ``methods {method: {trials, lift_rate, auc, auc_within_part}}`` and
    ``causes`` (:func:`sim.evaluation.calibration_set.failure_causes`).

    rows : trial rows with ``part``, ``method``, ``pose_id``, ``grasp_id``, ``p_f``,
        ``outcome``, in a fixed order; seed, bins : as :func:`calibration_metrics` (the same
        seed for every study, so their bootstraps resample the same grasps)
    """
    report = calibration_metrics(rows, methods, seed, bins)
    pooled = report["pooled"]
    return {**{key: pooled[key] for key in ("trials", "grasps", "successes", "sim_errors",
                                           "lift_rate", *STATISTICS)},
            "per_part": {p["part"]: p["auc"] for p in pooled["per_part"]},
            "methods": {m: {"trials": r["trials"], "lift_rate": r["lift_rate"],
                            "auc": r["auc"], "auc_within_part": r["auc_within_part"]}
                        for m, r in report["methods"].items()},
            "causes": pooled["causes"]}


def _delta(point: dict, baseline: dict) -> dict:
    """Each headline value of ``point`` minus the baseline's (None where either is undefined)."""
    def minus(a, b):
        return None if a is None or b is None else a - b

    return {key: minus(point[key]["value"], baseline[key]["value"])
            for key in ("lift_rate", *STATISTICS)}


def sensitivity_metrics(baseline_rows, points, methods, seed: int, bins: int,
                        baseline_settings: dict) -> dict:
    """metrics.json ``sensitivity``: ``{"baseline": {"settings", **summary}, "points":
    [{"variable", "value", "applied", **summary, "delta", "comparators"}]}``, ``comparators``
    as metrics.json ``calibration.comparators`` over the point's rows.

    baseline_rows : the campaign's calibration rows; points : (variable, value, applied, rows)
    per grid point, ``applied`` the simulate() keywords it ran with, the rows with the
    comparator scores; baseline_settings : the
    campaign's values of the variables (``grip_force`` 1.0, ``mu``, ``noise_scale``)
    """
    baseline = study_summary(baseline_rows, methods, seed, bins)
    out = []
    for variable, value, applied, rows in points:
        summary = study_summary(rows, methods, seed, bins)
        out.append({"variable": variable, "value": value, "applied": applied, **summary,
                    "delta": _delta(summary, baseline),
                    "comparators": comparator_metrics(rows, methods, seed)})
    return {"baseline": {"settings": baseline_settings, **baseline}, "points": out}


def _key(row: dict) -> tuple:
    return (row["part"], row["method"], row["pose_id"], row["grasp_id"], row["repeat"])


def flips(baseline_rows, variant_rows) -> dict:
    """How many trials a variant changes: the trials of both (matched by part, method, pose,
    grasp, repeat) where neither is ``sim_error`` are ``compared``; ``success`` counts those
    whose success (yes/no) differs, ``outcome`` those whose outcome differs, each
    ``{count, of, share, lo, hi}`` (Wilson 95 %); ``transitions`` ``[{from, to, count}]`` of
    the differing outcomes, most frequent first (ties by name); ``unmatched`` the trials only
    one side has, ``sim_errors`` the matched ones either side lost; ``per_part`` the same
    ``success`` and ``outcome`` counts per part."""
    base = {_key(r): r["outcome"] for r in baseline_rows}
    pairs, unmatched, errors = [], 0, 0
    seen = set()
    for row in variant_rows:
        key = _key(row)
        seen.add(key)
        if key not in base:
            unmatched += 1
        elif "sim_error" in (base[key], row["outcome"]):
            errors += 1
        else:
            pairs.append((key[0], base[key], row["outcome"]))
    unmatched += len(set(base) - seen)

    def counts(items) -> dict:
        items = list(items)
        success = sum((a == "success") != (b == "success") for _, a, b in items)
        return {"success": _rate(success, len(items)),
                "outcome": _rate(sum(a != b for _, a, b in items), len(items))}

    moved = Counter((a, b) for _, a, b in pairs if a != b)
    parts = sorted({part for part, _, _ in pairs})
    return {"compared": len(pairs), **counts(pairs),
            "transitions": [{"from": a, "to": b, "count": n} for (a, b), n in
                            sorted(moved.items(), key=lambda item: (-item[1], item[0]))],
            "unmatched": unmatched, "sim_errors": errors,
            "per_part": {part: counts(p for p in pairs if p[0] == part) for part in parts}}


def convergence_metrics(baseline_rows, variants, methods, seed: int, bins: int) -> dict:
    """metrics.json ``convergence``: ``{"baseline": {trials, lift_rate, auc}, "variants":
    [{"variant", "value", "applied", "flips": flips(...), "trials", "lift_rate", "auc",
    "auc_within_part"}]}``; variants : (variant, value, applied, rows)."""
    def headline(rows) -> dict:
        s = study_summary(rows, methods, seed, bins)
        return {key: s[key] for key in ("trials", "lift_rate", "auc", "auc_within_part")}

    return {"baseline": headline(baseline_rows),
            "variants": [{"variant": variant, "value": value, "applied": applied,
                          "flips": flips(baseline_rows, rows), **headline(rows)}
                         for variant, value, applied, rows in variants]}
