"""The evaluation report: index.html, summary.md and CSV tables written from metrics.json.

:func:`write_report` reads a ``ppgp.metrics/1`` document (``docs/evaluation.md``, "Report") and writes, each file atomically, into the report folder:

- ``table1.csv``: one row per method of ``table1`` with the paper's Table I beside it
- ``per_part.csv``: one row per part and method (``outcomes.*`` and ``distortion.*`` columns
  flatten those objects)
- ``coverage_poses.csv``: one row per part, method and stable pose
- ``calibration.csv``: the reliability bins (of the calibration set, else of the Table I
  trials), with their Wilson intervals (``calibration_grasps.csv``, the set's per-grasp rates,
  is written by the evaluation, and linked when present)
- ``comparators.csv``: per execution (the campaign's, then each sensitivity point's), method
  group and score (nominal force closure, epsilon, P_F, P_S, P_F and P_S at the execution
  noise, and the paired gains P_S - P_F at each noise),
  the AUCs with intervals and ceilings, and per part, when metrics.json has
  ``calibration.comparators``
- ``pose_models.csv``: one row per part, pose model and method (the most probable pose under
  that model, Table I's numbers on it and the weighted coverage), when metrics.json has
  ``pose_models`` (the campaign's ``pose_models`` names more than the quasi-static model)
- ``sensitivity.csv``, ``convergence.csv``: per grid point and per convergence variant,
  when metrics.json has them (``ppgp evaluate --sensitivity``, ``--convergence``)
- ``timings.csv``: seconds per part, method and stage, only when timings are given
- ``summary.md`` and ``index.html``: the same content (Table I ours beside the paper's, the
  findings, the per-part table, the calibration, the figures) as Markdown and as one HTML page
  that opens offline (inline style, no script, figures by relative file name beside it)

Floats in CSV files have a fixed number of decimals, so the same metrics give the same bytes.
The figures linked are those of ``metrics["figures"]`` that exist in the folder.
"""

from __future__ import annotations

import csv
import html
import io
import os
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import quote

from planner.jsonio import write_bytes_atomic
from sim.evaluation.explain import (
    calibration_reading,
    convergence_reading,
    curve_findings,
    figure7_caption,
    finding_why,
    method_name,
    point_name,
    reading,
    sensitivity_reading,
)

CSV_DECIMALS = 6
TABLE1_FIELDS = ("mean_coverage", "mean_coverage_poses", "pct_collision_true",
                 "pct_collision_physics", "lift_success", "similarity", "parts",
                 "parts_with_grasps", "grasps", "trials")
PAPER_FIELDS = ("mean_coverage", "pct_collision_true", "similarity")
PART_FIELDS = ("name", "file", "units", "gamma", "faces", "top_pose")
PART_METHOD_FIELDS = ("grasps", "coverage_top_pose", "collision_true", "pct_collision_true",
                      "trials", "success", "lift_success", "approach_collisions",
                      "pct_collision_physics", "similarity", "package_faces")
POSE_FIELDS = ("pose_id", "probability", "grasps", "executable", "coverage")
POSE_MODEL_FIELDS = ("grasps", "coverage_top_pose", "coverage_weighted", "probability_planned",
                     "collision_true", "pct_collision_true", "trials", "success",
                     "lift_success", "pct_collision_physics")
BIN_FIELDS = ("lo", "hi", "count", "mean_p_f", "success_rate", "success_lo", "success_hi")
STAGES = ("mask", "audit", "plan", "executable", "simulate")

__all__ = ["write_report"]


# ----------------------------------------------------------------------------- CSV tables

def _csv_value(value: object) -> str:
    """A CSV cell: null empty, booleans true/false, floats with CSV_DECIMALS decimals."""
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return f"{value + 0.0:.{CSV_DECIMALS}f}"
    return str(value)


def _csv_text(header: list[str], rows: list[list[object]]) -> str:
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(header)
    writer.writerows([[_csv_value(v) for v in row] for row in rows])
    return buffer.getvalue()


def _scalar_keys(objects: list[dict | None]) -> list[str]:
    """Sorted union of the keys with scalar (non-container) values over ``objects``."""
    return sorted({k for obj in objects if obj for k, v in obj.items()
                   if not isinstance(v, (dict, list))})


def _table1_csv(metrics: dict) -> str:
    paper = metrics.get("paper_table1", {})
    header = ["method", *TABLE1_FIELDS, *(f"paper_{f}" for f in PAPER_FIELDS)]
    rows = [[method, *(row.get(f) for f in TABLE1_FIELDS),
             *(paper.get(method, {}).get(f) for f in PAPER_FIELDS)]
            for method, row in metrics["table1"].items()]
    return _csv_text(header, rows)


def _part_methods(metrics: dict) -> list[tuple[dict, str, dict]]:
    """(part, method, method record) over ``per_part`` in campaign and method order."""
    return [(part, method, record) for part in metrics["per_part"]
            for method, record in part["methods"].items()]


