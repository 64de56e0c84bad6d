"""What a run's numbers say: the report's explanations, each derived from its metrics.json.

Pure functions of a ``ppgp.metrics/1`` dict (no geometry). Every sentence is chosen by the
run's own numbers (a claim is stated only when the numbers bear it out, and the numbers are
quoted), so the report never asserts a result the run did not measure:

- :func:`reading` - what Table I shows: the coverage each mask costs, the grasps that collide
  with the true part, and why simulated trials end in approach collisions;
- :func:`finding_why` - why each of the paper's Table I findings holds or not here;
- :func:`curve_findings` - the paper's Figure 6 findings (coverage never rises with privacy or
  with the robustness threshold) checked on the run's curves;
- :func:`figure7_caption` - what each panel of Figure 7 shows;
- :func:`sensitivity_reading`, :func:`convergence_reading` - how the calibration set's lift
  rate and P_F's AUC move over the sensitivity grid, and the outcomes each convergence
  variant flips.
"""

from __future__ import annotations

from collections.abc import Mapping

from planner.owner.replacements import MARGIN

METHOD_NAMES = {"unmasked": "Unmasked (baseline)", "delete": "Mesh deletion",
                "bbox": "Bounding box", "hull": "Convex hull"}
SAME = 5e-4
"""Coverages closer than this are reported as equal (the report shows 3 decimals)."""

__all__ = ["METHOD_NAMES", "convergence_reading", "curve_findings", "figure7_caption",
           "finding_why", "method_name", "point_name", "reading", "sensitivity_reading"]


def method_name(method: str) -> str:
    """The name a report shows for ``method``."""
    return METHOD_NAMES.get(method, method)


def _masked(metrics: Mapping) -> list[str]:
    return [m for m in metrics["campaign"]["methods"] if m in metrics["table1"]]


def _sum(metrics: Mapping, method: str, key: str) -> int:
    return sum(int(p["methods"][method].get(key) or 0) for p in metrics["per_part"]
               if method in p["methods"])


def _exhausted(metrics: Mapping, method: str) -> bool:
    """Every part's plan of ``method`` holds fewer than n grasps on the top pose: it holds
    every executable grasp its candidates gave, not a sample of them."""
    n = metrics["campaign"]["n"]
    return all(p["methods"][method]["grasps"] < n for p in metrics["per_part"]
               if method in p["methods"])


# ----------------------------------------------------------------------------- Table I


def _coverage_cost(metrics: Mapping) -> str | None:
    table = metrics["table1"]
    base = table.get("unmasked", {}).get("mean_coverage")
    masked = [(m, table[m].get("mean_coverage")) for m in _masked(metrics)]
    masked = [(m, c) for m, c in masked if c is not None]
    if base is None or not masked:
        return None
    values = ", ".join(f"{m} {c:.3f} ({table[m]['grasps']} grasps)" for m, c in masked)
    text = (f"Coverage: mean alpha {base:.3f} planned on the unmasked part "
            f"({table['unmasked']['grasps']} grasps on the top pose) against {values} on the "
            f"masked packages. ")
    lower = [m for m, c in masked if c < base - SAME]
    if lower:
        text += (f"Masking costs coverage with {', '.join(lower)}: the planner may not touch "
                 "the private faces, so the executable grasps on the private zone are gone, "
                 "and a box or hull also blocks approaches through the volume it adds. "
                 "Coverage is exp(-dispersion): it falls with the largest gap the plan leaves "
                 "in the executable set E, not with the number of grasps lost.")
    else:
        text += ("No mask costs coverage here: every executable grasp a mask gives up has a "
                 "kept grasp as near to it as the unmasked plan had (coverage is "
                 "exp(-dispersion), the largest gap, not a count).")
    higher = [m for m, c in masked if c > base + SAME]
    if higher:
        text += (f" {', '.join(higher)} covers more than the unmasked plan: that plan is a "
                 f"sample of n = {metrics['campaign']['n']} grasps out of more, so it can "
                 "leave gaps a smaller complete plan does not.")
    return text


