"""``ppgp evaluate`` end to end on a small campaign of a built-in part (the demo: test_cli)."""

from __future__ import annotations

import csv
import json
import shutil

import numpy as np
import pytest

from sim.evaluation.calibration import bin_index
from sim.evaluation.comparators import PROBABILITIES
from sim.evaluation.evaluate import TAUS, UNMASKED
from tests.conftest import REPO
from tests.helpers import assert_user_error, run_cli

METHODS = ("delete", "bbox", "hull")


CAMPAIGN = REPO / "campaigns" / "ci.toml"
BASELINE = REPO / "campaigns" / "ci-baseline.json"


@pytest.fixture(scope="module")
def campaign(tmp_path_factory, ci_campaign_report, coacd_cache):
    """The CI campaign (campaigns/ci.toml, run once for the whole test run) copied and run
    again into the copy: the second run resumes, from trial logs put in reverse order (they are
    in completion order, which depends on the workers, so the report must not depend on it)."""
    folder = tmp_path_factory.mktemp("campaign")
    shutil.copytree(ci_campaign_report, folder / "report")  # modification times kept
    metrics_bytes = (folder / "report" / "metrics.json").read_bytes()
    executable = folder / "report" / "work" / "flange" / "executable.json"
    stamp = executable.stat().st_mtime_ns
    logs = sorted((folder / "report" / "work").glob("*/*.trials.jsonl"))
    for log in logs:
        lines = log.read_text().splitlines(keepends=True)
        log.write_text("".join(reversed(lines)))
    second = run_cli("evaluate", CAMPAIGN, "--workers", "2", "--cache", coacd_cache,
                     "-o", folder / "report")
    assert second.exit_code == 0, second.stderr
    return {"folder": folder, "report": folder / "report", "second": second,
            "first_stderr": (ci_campaign_report.parent / "stderr.txt").read_text(),
            "metrics": json.loads(metrics_bytes), "metrics_bytes": metrics_bytes,
            "rerun_bytes": (folder / "report" / "metrics.json").read_bytes(),
            "reversed_logs": len(logs),
            "executable_reused": executable.stat().st_mtime_ns == stamp}


def test_a_rerun_reuses_the_stages_and_gives_the_same_bytes(campaign):
    report = campaign["report"]
    assert campaign["executable_reused"]
    assert campaign["reversed_logs"] >= 2
    assert campaign["rerun_bytes"] == campaign["metrics_bytes"]
    for name in ("index.html", "summary.md", "table1.csv", "per_part.csv", "calibration.csv",
                 "calibration_grasps.csv",
                 "figure7_flange.png", "figure6_privacy.png", "figure6_robustness.png",
                 "calibration.png", "timings.json"):
        assert (report / name).is_file(), name
    assert "index.html" in campaign["first_stderr"]


def test_supersets_never_collide_with_the_true_part_and_coverage_is_a_fraction(campaign):
    m = campaign["metrics"]
    assert m["format"] == "ppgp.metrics/1"
    assert list(m["table1"]) == [UNMASKED, *METHODS]
    assert [p["name"] for p in m["per_part"]] == ["flange", "valve_body"]
    for part in m["per_part"]:
        for method in (UNMASKED, "bbox", "hull"):
            row = part["methods"][method]
            assert row["grasps"] > 0
            assert row["collision_true"] == 0
        for method, row in part["methods"].items():
            assert 0.0 <= row["coverage_top_pose"] <= 1.0
            assert row["trials"] == min(5, row["grasps"])
            assert sum(row["outcomes"].values()) == row["trials"]
            assert [p["pose_id"] for p in row["coverage_poses"]][0] == part["top_pose"]
        assert part["methods"][UNMASKED]["similarity"] is None
        assert all(0.0 < part["methods"][x]["similarity"] <= 1.0 for x in METHODS)
        assert 0.0 <= part["executable_sample_stability"] <= 1.0
    for method in (UNMASKED, "bbox", "hull"):
        assert m["table1"][method]["pct_collision_true"] == 0.0
    check = m["executable_sample_check"]
    assert check["sample"] == 2000
    for method, row in m["table1"].items():
        assert check["mean_coverage"][method] == pytest.approx(row["mean_coverage"])
    assert check["max_abs_difference"] == max(p["executable_sample_stability"]
                                              for p in m["per_part"])
    trials = sum(row["trials"] for part in m["per_part"] for row in part["methods"].values())
    assert m["calibration"]["top_k"]["trials"] == trials


