"""``ppgp evaluate --sensitivity --convergence`` on a tiny campaign of a built-in part (real
physics): grid points change what they claim and nothing else, flips are counted trial by
trial, and a rerun resumes to the same bytes."""

from __future__ import annotations

import json
import math

import pytest

from planner.errors import PpgpError
from sim.evaluation.sensitivity import flips, variant_changes
from sim.simulate import simulate
from sim.trial import TrialSettings
from tests.helpers import assert_user_error, run_cli

TINY = """\
name = "tiny"
[defaults]
methods = ["hull"]
n = 20
sim_grasps = 1
executable_sample = 100
noise_scale = 0.25
repeats = 1
calibration_per_bin = 1
calibration_bins = 3
[sensitivity]
grip_force = [0.01]
mu = [0.8]
noise_scale = [0.0]
[convergence]
solver_iterations = 50
time_step = 0.002
[[part]]
name = "valve_body"
file = "builtin:valve_body"
features = [["flow_port"]]
"""
METHODS = ("unmasked", "hull")
SKIP = {"wall_time", "settings", "grip_force"}
"""Row keys a study may change without changing the trial (timing, and what it records)."""


def _rows(path) -> dict:
    rows = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
    return {(r["pose_id"], r["grasp_id"], r["repeat"]): r for r in rows}


@pytest.fixture(scope="module")
def tiny(tmp_path_factory, coacd_cache):
    folder = tmp_path_factory.mktemp("sensitivity")
    (folder / "tiny.toml").write_text(TINY)
    command = ("evaluate", folder / "tiny.toml", "--sensitivity", "--convergence", "--cache",
               coacd_cache, "-o", folder / "report")
    first = run_cli(*command)
    assert first.exit_code == 0, first.stderr
    work = folder / "report" / "work" / "valve_body"
    metrics_bytes = (folder / "report" / "metrics.json").read_bytes()
    regenerated = work / "sensitivity" / "hull.mu-0.8.trials.jsonl"
    before = _rows(regenerated)
    regenerated.unlink()  # rerun from nothing: the same rows
    torn = work / "convergence" / "unmasked.time_step-0.002.trials.jsonl"
    torn_before = _rows(torn)
    lines = torn.read_text().splitlines(keepends=True)
    torn.write_text("".join(lines[:-1]) + lines[-1][:20])  # a write cut short: resumed
    second = run_cli(*command)
    assert second.exit_code == 0, second.stderr
    return {"first": first, "second": second, "work": work, "metrics_bytes": metrics_bytes,
            "metrics": json.loads(metrics_bytes), "before": before, "regenerated": regenerated,
            "rerun_bytes": (folder / "report" / "metrics.json").read_bytes(),
            "torn": (torn_before, _rows(torn)),
            "report": folder / "report"}


def _study(work, kind: str, name: str) -> dict:
    """Every method's rows of one study, by (method, pose, grasp, repeat)."""
    return {(m, *key): r for m in METHODS
            for key, r in _rows(work / kind / f"{m}.{name}.trials.jsonl").items()}


def _baseline(work) -> dict:
    return {(m, *key): r for m in METHODS
            for key, r in _rows(work / f"{m}.calibration.trials.jsonl").items()}


