"""Metrics of the evaluation (paper Section VI): calibration of P_F, Table I and its findings.

Pure functions on numbers the campaign has already measured (they import no geometry or
physics). Coverage itself is :mod:`planner.coverage`; the trial counts come from
:func:`sim.simulate.summary_of`; the audit from :func:`planner.owner.audit.audit_package`. The
objects returned are the ``calibration``, ``per_part[i].methods[METHOD]``, ``table1`` and
``paper_table1`` objects of ``metrics.json`` (``ppgp.metrics/1``, `/work/notes/metrics_schema.md`
and the README), plus :func:`findings`, the paper's three claims checked on our Table I.

Conventions: ``pct_*`` values are percentages (0..100), ``lift_success`` and coverages are
fractions (0..1); a ratio whose denominator is 0 is ``None`` (null in JSON), never 0 or NaN.
"""

from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np

PAPER_TABLE1 = {
    "delete": {"mean_coverage": 0.79, "pct_collision_true": 6.9, "similarity": 1.05},
    "bbox": {"mean_coverage": 0.70, "pct_collision_true": 0.0, "similarity": 2.60},
    "hull": {"mean_coverage": 0.74, "pct_collision_true": 0.0, "similarity": 3.22},
}
"""The paper's Table I (23 Thingiverse parts): mean coverage alpha, % of planned grasps in
collision on the true part, MV-CNN similarity (Dex-Net 1.0; higher is more similar, on a scale
of its own: our ``similarity`` is a multi-view depth similarity in [0, 1], not comparable in
value, only in order)."""

DISTORTION_KEYS = ("chamfer_mm", "hausdorff_mm", "volume_ratio")
"""The audit's distortion fields (planner.owner.audit) copied into ``distortion``."""

BINS = 10


# ----------------------------------------------------------------------------- calibration


def _labels(labels, count: int) -> np.ndarray:
    """``labels`` (bool or 0/1) as a (count,) bool array; ValueError otherwise."""
    y = np.asarray(labels).reshape(-1)
    if y.dtype != bool:
        if y.size and not np.isin(y, (0, 1)).all():
            raise ValueError("success labels must be booleans or 0/1")
        y = y.astype(bool)
    if len(y) != count:
        raise ValueError(f"{count} scores but {len(y)} success labels")
    return y


def _scores_labels(p_f, success) -> tuple[np.ndarray, np.ndarray]:
    """``p_f`` as (N,) float64 in [0, 1] and ``success`` as (N,) bool; ValueError otherwise."""
    p = np.asarray(p_f, dtype=np.float64).reshape(-1)
    if not np.isfinite(p).all() or ((p < 0) | (p > 1)).any():
        raise ValueError("p_f must be finite probabilities in [0, 1]")
    return p, _labels(success, len(p))


def brier(p_f, success) -> float | None:
    """Brier score ``mean((p_f - success)^2)`` in [0, 1] (0 is perfect), None for no trials.

    ``p_f``: (N,) predicted probabilities of success in [0, 1]; ``success``: (N,) bool or 0/1,
    the simulated outcomes (lifted or not).
    """
    p, y = _scores_labels(p_f, success)
    if len(p) == 0:
        return None
    return float(np.mean((p - y) ** 2))


def _average_ranks(values: np.ndarray) -> np.ndarray:
    """Ranks 1..N of (N,) ``values``, tied values sharing the mean of their ranks."""
    order = np.argsort(values, kind="stable")
    ordered = values[order]
    starts = np.flatnonzero(np.r_[True, ordered[1:] != ordered[:-1]])
    ends = np.r_[starts[1:], len(values)]  # exclusive
    group_rank = (starts + 1 + ends) / 2.0  # mean of ranks starts+1 .. ends
    ranks = np.empty(len(values))
    ranks[order] = np.repeat(group_rank, ends - starts)
    return ranks