def _per_part_csv(metrics: dict) -> str:
    entries = _part_methods(metrics)
    outcomes = _scalar_keys([r.get("outcomes") for _, _, r in entries])
    distortion = _scalar_keys([r.get("distortion") for _, _, r in entries])
    header = [*PART_FIELDS, "method", *PART_METHOD_FIELDS,
              *(f"outcomes.{k}" for k in outcomes), *(f"distortion.{k}" for k in distortion)]
    rows = [[*(part.get(f) for f in PART_FIELDS), method, *(r.get(f) for f in PART_METHOD_FIELDS),
             *((r.get("outcomes") or {}).get(k, 0) for k in outcomes),
             *((r.get("distortion") or {}).get(k) for k in distortion)]
            for part, method, r in entries]
    return _csv_text(header, rows)


def _coverage_poses_csv(metrics: dict) -> str:
    rows = [[part["name"], method, *(pose.get(f) for f in POSE_FIELDS)]
            for part, method, r in _part_methods(metrics) for pose in r.get("coverage_poses", [])]
    return _csv_text(["name", "method", *POSE_FIELDS], rows)


def _pose_models_csv(metrics: dict) -> str:
    rows = [[part["name"], model, entry["top_pose"], entry["top_pose_planned"], method,
             *(r.get(f) for f in POSE_MODEL_FIELDS)]
            for part in metrics["per_part"] for model, entry in part["pose_models"].items()
            for method, r in entry["methods"].items()]
    return _csv_text(["name", "model", "top_pose", "top_pose_planned", "method",
                      *POSE_MODEL_FIELDS], rows)


def _reliability(calibration: dict) -> list[dict]:
    """The reliability bins shown: the calibration set's (pooled) if there is one, else those
    of the Table I trials."""
    pooled = calibration.get("pooled")
    return pooled["reliability"] if pooled else calibration["top_k"]["bins"]


def _calibration_csv(metrics: dict) -> str:
    rows = [[b.get(f) for f in BIN_FIELDS] for b in _reliability(metrics["calibration"])]
    return _csv_text(list(BIN_FIELDS), rows)


STUDY_STATISTICS = ("lift_rate", "auc", "auc_within_part", "spearman", "brier_trials",
                    "brier_rates")


def _sensitivity_csv(sensitivity: dict) -> str:
    """One row per grid point (the campaign's settings first, variable ``campaign``): each
    statistic's value, lo, hi (and ceiling mean where it has one) and change from the
    campaign's settings, the trials, the approach collisions' share of the failures."""
    base = sensitivity["baseline"]
    header = ["variable", "value", "trials"]
    for key in STUDY_STATISTICS:
        header += [key, f"{key}_lo", f"{key}_hi"]
        header += [] if key == "lift_rate" else [f"{key}_ceiling"]
        header.append(f"delta_{key}")
    header.append("approach_collision_share")

    def row(variable, value, r, delta):
        out = [variable, value, r["trials"]]
        for key in STUDY_STATISTICS:
            s = r[key]
            out += [s["value"], s["lo"], s["hi"]]
            out += [] if key == "lift_rate" else [(s.get("ceiling") or {}).get("mean")]
            out.append(delta.get(key))
        return out + [r["causes"]["not_modelled"]["share"]]

    rows = [row("campaign", None, base, {})]
    rows += [row(p["variable"], p["value"], p, p["delta"]) for p in sensitivity["points"]]
    return _csv_text(header, rows)


def _convergence_csv(convergence: dict) -> str:
    """One row per convergence variant: trials compared, success and outcome flips (count,
    share, Wilson interval), lift rate and P_F's AUC under the variant."""
    header = ["variant", "value", "compared", "success_flips", "success_share", "success_lo",
              "success_hi", "outcome_flips", "outcome_share", "outcome_lo", "outcome_hi",
              "unmatched", "sim_errors", "lift_rate", "auc"]
    rows = [[v["variant"], v["value"], v["flips"]["compared"],
             *(v["flips"][k][f] for k in ("success", "outcome")
               for f in ("count", "share", "lo", "hi")),
             v["flips"]["unmatched"], v["flips"]["sim_errors"], v["lift_rate"]["value"],
             v["auc"]["value"]] for v in convergence["variants"]]
    return _csv_text(header, rows)


def write_csv_atomic(path: str | os.PathLike, header: list[str], rows: list[list]) -> None:
    """A CSV table (this module's number format) written atomically."""
    write_bytes_atomic(Path(path), _csv_text(header, rows).encode("utf-8"))


def _timings_csv(timings: dict) -> str:
    entries = [(part["name"], method, stages) for part in timings["per_part"]
               for method, stages in part["methods"].items()]
    extra = [k for k in _scalar_keys([s for _, _, s in entries]) if k not in STAGES]
    stages = [*STAGES, *extra]
    rows = [[name, method, *(s.get(k) for k in stages)] for name, method, s in entries]
    return _csv_text(["name", "method", *stages], rows)


# ----------------------------------------------------------------------------- the document

@dataclass(frozen=True)
class _Table:
    header: list[str]
    rows: list[list[str]]


@dataclass(frozen=True)
class _Bullets:
    items: list[str]


@dataclass(frozen=True)
class _Image:
    file: str
    caption: str


@dataclass(frozen=True)
class _Links:
    items: list[tuple[str, str]]  # (file, text)


_Block = str | _Table | _Bullets | _Image | _Links  # a str is a paragraph of plain text


def _fixed(value: float | None, decimals: int) -> str:
    return "n/a" if value is None else f"{value + 0.0:.{decimals}f}"