def test_grid_points_change_what_they_claim_on_the_same_trials(tiny):
    work, base = tiny["work"], _baseline(tiny["work"])
    assert sum(r["outcome"] == "success" for r in base.values()) >= 1
    weak = _study(work, "sensitivity", "grip_force-0.01")
    assert weak.keys() == base.keys()
    # 0.7 N per finger holds nothing that 70 N held; the drive mass stays the gripper's
    assert not any(r["outcome"] == "success" for r in weak.values())
    assert all(r["grip_force"] == pytest.approx(0.7) and r["settings"] == {"flight_speed": 0.05}
               for r in weak.values())
    slippery = _study(work, "sensitivity", "mu-0.8")
    nominal = _study(work, "sensitivity", "noise_scale-0")
    for key, r in base.items():
        assert r["seed"] == weak[key]["seed"] == slippery[key]["seed"] == nominal[key]["seed"]
        # the same draw: friction shifted by 0.3, the gripper's offset the same
        assert slippery[key]["noise"]["mu"] == 0.8
        assert slippery[key]["mu"] - r["mu"] == pytest.approx(0.3)
        assert slippery[key]["gripper_dx"] == r["gripper_dx"] and any(r["gripper_dx"])
        assert nominal[key]["gripper_dx"] == [0.0, 0.0, 0.0] and nominal[key]["mu"] == 0.5
        assert "grip_force" not in r and "settings" not in r
    s = tiny["metrics"]["sensitivity"]
    assert s["baseline"]["settings"] == {"grip_force": 1.0, "grip_force_n": 70.0, "mu": 0.5,
                                         "noise_scale": 0.25}
    assert [(p["variable"], p["value"]) for p in s["points"]] == [
        ("grip_force", 0.01), ("mu", 0.8), ("noise_scale", 0.0)]
    assert s["baseline"]["lift_rate"] == tiny["metrics"]["calibration"]["pooled"]["lift_rate"]
    assert s["baseline"]["auc"] == tiny["metrics"]["calibration"]["pooled"]["auc"]
    for point, rows in zip(s["points"], (weak, slippery, nominal)):
        lifted = sum(r["outcome"] == "success" for r in rows.values())
        assert point["trials"] == len(rows) and point["successes"] == lifted
        assert point["delta"]["lift_rate"] == pytest.approx(
            lifted / len(rows) - s["baseline"]["lift_rate"]["value"])
        assert set(point["methods"]) == set(METHODS)
        # the comparators score the same grasps against the point's own trials
        scored = point["comparators"]["pooled"]
        assert scored["trials"] == len(rows) - point["sim_errors"]
        assert scored["successes"] == lifted
        assert scored["scores"]["p_f"]["auc"] == point["auc"]
    assert s["points"][0]["auc"]["value"] is None  # one class only: undefined, not 0.5


def test_convergence_counts_the_flips_of_each_trial(tiny):
    work, base = tiny["work"], _baseline(tiny["work"])
    c = tiny["metrics"]["convergence"]
    same, finer = c["variants"]
    # 50 iterations is the harness's own: the same trials, to the bit
    assert (same["variant"], same["value"]) == ("solver_iterations", 50)
    again = _study(work, "convergence", "solver_iterations-50")
    for key, r in base.items():
        assert {k: v for k, v in again[key].items() if k not in SKIP} == \
               {k: v for k, v in r.items() if k not in SKIP}
    assert same["flips"]["success"]["count"] == same["flips"]["outcome"]["count"] == 0
    assert same["flips"]["compared"] == len(base)
    # 2 ms steps: counted in steps, the settings last as long in seconds
    assert (finer["variant"], finer["value"]) == ("time_step", 0.002)
    rows = _study(work, "convergence", "time_step-0.002")
    assert all(r["settings"] == {"check_every": 25, "flight_speed": 2.4, "stall_steps": 7,
                                 "time_step": 0.002} for r in rows.values())
    compared = [k for k in base if "sim_error" not in (base[k]["outcome"], rows[k]["outcome"])]
    success = sum((base[k]["outcome"] == "success") != (rows[k]["outcome"] == "success")
                  for k in compared)
    outcome = sum(base[k]["outcome"] != rows[k]["outcome"] for k in compared)
    assert finer["flips"]["compared"] == len(compared)
    assert (finer["flips"]["success"]["count"], finer["flips"]["outcome"]["count"]) == (
        success, outcome)
    assert sum(t["count"] for t in finer["flips"]["transitions"]) == outcome
    assert all(rows[k]["gripper_dx"] == base[k]["gripper_dx"] for k in base)


def test_a_rerun_resumes_every_study_log_to_the_same_bytes(tiny):
    assert tiny["rerun_bytes"] == tiny["metrics_bytes"]
    after = _rows(tiny["regenerated"])
    assert after.keys() == tiny["before"].keys()
    for key, row in after.items():
        assert {k: v for k, v in row.items() if k != "wall_time"} == \
               {k: v for k, v in tiny["before"][key].items() if k != "wall_time"}
    torn_before, torn_after = tiny["torn"]
    assert torn_after.keys() == torn_before.keys()  # the torn trial ran again, once
    report = tiny["report"]
    for name in ("sensitivity.csv", "convergence.csv"):
        assert (report / name).is_file()
    executions = {line.split(",")[0] for line in
                  (report / "comparators.csv").read_text().splitlines()[1:]}
    assert executions == {"campaign", "grip_force=0.01", "mu=0.8", "noise_scale=0"}
    summary = (report / "summary.md").read_text()
    assert "## Sensitivity" in summary and "## Convergence" in summary
    assert "grip force 0.01x (0.7 N)" in summary
    assert "The same grasps against the trials at friction mu 0.8" in summary
    assert "0 of" in tiny["first"].stderr  # the command's own summary line of a variant