def roc_auc(scores, labels) -> float | None:
    """Area under the ROC curve in [0, 1]: P(score of a positive > score of a negative), ties 1/2.

    ``scores``: (N,) finite floats (here P_F, any monotone score works); ``labels``: (N,) bool or
    0/1. Computed by the Mann-Whitney U statistic with average ranks for ties,
    ``(R_pos - n_pos (n_pos + 1) / 2) / (n_pos n_neg)``, exactly the pair count
    ``(#{s_pos > s_neg} + 0.5 #{s_pos == s_neg}) / (n_pos n_neg)``. None when a class is absent
    (the area is undefined). 0.5 is chance; below 0.5 the score ranks failures higher.
    """
    s = np.asarray(scores, dtype=np.float64).reshape(-1)
    if not np.isfinite(s).all():
        raise ValueError("scores must be finite")
    y = _labels(labels, len(s))
    positives = int(y.sum())
    negatives = len(y) - positives
    if positives == 0 or negatives == 0:
        return None
    rank_sum = float(_average_ranks(s)[y].sum())
    return (rank_sum - positives * (positives + 1) / 2.0) / (positives * negatives)


def reliability_bins(p_f, success, bins: int = BINS) -> list[dict]:
    """The reliability diagram: trials grouped by P_F into ``bins`` equal bins on [0, 1].

    ``p_f``: (N,) in [0, 1]; ``success``: (N,) bool or 0/1. Bin k is ``[k / bins, (k + 1) /
    bins)``, the last one closed (``p_f == 1.0`` falls in it; ``0.0`` in the first). Returns
    ``bins`` dicts in order, ``{"lo", "hi", "count", "mean_p_f", "success_rate"}``, with
    ``mean_p_f`` (mean P_F of the bin's trials) and ``success_rate`` (their fraction lifted)
    None for an empty bin. A calibrated P_F has ``success_rate`` close to ``mean_p_f``.
    """
    if isinstance(bins, bool) or not isinstance(bins, (int, np.integer)) or bins < 1:
        raise ValueError(f"bins must be a positive integer, got {bins!r}")
    p, y = _scores_labels(p_f, success)
    edges = np.arange(bins + 1) / bins  # correctly rounded: 0.3, not 0.30000000000000004
    index = np.minimum(np.searchsorted(edges, p, side="right") - 1, bins - 1)
    count = np.bincount(index, minlength=bins)
    p_sum = np.bincount(index, weights=p, minlength=bins)
    y_sum = np.bincount(index, weights=y.astype(np.float64), minlength=bins)
    return [{"lo": float(edges[k]), "hi": float(edges[k + 1]), "count": int(count[k]),
             "mean_p_f": float(p_sum[k] / count[k]) if count[k] else None,
             "success_rate": float(y_sum[k] / count[k]) if count[k] else None}
            for k in range(bins)]


def calibration(p_f, success, bins: int = BINS) -> dict:
    """The ``calibration`` object of metrics.json: does P_F predict simulated lift success?

    ``p_f``: (N,) planned robustness of every simulated trial (all methods pooled);
    ``success``: (N,) bool, the trial lifted the part. Returns ``{"trials", "positives"
    (successes), "brier", "roc_auc", "bins"}`` (:func:`brier`, :func:`roc_auc`,
    :func:`reliability_bins`).
    """
    p, y = _scores_labels(p_f, success)
    return {"trials": len(p), "positives": int(y.sum()), "brier": brier(p, y),
            "roc_auc": roc_auc(p, y), "bins": reliability_bins(p, y, bins)}


# ----------------------------------------------------------------------------- Table I


def _ratio(numerator: float, denominator: float, scale: float = 1.0) -> float | None:
    """``scale * numerator / denominator``, None when the denominator is 0."""
    return scale * numerator / denominator if denominator else None


def _mean(values) -> float | None:
    """Mean of the values that are not None, None when there are none."""
    known = [float(v) for v in values if v is not None]
    return float(np.mean(known)) if known else None


