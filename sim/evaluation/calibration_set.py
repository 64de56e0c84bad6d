"""The calibration set of ``ppgp evaluate``: which grasps it holds, and what its trials say.

Per method and part, :func:`select` draws from the method's tau = 0 plan, on each chosen pose,
up to ``per_bin`` grasps uniformly from every P_F bin that has grasps
(:func:`sim.evaluation.calibration.stratified_selection`), with a generator seeded by (run
seed, pose, method) only, so the set does not depend on the workers or on other methods.
:func:`calibration_metrics` turns the set's trial rows into the ``calibration`` objects of
metrics.json; :func:`grasp_rate_rows` gives the per-grasp rates of the CSV. Pure functions
of plans and rows (no physics).
"""

from __future__ import annotations

import dataclasses
import zlib
from collections import Counter

import numpy as np

from sim.evaluation.calibration import calibration_report, stratified_selection
from sim.simulate import grasp_rates
from sim.stats import wilson_interval
from sim.trial_log import OUTCOMES

SELECTION_STREAM = 11
"""Mixed into the seed of the selection's generator (the trials use the run seed directly)."""
REPORT_STREAM = 12
"""Mixed into the seed of the bootstrap and ceiling draws."""
NOT_MODELLED = ("approach_collision_part", "approach_collision_table")
"""Failure outcomes P_F does not model: it scores contacts, not the approach to them."""


def method_code(method: str) -> int:
    """A method's name as an integer, for seeding (CRC-32 of its UTF-8 bytes)."""
    return zlib.crc32(method.encode("utf-8"))


def select(grasps, pose_ids, per_bin: int, bins: int, seed: int, method: str):
    """The calibration subset of a checked grasps file (:class:`sim.simulate.GraspsFile`):
    the poses in ``pose_ids`` only, each with its stratified grasps (file order kept)."""
    poses = []
    for pose in grasps.poses:
        if pose["pose_id"] not in pose_ids:
            continue
        kept = set()
        if pose["grasps"]:
            rng = np.random.default_rng([seed, SELECTION_STREAM, pose["pose_id"],
                                         method_code(method)])
            kept = set(stratified_selection([g["id"] for g in pose["grasps"]],
                                            [g["p_f"] for g in pose["grasps"]], per_bin, rng,
                                            bins=bins))
        poses.append({**pose, "grasps": [g for g in pose["grasps"] if g["id"] in kept]})
    return dataclasses.replace(grasps, poses=tuple(poses))


def _share(count: int, total: int) -> float | None:
    return count / total if total else None


def failure_causes(rows) -> dict:
    """What the failed trials (outcome not ``success`` nor ``sim_error``) ended in:
    ``{"failures", "outcomes": {name: {"count", "share"}} (OUTCOMES order, those that occur),
    "not_modelled": {"outcomes", "count", "share"}}``, shares of the failures (None for
    none); ``not_modelled`` are the approach collisions, which P_F does not model."""
    failed = Counter(r["outcome"] for r in rows if r["outcome"] not in ("success", "sim_error"))
    total = sum(failed.values())
    missing = sum(failed[name] for name in NOT_MODELLED)
    return {"failures": total,
            "outcomes": {name: {"count": failed[name], "share": _share(failed[name], total)}
                         for name in OUTCOMES if failed[name]},
            "not_modelled": {"outcomes": list(NOT_MODELLED), "count": missing,
                             "share": _share(missing, total)}}


def _lift_rate(successes: int, trials: int) -> dict:
    if not trials:
        return {"value": None, "lo": None, "hi": None}
    lo, hi = wilson_interval(successes, trials)
    return {"value": successes / trials, "lo": float(lo), "hi": float(hi)}


def _report(rows, seed: int, stream: int, bins: int) -> dict:
    counted = [r for r in rows if r["outcome"] != "sim_error"]
    success = np.array([r["outcome"] == "success" for r in counted], dtype=bool)
    report = calibration_report(
        np.array([float(r["p_f"]) for r in counted]), success,
        np.array([r["part"] for r in counted], dtype=object),
        np.array([f"{r['method']}/{r['pose_id']}/{r['grasp_id']}" for r in counted],
                 dtype=object),
        np.random.default_rng([seed, REPORT_STREAM, stream]), bins=bins)
    return {**report, "lift_rate": _lift_rate(int(success.sum()), len(counted)),
            "sim_errors": len(rows) - len(counted), "causes": failure_causes(rows)}


def calibration_metrics(rows, methods, seed: int, bins: int) -> dict:
    """``{"pooled": report, "methods": {method: report}}`` over the calibration trials
    ``rows`` (each with ``part``, ``method``, ``pose_id``, ``grasp_id``, ``p_f``, ``outcome``;
    in a fixed order). A report is :func:`~sim.evaluation.calibration.calibration_report` of
    P_F (pairs compared within a part for ``auc_within_part``; a grasp is (method, pose,
    grasp id)) plus ``lift_rate`` ``{"value", "lo", "hi"}`` (Wilson 95 %), ``sim_errors``
    (trials left out) and ``causes`` (:func:`failure_causes`). Pooled over methods, a part's
    pairs span its methods' grasps (the same true part)."""
    return {"pooled": _report(rows, seed, 0, bins),
            "methods": {m: _report([r for r in rows if r["method"] == m], seed, k + 1, bins)
                        for k, m in enumerate(methods)}}


RATE_FIELDS = ("grasp", "method", "part", "pose", "p_f", "p_s", "force_closure", "epsilon",
               "p_f_exec", "p_s_exec", "e_s_exec", "trials", "successes", "rate", "lo", "hi")


def grasp_rate_rows(rows) -> list[list]:
    """Per grasp of the calibration trials, grouped by part and method in the order they
    first occur, then in (pose, grasp) order: the values of :data:`RATE_FIELDS`
    (:func:`sim.simulate.grasp_rates`: the rate and its Wilson 95 % interval; the comparator
    scores of :mod:`sim.evaluation.comparators` from the grasp's rows)."""
    groups: dict[tuple[str, str], list] = {}
    for r in rows:
        groups.setdefault((r["part"], r["method"]), []).append(r)
    out = []
    for (part, method), group in groups.items():
        first = {}
        for r in group:
            first.setdefault((r["pose_id"], r["grasp_id"]), r)
        for g in grasp_rates(group):
            scores = first[(g["pose_id"], g["grasp_id"])]
            out.append([g["grasp_id"], method, part, g["pose_id"], g["p_f"], scores["p_s"],
                        scores["force_closure"], scores["epsilon"], scores["p_f_exec"],
                        scores["p_s_exec"], scores["e_s_exec"], g["trials"],
                        g["successes"], g["rate"], g["low"], g["high"]])
    return out