def _campaign_text(metrics: dict) -> str:
    c = metrics["campaign"]
    poses = "" if c.get("min_prob") is None else f" (the poses with p >= {c['min_prob']:.3g})"
    return (f"{c['parts']} parts; methods {', '.join(c['methods'])} and the unmasked baseline; "
            f"gripper {c['gripper']}; n = {c['n']} grasps per stable pose{poses}, "
            f"tau = {c['tau']}; "
            f"top {c['sim_grasps']} grasps simulated per part and method; executable set "
            f"sampled up to {c['executable_sample']} candidates per pose; seed {c['seed']}.")


def _table1_section(metrics: dict) -> list[_Block]:
    paper = metrics.get("paper_table1", {})
    header = ["method", "mean alpha (ours)", "mean alpha (paper)", "% collision true (ours)",
              "% collision true (paper)", "similarity (ours)", "similarity (paper)",
              "% collision physics", "lift success", "mean alpha, all poses",
              "parts with grasps"]
    rows = []
    for method, row in metrics["table1"].items():
        theirs = paper.get(method)
        rows.append([
            method_name(method),
            _fixed(row.get("mean_coverage"), 3), _fixed(theirs and theirs["mean_coverage"], 2),
            _fixed(row.get("pct_collision_true"), 1),
            _fixed(theirs and theirs["pct_collision_true"], 1),
            _fixed(row.get("similarity"), 3), _fixed(theirs and theirs["similarity"], 2),
            _fixed(row.get("pct_collision_physics"), 1), _fixed(row.get("lift_success"), 3),
            _fixed(row.get("mean_coverage_poses"), 3),
            f"{row.get('parts_with_grasps', 0)} / {row.get('parts', 0)}"])
    return [_Table(header, rows),
            "Mean alpha: coverage of the executable set on the true part by the planned grasps, "
            "most probable stable pose, mean over parts. % collision true: planned grasps that "
            "collide with the exact true mesh (python-fcl); % collision physics: simulated "
            "trials ending in an approach collision; lift success: lifted / simulated trials. "
            "The paper's numbers are its Table I (23 Thingiverse parts). Its similarity is the "
            "MV-CNN kernel of Dex-Net 1.0 on its own scale; ours is the depth-image similarity in "
            "[0, 1] (1 = identical): compare the order of the methods, not the values.",
            *_sample_check_text(metrics.get("executable_sample_check"))]


def _pose_model_section(pose_models: dict) -> list[_Block]:
    """Table I under each pose model and what the choice changes (metrics ``pose_models``)."""
    tables, c = pose_models["tables"], pose_models["comparison"]
    header = ["model", "method", "mean alpha, most probable pose", "mean alpha, weighted",
              "% collision true", "% collision physics", "lift success", "parts with grasps"]
    rows = [[model, method_name(method), _fixed(r["mean_coverage"], 3),
             _fixed(r["mean_coverage_weighted"], 3), _fixed(r["pct_collision_true"], 1),
             _fixed(r["pct_collision_physics"], 1), _fixed(r["lift_success"], 3),
             f"{r['parts_with_grasps']} / {r['parts']}"]
            for model, table in tables.items() for method, r in table.items()]
    reference, model = c["reference"], c["model"]
    parts = next(iter(tables[reference].values()))["parts"]
    differs = c["top_pose_differs"]
    if differs:
        text = [f"The most probable pose under {model} is the {reference} one on "
                f"{parts - len(differs)} of {parts} parts (it differs on {', '.join(differs)})."]
    else:
        text = [f"The most probable pose under {model} is the {reference} one on every part, so "
                f"Table I on the most probable pose is the same under both models."]
    if c["top_pose_unplanned"]:
        text.append(f"On {', '.join(c['top_pose_unplanned'])} a model's most probable pose is "
                    f"below min_prob under {reference}, so it is not planned (the packages carry "
                    f"the {reference} probabilities): lower min_prob to plan it.")
    for key, what in ((("cost_top_pose", "on the most probable pose"),) if differs else ()) + (
            ("cost_weighted", "weighted by the pose probabilities"),):
        changes = [(m, v[key]["change"]) for m, v in c["methods"].items()
                   if v[key]["change"] is not None]
        if changes:
            worst = max(changes, key=lambda mv: abs(mv[1]))
            text.append(f"The mask's coverage cost (unmasked alpha minus the method's) "
                        f"{what} changes by at most {abs(worst[1]):.3f} ({method_name(worst[0])}: "
                        f"{c['methods'][worst[0]][key][reference]:.3f} under {reference}, "
                        f"{c['methods'][worst[0]][key][model]:.3f} under {model}).")
    text.append(f"The methods rank {'the same' if c['order_same'] else 'differently'} by "
                f"weighted alpha under both models.")
    return [" ".join(text), _Table(header, rows),
            "Weighted alpha: each method's coverage per planned pose weighted by the model's "
            "probabilities over the planned poses (the quasi-static packages plan the poses "
            "with p >= min_prob under quasi-static; metrics.json per part gives each model's "
            "probability_planned). The drops model drops the true part on the owner's side; "
            "the planning service sees the same packages."]