def _true_collisions(metrics: Mapping) -> list[str]:
    out = []
    for method in _masked(metrics):
        grasps, hits = _sum(metrics, method, "grasps"), _sum(metrics, method, "collision_true")
        share = f"{hits} of {grasps} grasps planned on the {method} package"
        if method == "delete":
            out.append(
                f"Collisions with the true part: {share} collide with the exact true mesh. "
                + ("Deleting the private zone leaves a hole in the upload, so the planner sees "
                   "free space where the hidden geometry stands and puts fingers or palm "
                   "there." if hits else
                   "On these parts the deleted zone is not in the way of any planned grasp "
                   "(deleting a cut feature such as a bore leaves the same empty space the "
                   "true part has)."))
        elif method in ("bbox", "hull"):
            out.append(
                f"{method_name(method)}: {share} collide with the true part. "
                + ("The checks disagree although each replacement contains its private "
                   "component: a tolerance problem, please report it." if hits else
                   f"Each replacement contains its private component (grown by "
                   f"{MARGIN * 1e6:g} um), so a gripper pose that clears the mask clears the "
                   "true part."))
    return out


def _physics(metrics: Mapping) -> str | None:
    table = metrics["table1"]
    rows = [(m, table[m]) for m in ("unmasked", *_masked(metrics))
            if table.get(m, {}).get("trials")]
    if not rows:
        return None
    threshold = metrics["campaign"].get("coacd_threshold")
    cut = "coacd" if threshold is None else f"coacd, threshold {threshold:g}"
    counts = []
    for method, row in rows:
        part_hits = _sum(metrics, method, "approach_collisions")
        table_hits = sum(int((p["methods"][method].get("outcomes") or {})
                             .get("approach_collision_table", 0))
                         for p in metrics["per_part"] if method in p["methods"])
        where = f", {table_hits} with the table" if table_hits else ""
        counts.append(f"{method} {part_hits} of {row['trials']}{where}")
    text = ("Approach collisions in the physics check (simulated trials whose gripper touched "
            f"the part or the table before closing): {', '.join(counts)}. PyBullet holds the "
            f"true part as its convex decomposition ({cut}), not the exact mesh; its pieces "
            "bulge past concave true surfaces (inside corners, bores, slots) by up to about "
            "the threshold times the part's diagonal, so a grasp that clears the exact mesh "
            "can still touch a piece on the way in.")
    unmasked = dict(rows).get("unmasked")
    if unmasked is not None:
        hits = _sum(metrics, "unmasked", "approach_collisions")
        text += (f" The unmasked plan is collision-free on the exact true mesh, so its {hits} "
                 "approach collisions are that bulge (or the table)." if hits else
                 " The unmasked plan, collision-free on the exact true mesh, had none: its "
                 "simulated grasps stay clear of the bulges.")
    if "delete" in dict(rows):
        hits = _sum(metrics, "delete", "approach_collisions")
        true_hits = _sum(metrics, "delete", "collision_true")
        if hits and true_hits:
            text += (f" Mesh deletion's {hits} also include grasps into the hidden geometry: "
                     f"{true_hits} of its planned grasps collide with the exact true mesh.")
    return text


def reading(metrics: Mapping) -> list[str]:
    """Bullets on what Table I shows, each chosen and filled in by the run's numbers."""
    items = [_coverage_cost(metrics), *_true_collisions(metrics), _physics(metrics)]
    return [item for item in items if item]


# ----------------------------------------------------------------------------- findings


def finding_why(metrics: Mapping, name: str, finding: Mapping) -> str:
    """Why the Table I finding ``name`` (:func:`sim.evaluation.metrics.findings`) holds or not."""
    holds = finding["holds"]
    if finding["reason"].startswith("undefined"):
        return ""
    if name == "delete_collides":
        return ("Why: the planner saw a hole where the private zone is and planned through it."
                if holds else
                "Why: the private zones here are not in the way of any grasp planned on the "
                "delete packages.")
    if name == "supersets_do_not_collide":
        return ("Why: a box or hull contains its private component, so a pose clear of the "
                "mask is clear of the true part." if holds else
                "Why not: the mask and true-part collision checks disagree at a tolerance.")
    if name == "hull_covers_more_than_bbox":
        table = metrics["table1"]
        hull, bbox = table["hull"]["mean_coverage"], table["bbox"]["mean_coverage"]
        if holds:
            return ("Why: a hull lies inside its box, so it swallows less public surface and "
                    "blocks fewer approaches; more of E stays reachable.")
        if abs(hull - bbox) < SAME:
            return ("Why not: here the box hides and blocks nothing the hull does not (a "
                    "box-shaped private zone, or one far from every executable grasp).")
        sampled = [m for m in ("hull", "bbox") if not _exhausted(metrics, m)]
        return ("Why not: a hull lies inside its box, yet "
                + (f"the {' and '.join(sampled)} plans are samples of n = "
                   f"{metrics['campaign']['n']} grasps from larger candidate sets, so their "
                   "coverage varies with the sample; a larger n settles it." if sampled else
                   "with complete plans the box must block at least what the hull blocks: "
                   "check the masks."))
    return ""