def _calibration_rows(work, part: str, method: str) -> list[dict]:
    path = work / part / f"{method}.calibration.trials.jsonl"
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def _bins(p_f) -> list[int]:
    return sorted(bin_index(np.array(p_f, dtype=float), np.arange(6) / 5).tolist())


def test_the_calibration_set_covers_every_p_f_bin_under_noise(campaign):
    m, work = campaign["metrics"], campaign["report"] / "work"
    s = m["calibration"]["set"]
    assert (s["per_bin"], s["bins"], s["repeats"], s["noise"]) == (1, 5, 2, "plan")
    total = 0
    for part in m["per_part"]:
        for method in (UNMASKED, *METHODS):
            plan = json.loads((work / part["name"] / f"tau0.{method}.grasps.json").read_text())
            pose = next(p for p in plan["poses"] if p["pose_id"] == part["top_pose"])
            bins_planned = set(_bins([g["p_f"] for g in pose["grasps"]]))
            rows = [r for r in _calibration_rows(work, part["name"], method)
                    if r["pose_id"] == part["top_pose"]]
            grasps = {r["grasp_id"]: r["p_f"] for r in rows}
            # one grasp from every bin that has grasps, two perturbed trials each
            assert _bins(list(grasps.values())) == sorted(bins_planned)
            assert len(rows) == 2 * len(grasps)
            assert all(r["tug_k"] == 2.0 and r["noise"]["gripper_translation_sigma"] > 0
                       for r in rows)
            assert all(any(r["gripper_dx"]) and r["mu"] != 0.5 for r in rows)
            report = m["calibration"]["methods"][method]
            total += len(rows)
    pooled = m["calibration"]["pooled"]
    assert pooled["trials"] == total == sum(r["trials"] for r in m["calibration"]["methods"]
                                            .values())
    lift = pooled["lift_rate"]
    assert lift["lo"] <= lift["value"] == pooled["successes"] / pooled["trials"] <= lift["hi"]
    for key in ("auc", "auc_within_part", "spearman", "brier_trials", "brier_rates"):
        assert set(pooled[key]) == {"value", "lo", "hi", "ceiling"}
    assert [p["part"] for p in pooled["per_part"]] == ["flange", "valve_body"]
    causes = pooled["causes"]
    assert causes["failures"] == pooled["trials"] - pooled["successes"] - pooled["sim_errors"]
    assert sum(c["count"] for c in causes["outcomes"].values()) == causes["failures"]
    assert report["causes"]["not_modelled"]["outcomes"] == ["approach_collision_part",
                                                            "approach_collision_table"]
    text = (campaign["report"] / "summary.md").read_text()
    assert f"P_F's pooled AUC {pooled['auc']['value']:.2f}" in text
    with open(campaign["report"] / "calibration_grasps.csv") as handle:
        rates = list(csv.DictReader(handle))
    assert len(rates) == pooled["grasps"]
    assert sum(int(r["trials"]) for r in rates) == pooled["trials"] - pooled["sim_errors"]
    # the comparators: the same trials, P_F's statistics those above (the same resamples)
    comparators = m["calibration"]["comparators"]["pooled"]
    assert comparators["trials"] == pooled["trials"] - pooled["sim_errors"]
    for key in ("auc", "auc_within_part", "spearman"):
        assert comparators["scores"]["p_f"][key] == pooled[key]
    for name, score in comparators["scores"].items():
        assert ("ceiling" in score["auc"]) == (name in PROBABILITIES)
    assert all(float(r["p_s_exec"]) <= float(r["p_f_exec"]) for r in rates)
    assert all(0 <= float(r["p_s"]) <= 1 and float(r["force_closure"]) in (0.0, 1.0)
               and float(r["epsilon"]) >= 0 for r in rates)
    assert "## Comparators" in text and (campaign["report"] / "comparators.csv").is_file()
    # P_S's verdict on every trial, at its own drawn noise, against how it ended
    groups = [comparators, *m["calibration"]["comparators"]["methods"].values()]
    for group in groups:
        v = group["verdicts"]
        assert v["trials"] == group["trials"]
        assert sum(sum(c.values()) for c in v["counts"].values()) == v["trials"]
        assert sum(c["lifted"] for c in v["counts"].values()) == group["successes"]
        assert v["agreement"]["lo"] <= v["agreement"]["value"] == v["agreed"] / v["trials"]
    assert sum(g["verdicts"]["agreed"] for g in groups[1:]) == comparators["verdicts"]["agreed"]
    assert f"the model agrees on {comparators['verdicts']['agreed']} of" in text
    # the verdicts follow the physics trial by trial (with the nominal grasps instead of the
    # executed ones, every verdict would be a success: all planned grasps are free): most
    # trials it calls successes lift, most it sees hit the part itself collide in the approach
    counts = comparators["verdicts"]["counts"]
    said_success, said_hit = sum(counts["success"].values()), sum(counts["collision_part"].values())
    assert said_success >= 5 and counts["success"]["lifted"] >= 0.75 * said_success, counts
    assert said_hit >= 5 and counts["collision_part"]["approach_collision_part"] >= 0.75 * said_hit