def _sample_check_text(check: dict | None) -> list[str]:
    """One paragraph on whether the executable-set sample is large enough (if measured)."""
    if not check:
        return []
    pairs = ", ".join(f"{method_name(m)} {_fixed(full, 3)} / {_fixed(half, 3)}"
                      for m, full in check["mean_coverage"].items()
                      for half in [check["mean_coverage_half_sample"].get(m)])
    return [f"Executable set: a seeded sample of up to {check['sample']} grasps per pose. Mean "
            f"alpha against the whole sample / against its first half: {pairs}; the largest "
            f"difference on one part is {_fixed(check['max_abs_difference'], 3)}."]


def _findings_section(metrics: dict) -> list[_Block]:
    """The Table I findings of :func:`sim.evaluation.metrics.findings` (each a claim, holds,
    reason) with why, and the Figure 6 findings of :func:`sim.evaluation.explain.curve_findings`."""
    table = [f"{f['claim']}: {'holds' if f['holds'] else 'does not hold'}. {f['reason']} "
             f"{finding_why(metrics, name, f)}".strip()
             for name, f in (metrics.get("findings") or {}).items()]
    curves = [f"{f['claim']}: {'holds' if f['holds'] else 'does not hold'}. {f['reason']}"
              for f in curve_findings(metrics)]
    return [_Bullets(table + curves)] if table or curves else []


def _per_part_section(metrics: dict) -> list[_Block]:
    header = ["part", "gamma", "faces", "method", "grasps", "alpha top pose",
              "% collision true", "% collision physics", "lift success", "trials", "similarity"]
    rows = [[part["name"], _fixed(part["gamma"], 3), str(part["faces"]), method_name(method),
             str(r["grasps"]), _fixed(r.get("coverage_top_pose"), 3),
             _fixed(r.get("pct_collision_true"), 1), _fixed(r.get("pct_collision_physics"), 1),
             _fixed(r.get("lift_success"), 3), str(r.get("trials", 0)),
             _fixed(r.get("similarity"), 3)]
            for part, method, r in _part_methods(metrics)]
    return [_Table(header, rows)]


def _with_ceiling(s: dict | None, decimals: int = 3) -> str:
    """``value [lo, hi] (ceiling mean [lo, hi])`` of a calibration statistic."""
    if not s:
        return "n/a"
    text = (f"{_fixed(s.get('value'), decimals)} [{_fixed(s.get('lo'), decimals)}, "
            f"{_fixed(s.get('hi'), decimals)}]")
    c = s.get("ceiling")
    if c:
        text += (f" (ceiling {_fixed(c.get('mean'), decimals)} [{_fixed(c.get('lo'), decimals)}"
                 f", {_fixed(c.get('hi'), decimals)}])")
    return text


def _set_text(c: dict) -> str:
    s, pooled = c["set"], c["pooled"]
    poses = "the most probable pose" + ("" if s["min_prob"] is None else
                                        f" and every pose with p >= {s['min_prob']:g}")
    noise = ("no execution noise" if s["noise"] == "none" else
             f"the plan's noise model at {s['noise_scale']:g} times its sigmas")
    tugs = f"tugs of {s['tug_k']:g} m g" if s["tug_k"] else "no tugs"
    return (f"Calibration set: per method and part, up to {s['per_bin']} grasps from each of "
            f"{s['bins']} P_F bins of the method's tau = 0 plan, on {poses}; each grasp tried "
            f"{s['repeats']} times under {noise}, {tugs}: {pooled['trials']} trials of "
            f"{pooled['grasps']} grasps, {pooled['successes']} succeeded. Intervals are 95 % "
            f"(a cluster bootstrap over grasps, {pooled['resamples']} resamples; Wilson for "
            f"rates); a ceiling is what a perfect predictor would reach on the same set "
            f"(outcomes drawn Bernoulli(P_F), {pooled['draws']} draws).")


def _calibration_set_section(c: dict) -> list[_Block]:
    reports = [("all methods", c["pooled"])] + [(method_name(m), r)
                                                for m, r in c["methods"].items()]
    summary = _Table(
        ["methods", "trials", "grasps", "lift rate", "AUC", "AUC within part", "Spearman",
         "Brier (trials)", "Brier (rates)", "approach collisions / failures"],
        [[name, str(r["trials"]), str(r["grasps"]), _with_ceiling(r["lift_rate"]),
          _with_ceiling(r["auc"]), _with_ceiling(r["auc_within_part"]),
          _with_ceiling(r["spearman"]), _with_ceiling(r.get("brier_trials")),
          _with_ceiling(r.get("brier_rates")),
          f"{r['causes']['not_modelled']['count']} / {r['causes']['failures']}"]
         for name, r in reports])
    per_part = _Table(["part", "grasps", "trials", "lifted", "AUC within the part"],
                      [[p["part"], str(p["grasps"]), str(p["trials"]), str(p["successes"]),
                        _with_ceiling(p["auc"])] for p in c["pooled"]["per_part"]])
    causes = c["pooled"]["causes"]
    failures = _Table(["failure", "trials", "share of failures"],
                      [[name, str(v["count"]), _fixed(v["share"], 3)]
                       for name, v in causes["outcomes"].items()])
    bins = _Table(["P_F bin", "trials", "mean P_F", "success rate", "95 % interval"],
                  [[f"{b['lo']:.2f}-{b['hi']:.2f}", str(b["count"]), _fixed(b["mean_p_f"], 3),
                    _fixed(b["success_rate"], 3),
                    f"[{_fixed(b['success_lo'], 3)}, {_fixed(b['success_hi'], 3)}]"]
                   for b in c["pooled"]["reliability"] if b["count"]])
    return [_set_text(c), summary, _Bullets(calibration_reading(c)) if calibration_reading(c)
            else "No statistic is defined on this set.",
            "AUC per part (pairs of trials of the part, every method's grasps):", per_part,
            "Failure causes (all methods):", failures,
            "Reliability (all methods; the interval counts trials as independent):", bins]