def _monotone(points: list[Mapping]) -> bool:
    values = [p["coverage"] for p in points if p["coverage"] is not None]
    return all(b <= a + 1e-12 for a, b in zip(values, values[1:]))


def curve_findings(metrics: Mapping) -> list[dict]:
    """The paper's Figure 6 findings on the run's curves, one ``{"claim", "holds", "reason"}``
    per curve and part: coverage never increases with privacy gamma (nested labels), nor with
    the robustness threshold tau."""
    out = []
    n = metrics["campaign"]["n"]
    for series in metrics.get("figure6", {}).get("privacy_coverage", []):
        points = series["points"]
        holds = _monotone(points)
        values = ", ".join(f"{'n/a' if p['coverage'] is None else format(p['coverage'], '.3f')}"
                           f" at gamma {p['gamma']:.3f}" for p in points)
        values += " (gamma 0: the unmasked plan)"
        why = ("nested labels give nested candidate contacts, so a larger private zone can "
               "only take grasps away (paper IV-B)." if holds else
               f"the plans are samples of n = {n} grasps, and the paper's guarantee needs n "
               "above the number of candidates (a plan of a larger candidate set can miss "
               "grasps a smaller one has).")
        out.append({"claim": f"coverage never increases with privacy ({series['part']}, "
                             f"{series['method']} masks of nested labels)",
                    "holds": holds, "reason": f"alpha {values}. Why: {why}"})
    for series in metrics.get("figure6", {}).get("robustness_coverage", []):
        points = series["points"]
        holds = _monotone(points)
        inexact = [p["tau"] for p in points if not p.get("exact", True)]
        first, last = points[0], points[-1]
        if holds:
            why = "a higher tau keeps a subset of the grasps of the same candidate order."
        elif inexact:
            why = ("the plans at some tau were derived from too short a tau = 0 plan (inexact "
                   f"at tau {', '.join(f'{t:g}' for t in inexact)}).")
        else:
            why = (f"each plan is the first n = {n} candidates above its tau, and where more "
                   "than n pass, a higher tau reaches further down the candidate order: the "
                   "plans are nested only when n exceeds the candidates that pass.")
        out.append({"claim": f"coverage never increases with the robustness threshold "
                             f"({series['part']}, {series['method']})",
                    "holds": holds,
                    "reason": f"alpha {first['coverage']:.3f} at tau {first['tau']:g} down to "
                              f"{last['coverage']:.3f} at tau {last['tau']:g}. Why: {why}"})
    return out


# ----------------------------------------------------------------------------- Figure 7


def figure7_caption(metrics: Mapping, entry: Mapping) -> str:
    """The caption of one part's Figure 7 (``metrics["figures"]["figure7"]`` entry)."""
    part = entry["part"]
    method = entry.get("method")
    if method is None:
        return (f"Figure 7: {part}, original (left) and masked (right), private zone in blue, "
                "top grasps coloured by P_F")
    record = next((p["methods"].get(method) for p in metrics["per_part"] if p["name"] == part),
                  None) or {}
    alpha = record.get("coverage_top_pose")
    alpha = "n/a" if alpha is None else f"{alpha:.3f}"
    return (f"Figure 7, {part}, in its most probable stable pose. Left: the true part, the "
            f"private zone of the first label in blue, with the top {entry['grasps_original']} "
            f"grasps (by P_F) of the unmasked plan, planned on the true mesh. Right: the "
            f"{method} upload package, what the planner receives, its mask surface (the "
            f"{method} faces that replaced the private zone) in blue, with the top "
            f"{entry['grasps_masked']} grasps of the plan made on it; alpha = {alpha} is that "
            "plan's coverage of the executable set on the true part. Each grasp is a segment "
            "between its two contacts (the jaw width), coloured by P_F from red (0) to green "
            "(1).")