def test_figure6_series_follow_the_nested_labels_and_tau(campaign):
    m = campaign["metrics"]
    (privacy,) = m["figure6"]["privacy_coverage"]
    gammas = [p["gamma"] for p in privacy["points"]]
    assert gammas[0] == 0.0 and gammas == sorted(gammas) and len(gammas) == 3
    flange = m["per_part"][0]["methods"]
    assert privacy["points"][0]["coverage"] == flange[UNMASKED]["coverage_top_pose"]
    assert privacy["points"][1]["coverage"] == flange["hull"]["coverage_top_pose"]
    (robust,) = m["figure6"]["robustness_coverage"]
    assert [p["tau"] for p in robust["points"]] == list(TAUS)
    # the flange's top pose has fewer executable grasps than n, so every plan walked all
    # candidates: the plans are nested in tau and coverage can only fall
    assert all(p["exact"] for p in robust["points"])
    coverage = [p["coverage"] for p in robust["points"]]
    assert all(a >= b for a, b in zip(coverage, coverage[1:]))
    assert coverage[-1] == 0.0  # P_F > 1 is impossible: no grasp, no coverage


def test_the_ci_campaign_meets_its_committed_baseline(campaign):
    metrics = campaign["report"] / "metrics.json"
    # 5 trials per method: a tolerance of 0.2 lets one trial in five flip (a machine whose
    # floating point differs in the last bits); coverage is held as tightly
    result = run_cli("regress", metrics, "--baseline", BASELINE, "--tolerance", "0.2")
    assert result.exit_code == 0, result.stdout
    baseline = json.loads(BASELINE.read_text())
    assert baseline["campaign"] == campaign["metrics"]["campaign"]
    worse = json.loads(metrics.read_text())
    worse["per_part"][0]["methods"]["hull"]["lift_success"] = -1.0
    path = campaign["folder"] / "worse.json"
    path.write_text(json.dumps(worse))
    result = run_cli("regress", path, "--baseline", metrics)
    assert result.exit_code == 1 and "flange" in result.stdout and "hull" in result.stdout


def test_the_one_part_form_runs_and_refuses_labels_of_another_part(tmp_path, coacd_cache):
    labels = tmp_path / "bolt_circle.labels.json"
    made = run_cli("label", "builtin:flange", "--feature", "bolt_circle", "-o", labels)
    assert made.exit_code == 0, made.stderr
    result = run_cli("evaluate", "--part", "builtin:flange", "--units", "m", "--labels", labels,
                     "--n", "20", "--sim-grasps", "1", "--calibration-per-bin", "0",
                     "--cache", coacd_cache,
                     "-o", tmp_path / "one")
    assert result.exit_code == 0, result.stderr
    m = json.loads((tmp_path / "one" / "metrics.json").read_text())
    assert m["campaign"]["n"] == 20 and m["campaign"]["sim_grasps"] == 1
    (part,) = m["per_part"]
    assert part["name"] == "flange" and part["file"] == "builtin:flange"
    assert all(0 < row["grasps"] <= 20 and row["trials"] == 1 for row in part["methods"].values())
    assert m["figure6"] == {"privacy_coverage": [], "robustness_coverage": []}  # one label
    assert m["calibration"]["pooled"] is None and m["calibration"]["set"]["per_bin"] == 0
    assert not (tmp_path / "one" / "calibration_grasps.csv").exists()
    assert not (tmp_path / "one" / "figure6_privacy.png").exists()
    assert_user_error(run_cli("evaluate", "--part", "builtin:valve_body", "--labels", labels,
                              "-o", tmp_path / "two"), "another part")