def _calibration_section(metrics: dict) -> list[_Block]:
    c = metrics["calibration"]
    top = c["top_k"]
    blocks = _calibration_set_section(c) if c.get("pooled") else [
        "No calibration set (calibration_per_bin = 0)."]
    blocks.append(f"The Table I trials (the top grasps by P_F, a narrow P_F range, so not a "
                  f"calibration measure): {top['trials']} trials, {top['positives']} lifted; "
                  f"Brier {_fixed(top['brier'], 4)}, ROC AUC {_fixed(top['roc_auc'], 3)}.")
    return blocks


SCORE_NAMES = {"force_closure": "nominal force closure", "epsilon": "Ferrari-Canny epsilon",
               "p_f": "P_F", "p_s": "P_S", "p_f_exec": "P_F at the execution noise",
               "p_s_exec": "P_S at the execution noise",
               "e_s_exec": "robust epsilon E_S at the execution noise"}
"""How the report names the comparator scores (metrics.json ``calibration.comparators``)."""
GAIN_NAMES = {"ps_minus_pf": ("p_s - p_f", "P_S - P_F"),
              "ps_minus_pf_exec": ("p_s_exec - p_f_exec", "P_S - P_F at the execution noise"),
              "es_minus_ps_exec": ("e_s_exec - p_s_exec", "E_S - P_S at the execution noise")}
"""The paired gains of metrics.json ``calibration.comparators``: (CSV name, report name)."""
VERDICT_NAMES = {"success": "lifts (force closure, free approach)",
                 "no_closure": "no force closure",
                 "within_margin": "collides within the clearance margin only",
                 "collision_part": "collides with the part",
                 "collision_table": "collides with the table"}
"""How the report names P_S's verdicts on the trials (metrics.json ``verdicts``)."""
PHYSICS_NAMES = {"lifted": "lifted", "approach_collision_part": "approach collision, part",
                 "approach_collision_table": "approach collision, table",
                 "other_failure": "other failure"}
"""How the report names the verdict table's columns (:data:`sim.evaluation.comparators.PHYSICS`)."""


def _verdict_blocks(groups: list[tuple[str, dict]]) -> list[_Block]:
    """The table of P_S's verdicts against the trials' outcomes, per method group, and the
    agreement (none for a metrics.json of before)."""
    judged = [(name, g["verdicts"]) for name, g in groups if g.get("verdicts")]
    if not judged:
        return []
    rows = [[name if k == 0 else "", VERDICT_NAMES[verdict],
             *(str(n) for n in counts.values()),
             _with_ceiling(v["agreement"]) if k == 0 else ""]
            for name, v in judged for k, (verdict, counts) in enumerate(v["counts"].items())]
    pooled = judged[0][1]
    return [f"P_S's test of one sample at each trial's own drawn noise (the executed gripper "
            f"seen from where the part rests, on the package, with the plan's clearance "
            f"margin), against how the trial ended: the model agrees on {pooled['agreed']} of "
            f"{pooled['trials']} trials. What separates the model from the physics is in the "
            f"off-diagonal cells.",
            _Table(["methods", "P_S's test says",
                    *(PHYSICS_NAMES[o] for o in next(iter(pooled["counts"].values()))),
                    "agreement"], rows)]


def _comparators_csv(comparators: dict, points: list[tuple[str, dict]]) -> str:
    """One row per execution (``campaign``, then each sensitivity point as ``variable=value``,
    ``points`` its comparators), method group (``all`` methods, then each method) and score,
    and one per group for the paired gain ``p_s - p_f``: each AUC statistic's value, lo, hi and
    ceiling mean (empty for scores that are not probabilities), then the AUC of each part."""
    parts = [p["part"] for p in comparators["pooled"]["scores"]["p_f"]["per_part"]]
    header = ["execution", "methods", "score", "trials"]
    for key in ("auc", "auc_within_part", "spearman"):
        header += [key, f"{key}_lo", f"{key}_hi", f"{key}_ceiling"]
    header += [f"auc_{part}" for part in parts]

    def row(execution, name, score, trials, stats, per_part):
        out = [execution, name, score, trials]
        for key in ("auc", "auc_within_part", "spearman"):
            s = stats.get(key) or {}
            out += [s.get("value"), s.get("lo"), s.get("hi"), (s.get("ceiling") or {}).get("mean")]
        auc = {p["part"]: p["auc"]["value"] for p in per_part}
        return out + [auc.get(part) for part in parts]

    rows = []
    for execution, c in [("campaign", comparators), *points]:
        for name, g in [("all", c["pooled"]), *c["methods"].items()]:
            rows += [row(execution, name, score, g["trials"], r, r["per_part"])
                     for score, r in g["scores"].items()]
            rows += [row(execution, name, csv_name, g["trials"], g[gain], g[gain]["per_part"])
                     for gain, (csv_name, _) in GAIN_NAMES.items() if gain in g]
    return _csv_text(header, rows)