def method_summary(*, grasps: int, collision_true: int, coverage_top_pose: float | None,
                   coverage_poses: Sequence[Mapping], trials: Mapping,
                   audit: Mapping | None = None, package_faces: int | None = None) -> dict:
    """One part's ``per_part[i].methods[METHOD]`` object of metrics.json.

    grasps : planned grasps on the top pose (int)
    collision_true : how many of them collide with the TRUE mesh (exact geometry, python-fcl)
    coverage_top_pose : alpha(Gamma, E) on the top pose in [0, 1] (planner.coverage), or None
    coverage_poses : per pose with p >= min_prob, ``{"pose_id", "probability", "grasps",
        "executable", "coverage"}`` (copied, in the given order)
    trials : :func:`sim.simulate.summary_of` of the method's simulated trial rows (reads
        ``trials``, ``success``, ``approach_collision_part``, ``approach_collision_table`` and
        ``outcomes``)
    audit : the method's ``ppgp.audit/1`` report (planner.owner.audit), None for the unmasked
        baseline: gives ``similarity`` and ``distortion`` (:data:`DISTORTION_KEYS`)
    package_faces : faces of the masked package, None for the unmasked baseline

    ``pct_collision_true = 100 collision_true / grasps``, ``lift_success = success / trials``,
    ``approach_collisions`` = part + table approach collisions in the physics,
    ``pct_collision_physics = 100 approach_collisions / trials``; each None when its denominator
    is 0.
    """
    if not 0 <= collision_true <= grasps:
        raise ValueError(f"collision_true {collision_true} must be in 0..grasps ({grasps})")
    if coverage_top_pose is not None and not 0.0 <= coverage_top_pose <= 1.0:
        raise ValueError(f"coverage_top_pose {coverage_top_pose} must be in [0, 1] or None")
    count, success = int(trials["trials"]), int(trials["success"])
    collisions = int(trials["approach_collision_part"]) + int(trials["approach_collision_table"])
    return {
        "grasps": int(grasps),
        "coverage_top_pose": None if coverage_top_pose is None else float(coverage_top_pose),
        "coverage_poses": [{"pose_id": int(p["pose_id"]), "probability": float(p["probability"]),
                            "grasps": int(p["grasps"]), "executable": int(p["executable"]),
                            "coverage": float(p["coverage"])} for p in coverage_poses],
        "collision_true": int(collision_true),
        "pct_collision_true": _ratio(collision_true, grasps, 100.0),
        "trials": count,
        "success": success,
        "lift_success": _ratio(success, count),
        "approach_collisions": collisions,
        "pct_collision_physics": _ratio(collisions, count, 100.0),
        "outcomes": {str(name): int(k) for name, k in trials["outcomes"].items()},
        "similarity": None if audit is None else float(audit["similarity"]),
        "distortion": None if audit is None else {key: audit[key] for key in DISTORTION_KEYS},
        "package_faces": None if package_faces is None else int(package_faces),
    }


def table1(per_part: Sequence[Mapping], methods: Sequence[str]) -> dict:
    """The ``table1`` object of metrics.json: per method, Table I over the campaign's parts.

    per_part : the ``per_part`` list of metrics.json; every part must have every method (in
        ``methods``) in its ``methods`` object, built by :func:`method_summary`
    methods : the methods to tabulate, in output order (e.g. ``["unmasked", "delete", "bbox",
        "hull"]``)

    Per method (key order as in the schema):

    - ``mean_coverage``: mean over parts of ``coverage_top_pose``, every part weighing the
      same. A part without planned grasps enters with the value planner.coverage gave it:
      alpha(empty, E) = 0 when its executable set E is not empty (the paper's convention, so
      failing to plan is penalised, not skipped), 1 when E is empty too (nothing to cover). A
      part whose ``coverage_top_pose`` is None (undefined) is left out; None when every part
      is.
    - ``mean_coverage_poses``: each part's mean ``coverage`` over its ``coverage_poses`` (the
      poses with p >= min_prob), then the mean of those over parts, so a part with many
      stable poses weighs no more than one with few; parts with no listed pose are left out;
      None when no part lists one.
    - ``pct_collision_true``: 100 * sum of ``collision_true`` / sum of ``grasps`` (pooled over
      parts: every planned grasp of the top pose weighs the same); None for no grasps.
    - ``pct_collision_physics``: 100 * sum of ``approach_collisions`` / sum of ``trials``
      (pooled); None for no trials.
    - ``lift_success``: sum of ``success`` / sum of ``trials`` (pooled, a fraction); None for
      no trials.
    - ``similarity``: mean over parts of the audit similarity, parts with None left out (the
      unmasked baseline has none: None).
    - ``parts``: parts tabulated; ``parts_with_grasps``: of them, those with ``grasps`` > 0;
      ``grasps`` and ``trials``: sums over parts.
    """
    table = {}
    for method in methods:
        rows = []
        for part in per_part:
            if method not in part["methods"]:
                raise ValueError(f"part {part['name']!r} has no results for method {method!r}")
            rows.append(part["methods"][method])
        grasps = sum(r["grasps"] for r in rows)
        trials = sum(r["trials"] for r in rows)
        table[method] = {
            "mean_coverage": _mean(r["coverage_top_pose"] for r in rows),
            "mean_coverage_poses": _mean(_mean(p["coverage"] for p in r["coverage_poses"])
                                         for r in rows),
            "pct_collision_true": _ratio(sum(r["collision_true"] for r in rows), grasps, 100.0),
            "pct_collision_physics": _ratio(sum(r["approach_collisions"] for r in rows), trials,
                                            100.0),
            "lift_success": _ratio(sum(r["success"] for r in rows), trials),
            "similarity": _mean(r["similarity"] for r in rows),
            "parts": len(rows),
            "parts_with_grasps": sum(r["grasps"] > 0 for r in rows),
            "grasps": grasps,
            "trials": trials,
        }
    return table