def test_a_time_step_variant_keeps_every_duration_in_seconds():
    base = TrialSettings()
    for dt in (0.001, 0.002, 1.0 / 480.0):
        s = TrialSettings(**variant_changes("time_step", dt)["settings_changes"])
        for count in ("check_every", "stall_steps"):
            seconds = getattr(base, count) * base.time_step
            assert seconds <= getattr(s, count) * s.time_step < seconds + s.time_step
        # the drive mass max_grip_force * time_step / flight_speed is the harness's
        assert s.time_step / s.flight_speed == pytest.approx(base.time_step / base.flight_speed)
        assert s.steps(s.hold_time) * s.time_step == pytest.approx(base.hold_time)


def _row(part, method, grasp, outcome, repeat=0):
    return {"part": part, "method": method, "pose_id": 0, "grasp_id": grasp,
            "repeat": repeat, "outcome": outcome}


def test_flips_match_trials_and_leave_out_errors_and_unmatched():
    base = [_row("a", "hull", 0, "success"), _row("a", "hull", 1, "success"),
            _row("a", "hull", 2, "dropped_in_tug"), _row("b", "bbox", 0, "missed"),
            _row("b", "bbox", 1, "success"), _row("b", "bbox", 2, "success", repeat=1)]
    variant = [_row("a", "hull", 0, "success"), _row("a", "hull", 1, "dropped_in_lift"),
               _row("a", "hull", 2, "dropped_in_lift"), _row("b", "bbox", 0, "slipped"),
               _row("b", "bbox", 1, "sim_error"), _row("b", "bbox", 3, "success")]
    f = flips(base, variant)
    assert f["compared"] == 4 and f["sim_errors"] == 1 and f["unmatched"] == 2
    assert (f["success"]["count"], f["outcome"]["count"]) == (1, 3)
    assert f["success"]["share"] == 0.25 and f["success"]["lo"] < 0.25 < f["success"]["hi"]
    assert f["transitions"] == [
        {"from": "dropped_in_tug", "to": "dropped_in_lift", "count": 1},
        {"from": "missed", "to": "slipped", "count": 1},
        {"from": "success", "to": "dropped_in_lift", "count": 1}]
    assert f["per_part"]["a"]["success"]["count"] == 1
    assert f["per_part"]["b"]["outcome"]["count"] == 1
    assert flips(base, base)["outcome"]["count"] == 0


@pytest.mark.parametrize("changes, fragment", [
    ({"settings_changes": {"warp": 1}}, "trial setting 'warp' cannot be changed"),
    ({"settings_changes": {"tug_k": 1.0}}, "trial setting 'tug_k' cannot be changed"),
    ({"settings_changes": {"time_step": -0.001}}, "time_step"),
    ({"settings_changes": {"solver_iterations": "many"}}, "solver_iterations"),
    ({"grip_force": 0.0}, "--grip-force 0.0"),
    ({"grip_force": math.inf}, "--grip-force"),
    ({"mu": -0.1}, "--mu -0.1"),
])
def test_simulate_refuses_bad_changes_before_writing_a_log(tiny, tmp_path, changes, fragment):
    from planner.owner.part import load_part

    log = tmp_path / "t.jsonl"
    with pytest.raises(PpgpError) as error:
        simulate(load_part("builtin:valve_body"), tiny["work"] / "tau0.hull.grasps.json", log,
                 **changes)
    assert fragment.lower() in str(error.value).lower() and "\n" not in str(error.value)
    assert not log.exists()


def test_a_study_without_a_calibration_set_is_one_line(tmp_path):
    path = tmp_path / "c.toml"
    path.write_text(TINY.replace("calibration_per_bin = 1", "calibration_per_bin = 0"))
    assert_user_error(run_cli("evaluate", path, "--convergence", "-o", tmp_path / "r"),
                      "--convergence reruns the calibration set")
    assert not (tmp_path / "r").exists()