def _scored_points(sensitivity: dict | None) -> list[dict]:
    """The sensitivity points that have comparators (metrics.json of before had none)."""
    return [p for p in (sensitivity or {}).get("points", []) if p.get("comparators")]


def _comparators_section(comparators: dict, sensitivity: dict | None) -> list[_Block]:
    pooled = comparators["pooled"]
    groups = [("all methods", pooled)] + [(method_name(m), g)
                                          for m, g in comparators["methods"].items()]
    table = _Table(
        ["methods", "score", "AUC", "AUC within part", "Spearman"],
        [[name if k == 0 else "", SCORE_NAMES[score], _with_ceiling(r["auc"]),
          _with_ceiling(r["auc_within_part"]), _with_ceiling(r["spearman"])]
         for name, g in groups for k, (score, r) in enumerate(g["scores"].items())])
    gains = _Table(["methods", "gain", "AUC", "AUC within part"],
                   [[name if k == 0 else "", title, _with_ceiling(g[gain]["auc"]),
                     _with_ceiling(g[gain]["auc_within_part"])] for name, g in groups
                    for k, (gain, title) in enumerate(_gains(g))])
    parts = [p["part"] for p in pooled["scores"]["p_f"]["per_part"]]
    per_part = _Table(["score", *parts],
                      [[SCORE_NAMES[score], *(_with_ceiling(p["auc"]) for p in r["per_part"])]
                       for score, r in pooled["scores"].items()]
                      + [[title, *(_with_ceiling(p["auc"]) for p in pooled[gain]["per_part"])]
                         for gain, title in _gains(pooled)])
    blocks = ["Each score of the calibration set's grasps against the same trials: nominal force "
              "closure (1 or 0 at the planned contacts, the plan's mu), the Ferrari-Canny "
              "epsilon (soft fingers, friction cones of 8 edges, torque over the package's "
              "largest radius from the centre of mass), the plan's P_F and P_S (the plan's own, "
              "or computed on the package under the plan's noise for a P_F plan), and P_F, "
              "P_S and the robust epsilon E_S (the mean epsilon of P_S's successful samples, 0 "
              "for the others) at the execution noise (the sigmas and friction the trials ran "
              "with, 100 in-plane samples on the package: what a planner told the robot's "
              "noise would predict). Intervals "
              "95 % from the same cluster-bootstrap resamples for every score; a ceiling (P_F "
              "and P_S only) is what a perfect predictor would reach on the same set.", table,
              "The paired gains of P_S over P_F, and of E_S over P_S (the AUC difference on "
              "each of the same resamples):", gains,
              "AUC within each part (all methods):", per_part, *_verdict_blocks(groups)]
    settings = sensitivity["baseline"]["settings"] if sensitivity else {}
    for point in _scored_points(sensitivity):
        c = point["comparators"]["pooled"]
        name = point_name(point["variable"], point["value"], settings)
        blocks += [f"The same grasps against the trials at {name} ({c['trials']} trials, all "
                   "methods):",
                   _Table(["score", "AUC", "AUC within part", "Spearman"],
                          [[SCORE_NAMES[score], _with_ceiling(r["auc"]),
                            _with_ceiling(r["auc_within_part"]), _with_ceiling(r["spearman"])]
                           for score, r in c["scores"].items()]
                          + [[title, _with_ceiling(c[gain]["auc"]),
                              _with_ceiling(c[gain]["auc_within_part"]), ""]
                             for gain, title in _gains(c)]),
                   *_verdict_blocks([("all methods", c)])]
    return blocks


def _gains(group: dict) -> list[tuple[str, str]]:
    """(key, report name) of the paired gains a comparator group has (metrics.json of before
    had only ``ps_minus_pf``)."""
    return [(gain, names[1]) for gain, names in GAIN_NAMES.items() if gain in group]


def _sensitivity_section(sensitivity: dict) -> list[_Block]:
    base = sensitivity["baseline"]
    settings = base["settings"]
    campaign = ", ".join(x for x in (
        f"grip force {settings['grip_force_n']:g} N",
        None if settings["mu"] is None else f"mu {settings['mu']:g}",
        None if settings["noise_scale"] is None else f"noise {settings['noise_scale']:g}x")
        if x)

    def row(name, r, delta):
        def moved(key):
            return "" if key not in delta else (
                "n/a" if delta[key] is None else f"{delta[key]:+.3f}")
        return [name, str(r["trials"]), _with_ceiling(r["lift_rate"]), moved("lift_rate"),
                _with_ceiling(r["auc"]), moved("auc"), _with_ceiling(r["auc_within_part"]),
                moved("auc_within_part"), _with_ceiling(r["spearman"]),
                _with_ceiling(r["brier_rates"]),
                f"{r['causes']['not_modelled']['count']} / {r['causes']['failures']}"]

    table = _Table(["settings", "trials", "lift rate", "change", "AUC", "change",
                    "AUC within part", "change", "Spearman", "Brier (rates)",
                    "approach collisions / failures"],
                   [row(f"campaign ({campaign})", base, {})]
                   + [row(point_name(p["variable"], p["value"], settings), p, p["delta"])
                      for p in sensitivity["points"]])
    methods = _Table(["settings", *(method_name(m) for m in base["methods"])],
                     [[name, *(f"{_fixed(r['lift_rate']['value'], 2)} / "
                               f"{_fixed(r['auc']['value'], 2)}" for r in x["methods"].values())]
                      for name, x in [("campaign", base)] + [
                          (point_name(p["variable"], p["value"], settings), p)
                          for p in sensitivity["points"]]])
    return ["The calibration set rerun with one setting changed at a time (the same grasps "
            "and trial seeds; intervals 95 %, ceilings those of a perfect predictor on the "
            "same grasps; 'change' is the value minus the campaign's):", table,
            _Bullets(sensitivity_reading(sensitivity)),
            "Per method, lift rate / P_F's AUC:", methods]