def findings(table: Mapping) -> dict:
    """The paper's three findings (Section VI-B) checked on our ``table1`` object.

    Returns, in this order, ``{"delete_collides", "supersets_do_not_collide",
    "hull_covers_more_than_bbox"}``, each ``{"claim": str, "holds": bool, "reason": str}``
    (the reason is one sentence giving our numbers and the paper's):

    - ``delete_collides``: deletion lets planned grasps collide with the true part:
      ``pct_collision_true`` of delete > 0.
    - ``supersets_do_not_collide``: bbox and hull do not: ``pct_collision_true`` == 0 for both
      (exactly: it is a ratio of counts).
    - ``hull_covers_more_than_bbox``: ``mean_coverage`` of hull > that of bbox.

    A finding whose numbers are missing (method not in the table) or None (no planned grasps,
    no coverage) does not hold, and its reason names the missing numbers.
    """
    def get(method: str, key: str):
        return table.get(method, {}).get(key)

    delete, bbox, hull = (get(m, "pct_collision_true") for m in ("delete", "bbox", "hull"))

    def paper(method: str, key: str) -> float:
        return PAPER_TABLE1[method][key]

    def share(method: str, pct: float) -> str:  # counts too: 2 of 9000 is not "0.0 %"
        grasps = get(method, "grasps")
        count = "" if grasps is None else f"{round(pct * grasps / 100)} of {grasps}, "
        return f"{count}{pct:.2g} %"

    cover_bbox, cover_hull = get("bbox", "mean_coverage"), get("hull", "mean_coverage")
    return {
        "delete_collides": _finding(
            "deleting the private zone lets planned grasps collide with the true part",
            {"pct_collision_true of delete": delete}, lambda: delete > 0,
            lambda: f"{share('delete', delete)} of the grasps planned on delete packages "
                    f"collide with the true part (paper: {paper('delete', 'pct_collision_true')} %)."),
        "supersets_do_not_collide": _finding(
            "bbox and hull masks (supersets of the part) give no grasps in collision",
            {"pct_collision_true of bbox": bbox, "pct_collision_true of hull": hull},
            lambda: bbox == 0 and hull == 0,
            lambda: f"{share('bbox', bbox)} (bbox) and {share('hull', hull)} (hull) of the "
                    f"planned grasps collide with the true part (paper: "
                    f"{paper('bbox', 'pct_collision_true')} % and "
                    f"{paper('hull', 'pct_collision_true')} %)."),
        "hull_covers_more_than_bbox": _finding(
            "hull masking keeps more coverage than bbox masking",
            {"mean_coverage of hull": cover_hull, "mean_coverage of bbox": cover_bbox},
            lambda: cover_hull > cover_bbox,
            lambda: f"mean coverage {cover_hull:.3f} with hull against {cover_bbox:.3f} with "
                    f"bbox (paper: {paper('hull', 'mean_coverage'):.2f} against "
                    f"{paper('bbox', 'mean_coverage'):.2f})."),
    }


def _finding(claim: str, needed: Mapping, test, reason) -> dict:
    """``{"claim", "holds", "reason"}``; ``test`` and ``reason`` are callables evaluated only
    when no value in ``needed`` (name -> number or None) is None."""
    absent = [name for name, number in needed.items() if number is None]
    if absent:
        return {"claim": claim, "holds": False,
                "reason": f"undefined: no {' and no '.join(absent)} (no planned grasps, or the "
                          f"method was not evaluated)."}
    return {"claim": claim, "holds": bool(test()), "reason": reason()}