# ----------------------------------------------------------------------------- calibration


def _interval_text(s: Mapping, decimals: int = 2) -> str:
    def f(x):
        return "n/a" if x is None else f"{x:.{decimals}f}"
    return f"{f(s.get('value'))} [{f(s.get('lo'))}, {f(s.get('hi'))}]"


def _ceiling_text(s: Mapping) -> str:
    c = s.get("ceiling") or {}
    return _interval_text({"value": c.get("mean"), "lo": c.get("lo"), "hi": c.get("hi")})


def _auc_reading(name: str, s: Mapping) -> str | None:
    """One sentence on an AUC with its interval against its ceiling."""
    if s.get("value") is None:
        return None
    text = (f"P_F's {name} {_interval_text(s)} against a ceiling of {_ceiling_text(s)} (a "
            "perfect predictor, outcomes drawn Bernoulli(P_F) for the same grasps): ")
    lo, hi = s["lo"], s["hi"]
    ceiling = s.get("ceiling") or {}
    if lo is not None and hi is not None and lo <= 0.5 <= hi:
        text += "the interval holds 0.5, so on this set P_F does not rank lifting grasps " \
                "above failing ones better than chance"
    elif hi is not None and hi < 0.5:
        text += "below chance: the grasps P_F rates higher fail more often here"
    elif ceiling.get("lo") is not None and hi is not None and hi < ceiling["lo"]:
        text += "better than chance, but short of what a calibrated P_F would reach here"
    else:
        text += "better than chance and within reach of the ceiling"
    return text + "."


def calibration_reading(calibration: Mapping) -> list[str]:
    """Bullets on what the calibration set's statistics (metrics.json ``calibration.pooled``)
    show, each chosen and filled in by the numbers."""
    pooled = calibration.get("pooled")
    if not pooled or not pooled.get("trials"):
        return []
    out = []
    lift = pooled["lift_rate"]
    if lift["value"] is not None:
        text = f"The set lifted {_interval_text(lift)} of its {pooled['trials']} trials"
        if lift["value"] < 0.1 or lift["value"] > 0.9:
            text += (": near " + ("0" if lift["value"] < 0.1 else "1") + ", so few trials "
                     "differ and the statistics below can separate little; a different noise "
                     "scale gives a more informative set.")
        else:
            text += ": neither near 0 nor near 1, so the outcomes can separate grasps."
        out.append(text)
    for name, key in (("pooled AUC", "auc"), ("AUC within part", "auc_within_part")):
        sentence = _auc_reading(name, pooled[key])
        if sentence:
            out.append(sentence)
    a, w = pooled["auc"]["value"], pooled["auc_within_part"]["value"]
    if a is not None and w is not None and a - w > 0.05:
        out.append(f"The pooled AUC exceeds the within-part one by {a - w:.2f}: part of it "
                   "compares parts (their P_F levels and lift rates differ), not grasps.")
    rho = pooled["spearman"]
    if rho["value"] is not None:
        out.append(f"Spearman of P_F against each grasp's success rate {_interval_text(rho)} "
                   f"(ceiling {_ceiling_text(rho)}).")
    brier = pooled.get("brier_rates")
    if brier and brier["value"] is not None:
        out.append(f"Brier on the grasps' rates {_interval_text(brier, 3)} against "
                   f"{_ceiling_text(brier)} for a perfect predictor (lower is better): "
                   + ("P_F's probabilities are as close to the rates as noise allows."
                      if (brier["ceiling"]["hi"] is not None
                          and brier["value"] <= brier["ceiling"]["hi"]) else
                      "P_F's probabilities are further from the observed rates than sampling "
                      "noise explains."))
    causes = pooled["causes"]
    share = causes["not_modelled"]["share"]
    if share is not None:
        out.append(f"{causes['not_modelled']['count']} of the {causes['failures']} failures "
                   f"({100 * share:.0f} %) are approach collisions, which P_F does not model "
                   "(it scores the contacts, not the way in)"
                   + ("; they dilute its AUC, whatever the contacts' quality."
                      if share > 0.5 else "."))
    return out