def _convergence_section(convergence: dict) -> list[_Block]:
    def share(r):
        return f"{r['count']} ({_fixed(r['share'], 3)} [{_fixed(r['lo'], 3)}, {_fixed(r['hi'], 3)}])"

    base = convergence["baseline"]
    table = _Table(["variant", "trials compared", "success flips", "outcome flips",
                    "lift rate", "AUC", "most frequent changes"],
                   [[point_name(v["variant"], v["value"]), str(v["flips"]["compared"]),
                     share(v["flips"]["success"]), share(v["flips"]["outcome"]),
                     f"{_fixed(base['lift_rate']['value'], 3)} -> "
                     f"{_fixed(v['lift_rate']['value'], 3)}",
                     f"{_fixed(base['auc']['value'], 3)} -> {_fixed(v['auc']['value'], 3)}",
                     "; ".join(f"{t['from']} -> {t['to']} {t['count']}"
                               for t in v["flips"]["transitions"][:3]) or "none"]
                    for v in convergence["variants"]])
    return ["The calibration set rerun with one integration or geometry setting changed at a "
            "time against the campaign's (1/240 s, 50 solver iterations, its coacd "
            "threshold), the same seeds and perturbations, trial by trial (shares with Wilson "
            "95 % intervals):", table, _Bullets(convergence_reading(convergence))]


def _figure_files(metrics: dict) -> list[tuple[str, str]]:
    """(file, caption) of every figure metrics lists, in report order."""
    figures = metrics.get("figures", {})
    named = [("figure6_privacy", "Figure 6 (left): privacy-coverage tradeoff: coverage of the "
                                 "plans on the hull masks of a nested part's labels against their "
                                 "privacy gamma (gamma 0: the unmasked plan)"),
             ("figure6_robustness", "Figure 6 (right): robustness-coverage tradeoff: coverage of "
                                    "the first label's hull plan at each threshold tau, against "
                                    "the executable set at tau = 0"),
             ("calibration", "Reliability diagram: P_F against trial success on the "
                             "calibration set, with Wilson intervals and the statistics beside "
                             "their perfect-predictor ceilings")]
    files = [(figures[key], caption) for key, caption in named if figures.get(key)]
    files += [(f["file"], figure7_caption(metrics, f)) for f in figures.get("figure7", [])]
    return files


def _document(folder: Path, metrics: dict, csv_files: list[str]) -> list[tuple[str, list[_Block]]]:
    """The report's sections as (heading, blocks)."""
    figures = [_Image(file, caption) for file, caption in _figure_files(metrics)
               if (folder / file).is_file()]
    files = [(name, name) for name in ("metrics.json", "timings.json") if (folder / name).is_file()]
    files += [(name, name) for name in csv_files]
    if (folder / "calibration_grasps.csv").is_file():
        files.append(("calibration_grasps.csv", "calibration_grasps.csv (per-grasp rates of "
                                                "the calibration set)"))
    sections = [("Campaign", [_campaign_text(metrics)]),
                ("Table I", _table1_section(metrics))]
    if reading(metrics):
        sections.append(("What the numbers say", [_Bullets(reading(metrics))]))
    findings = _findings_section(metrics)
    if findings:
        sections.append(("The paper's findings on this run", findings))
    if metrics.get("pose_models"):
        sections.append(("Pose model", _pose_model_section(metrics["pose_models"])))
    sections += [("Per part", _per_part_section(metrics)),
                 ("Calibration", _calibration_section(metrics))]
    comparators = metrics["calibration"].get("comparators")
    if comparators:
        sections.append(("Comparators", _comparators_section(comparators,
                                                             metrics.get("sensitivity"))))
    if metrics.get("sensitivity"):
        sections.append(("Sensitivity", _sensitivity_section(metrics["sensitivity"])))
    if metrics.get("convergence"):
        sections.append(("Convergence", _convergence_section(metrics["convergence"])))
    sections += [("Figures", figures or ["No figure was rendered."]),
                 ("Files", [_Links(files)])]
    return sections


# ----------------------------------------------------------------------------- renderers

def _md_cell(text: str) -> str:
    return text.replace("|", "\\|")


def _markdown(title: str, sections: list[tuple[str, list[_Block]]]) -> str:
    out = [f"# {title}", ""]
    for heading, blocks in sections:
        out += [f"## {heading}", ""]
        for block in blocks:
            if isinstance(block, str):
                out += [block, ""]
            elif isinstance(block, _Table):
                out.append("| " + " | ".join(map(_md_cell, block.header)) + " |")
                out.append("|" + "---|" * len(block.header))
                out += ["| " + " | ".join(map(_md_cell, row)) + " |" for row in block.rows]
                out.append("")
            elif isinstance(block, _Bullets):
                out += [f"- {item}" for item in block.items] + [""]
            elif isinstance(block, _Image):
                out += [f"![{block.caption}]({quote(block.file)})", "", f"*{block.caption}*", ""]
            else:
                out += [f"- [{text}]({quote(file)})" for file, text in block.items] + [""]
    return "\n".join(out)


_STYLE = ("body{font-family:sans-serif;max-width:75em;margin:1em auto;padding:0 1em;color:#222}"
          "table{border-collapse:collapse;margin:0.5em 0}"
          "th,td{border:1px solid #bbb;padding:0.2em 0.5em;text-align:right}"
          "th:first-child,td:first-child{text-align:left}th{background:#eee}"
          "figure{margin:1em 0}img{max-width:100%}figcaption{font-style:italic}")


def _html(title: str, sections: list[tuple[str, list[_Block]]]) -> str:
    e = html.escape
    out = ["<!DOCTYPE html>", '<html lang="en">', "<head>", '<meta charset="utf-8">',
           f"<title>{e(title)}</title>", f"<style>{_STYLE}</style>", "</head>", "<body>",
           f"<h1>{e(title)}</h1>"]
    for heading, blocks in sections:
        out.append(f"<h2>{e(heading)}</h2>")
        for block in blocks:
            if isinstance(block, str):
                out.append(f"<p>{e(block)}</p>")
            elif isinstance(block, _Table):
                out.append("<table>")
                out.append("<tr>" + "".join(f"<th>{e(h)}</th>" for h in block.header) + "</tr>")
                out += ["<tr>" + "".join(f"<td>{e(c)}</td>" for c in row) + "</tr>"
                        for row in block.rows]
                out.append("</table>")
            elif isinstance(block, _Bullets):
                out += ["<ul>", *(f"<li>{e(item)}</li>" for item in block.items), "</ul>"]
            elif isinstance(block, _Image):
                out.append(f'<figure><img src="{e(quote(block.file))}" alt="{e(block.caption)}">'
                           f"<figcaption>{e(block.caption)}</figcaption></figure>")
            else:
                out += ["<ul>", *(f'<li><a href="{e(quote(file))}">{e(text)}</a></li>'
                                  for file, text in block.items), "</ul>"]
    out += ["</body>", "</html>", ""]
    return "\n".join(out)


# ----------------------------------------------------------------------------- entry point

def write_report(folder: str | os.PathLike, metrics: dict, timings: dict | None = None) -> None:
    """Write the report files for ``metrics`` (a ``ppgp.metrics/1`` dict) into ``folder``.

    timings : a ``ppgp.timings/1`` dict (``{"per_part": [{"name", "methods": {METHOD:
        {"mask", "audit", "plan", "executable", "simulate"}}}]}``, seconds), or None to write
        no ``timings.csv`` (the one file that differs between runs)

    The folder is created if needed. Figures are not drawn here: the report links those of
    ``metrics["figures"]`` already in the folder. ``metrics["findings"]`` (``{name: {"claim": str,
    "holds": bool, "reason": str}}``, :func:`sim.evaluation.metrics.findings`), when present,
    is shown.
    """
    folder = Path(folder)
    tables = {"table1.csv": _table1_csv(metrics), "per_part.csv": _per_part_csv(metrics),
              "coverage_poses.csv": _coverage_poses_csv(metrics),
              "calibration.csv": _calibration_csv(metrics)}
    comparators = metrics["calibration"].get("comparators")
    if comparators:
        tables["comparators.csv"] = _comparators_csv(
            comparators, [(f"{p['variable']}={p['value']:g}", p["comparators"])
                          for p in _scored_points(metrics.get("sensitivity"))])
    else:
        (folder / "comparators.csv").unlink(missing_ok=True)  # of an earlier run
    if metrics.get("pose_models"):
        tables["pose_models.csv"] = _pose_models_csv(metrics)
    else:
        (folder / "pose_models.csv").unlink(missing_ok=True)  # of an earlier run
    if metrics.get("sensitivity"):
        tables["sensitivity.csv"] = _sensitivity_csv(metrics["sensitivity"])
    if metrics.get("convergence"):
        tables["convergence.csv"] = _convergence_csv(metrics["convergence"])
    if timings is not None:
        tables["timings.csv"] = _timings_csv(timings)
    for name, text in tables.items():
        write_bytes_atomic(folder / name, text.encode("utf-8"))
    title = f"ppgp evaluation: {metrics['campaign']['name']}"
    summary_sections = _document(folder, metrics, [*tables, "index.html"])
    write_bytes_atomic(folder / "summary.md", _markdown(title, summary_sections).encode("utf-8"))
    page_sections = _document(folder, metrics, [*tables, "summary.md"])
    write_bytes_atomic(folder / "index.html", _html(title, page_sections).encode("utf-8"))