def point_name(variable: str, value: float, settings: Mapping | None = None) -> str:
    """How the report names a sensitivity grid point or convergence variant; ``settings``:
    metrics.json ``sensitivity.baseline.settings`` (the grip force in N)."""
    if variable == "grip_force":
        newtons = (settings or {}).get("grip_force_n")
        return (f"grip force {value:g}x" + (f" ({value * newtons:.3g} N)" if newtons else ""))
    names = {"mu": "friction mu {:g}", "noise_scale": "noise {:g}x the plan's sigmas",
             "time_step": "time step {:g} s", "solver_iterations": "{:g} solver iterations",
             "coacd_threshold": "coacd threshold {:g}"}
    return names.get(variable, variable + " {:g}").format(value)


def sensitivity_reading(sensitivity: Mapping) -> list[str]:
    """Bullets on how the lift rate and P_F's AUC move over the grid (metrics.json
    ``sensitivity``), each from the numbers."""
    base, points = sensitivity["baseline"], sensitivity["points"]
    settings = base["settings"]
    out = []
    lifted = [(p["lift_rate"]["value"], p) for p in points if p["lift_rate"]["value"] is not None]
    if lifted and base["lift_rate"]["value"] is not None:
        low, high = min(lifted, key=lambda x: x[0]), max(lifted, key=lambda x: x[0])
        text = f"The lift rate is {_interval_text(base['lift_rate'])} at the campaign's settings"
        if len(lifted) == 1:
            text += f", {low[0]:.2f} at {point_name(low[1]['variable'], low[1]['value'], settings)}."
        else:
            text += (f" and ranges over the grid from {low[0]:.2f} "
                     f"({point_name(low[1]['variable'], low[1]['value'], settings)}) to "
                     f"{high[0]:.2f} "
                     f"({point_name(high[1]['variable'], high[1]['value'], settings)}).")
        out.append(text)
    for key, name in (("auc", "AUC"), ("auc_within_part", "AUC within part")):
        ranked = [p for p in points if p[key]["value"] is not None]
        if not ranked or base[key]["value"] is None:
            continue
        worst = max(ranked, key=lambda p: abs(p["delta"][key]))
        chance = [point_name(p["variable"], p["value"], settings) for p in ranked
                  if p[key]["lo"] is not None and p[key]["lo"] <= 0.5 <= p[key]["hi"]]
        text = (f"P_F's {name} is {_interval_text(base[key])} at the campaign's settings; "
                f"the largest move is {worst['delta'][key]:+.2f} "
                f"({point_name(worst['variable'], worst['value'], settings)}: "
                f"{_interval_text(worst[key])}, ceiling {_ceiling_text(worst[key])})")
        text += (f"; its interval holds 0.5 at {', '.join(chance)}." if chance else
                 "; no point's interval holds 0.5.")
        out.append(text)
    return out


def convergence_reading(convergence: Mapping) -> list[str]:
    """Bullets on the outcomes each convergence variant flips (metrics.json
    ``convergence``), each from the numbers."""
    out = []
    for v in convergence["variants"]:
        f = v["flips"]
        if not f["compared"]:
            continue
        name = point_name(v["variant"], v["value"])
        success = f["success"]
        share = {"value": success["share"], "lo": success["lo"], "hi": success["hi"]}
        text = (f"{name}: {success['count']} of {f['compared']} trials change success "
                f"({_interval_text(share)}), {f['outcome']['count']} change outcome")
        if f["transitions"]:
            t = f["transitions"][0]
            text += f" (most often {t['from']} to {t['to']}, {t['count']})"
        text += (": the verdicts do not depend on it." if success["count"] == 0 else
                 f"; the lift rate moves from {convergence['baseline']['lift_rate']['value']:.2f} "
                 f"to {v['lift_rate']['value']:.2f}.")
        out.append(text)
    return out
