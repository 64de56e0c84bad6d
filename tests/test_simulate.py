"""``ppgp simulate``: the runner, the trial log and its resume rule, the true-part collision flag.

Most tests run the runner with a fake physics (:data:`FAKE`): a deterministic function of its
inputs that sleeps a little and, when told through ``PPGP_TEST_CRASH_AFTER``, kills its own
process with SIGKILL after that many trials. The end-to-end test at the bottom uses the real
PyBullet trial (sim.trial) when it exists.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import trimesh

from grippers import load_gripper
from planner.jsonio import write_json_atomic
from planner.owner.masking import mask_part
from planner.owner.part import load_part
from planner.owner.stable_poses import compute_stable_poses
from planner.owner.upload import build_package
from planner.service.collision import CollisionChecker
from planner.service.plan import PlanParams, plan_grasps
from sim.body import DEFAULT_THRESHOLD
from sim.simulate import (
    OUTCOMES,
    Physics,
    grasp_rates,
    read_grasps,
    select_tasks,
    trial_seed,
)
from sim.trial_log import FORMAT, read_rows, trial_key
from sim.true_collision import TrueCollision
from tests.conftest import REPO
from tests.helpers import assert_user_error, run_cli

PART = "builtin:connector"
REQUIRED = ("format", "part", "part_sha256", "grasps_sha256", "pose_id", "grasp_id", "repeat",
            "p_f", "noise", "repeats", "tug_k",
            "method", "outcome", "collides_true_part", "seed", "lift_height", "final_opening",
            "contacts_end", "unstable", "settle_moved", "settle_turned", "wall_time",
            "penetration_pregrasp")
CRASH_ENV = "PPGP_TEST_CRASH_AFTER"
SLEEP_ENV = "PPGP_TEST_SLEEP"


# --------------------------------------------------------------------------- fake physics


@dataclass(frozen=True)
class FakeBody:
    urdf_path: str
    part_sha256: str
    mass: float
    pieces: int


@dataclass(frozen=True)
class FakeSettings:
    shake: bool = False
    approach_distance: float = 0.1
    clearance: float = 0.01
    tug_k: float = 2.0
    mu: float = 0.5
    gripper_translation_sigma: float = 0.0
    gripper_rotation_sigma: float = 0.0
    object_translation_sigma: float = 0.0
    object_rotation_sigma: float = 0.0
    mu_sigma: float = 0.0


def fake_prepare_part_body(part, cache_dir=None, density=1200.0, threshold=0.05, seed=0):
    return FakeBody("/nonexistent/part.urdf", part.sha256, density * part.volume, 1)


_CALLS = [0]


def fake_settle_pose(body, T_table_part, settings):
    """The pose lowered by a body-dependent amount (a deterministic function of its inputs)."""
    T = np.array(T_table_part, dtype=float)
    T[2, 3] -= 1e-9 * (int(body.part_sha256[:4], 16) % 1000)
    return {"T_table_part": T.tolist(), "moved": 0.0, "turned": 0.0, "rested": True,
            "unstable": False, "steps": 1}


def fake_run_trial(body, gripper, pose_id, T_table_part, grasp, settings, seed, settled):
    """A deterministic function of every input; sleeps; can crash its process on request."""
    assert settled == fake_settle_pose(body, T_table_part, settings)
    crash_after = os.environ.get(CRASH_ENV)
    if crash_after is not None and _CALLS[0] >= int(crash_after):
        os.kill(os.getpid(), signal.SIGKILL)
    _CALLS[0] += 1
    start = time.perf_counter()
    time.sleep(float(os.environ.get(SLEEP_ENV, "0.005")))
    T = np.asarray(T_table_part, dtype=float)
    mix = [seed, pose_id, int(settings.shake), int(body.part_sha256[:8], 16),
           int(1e6 * settings.approach_distance), int(1e6 * settings.clearance),
           int(1e6 * grasp["width"]), int(1e3 * gripper["max_opening"]),
           int(1e6 * abs(T[2, 3])), int(1e6 * body.mass)]
    rng = np.random.default_rng(mix)
    outcome = OUTCOMES[int(rng.integers(len(OUTCOMES)))]
    return {
        "outcome": outcome,
        "lift_height": float(rng.uniform(0.0, 0.1)) if outcome == "success" else 0.0,
        "final_opening": float(grasp["width"] * rng.uniform(0.5, 1.0)),
        "contacts_end": int(rng.integers(0, 5)),
        "unstable": outcome == "unstable_pose",
        "settle_moved": float(rng.uniform(0, 1e-3)),
        "settle_turned": float(rng.uniform(0, 1e-2)),
        "wall_time": time.perf_counter() - start,
        "penetration_pregrasp": float(rng.uniform(0, 1e-4)),
        "settings_seen": [settings.tug_k, settings.mu, settings.gripper_translation_sigma,
                          settings.gripper_rotation_sigma, settings.object_translation_sigma,
                          settings.object_rotation_sigma, settings.mu_sigma],
    }


FAKE = Physics(fake_prepare_part_body, FakeSettings, fake_settle_pose, fake_run_trial)

# the CLI in a subprocess, with the fake physics
FAKE_CLI = ("import sys, sim.simulate, tests.test_simulate as t; "
            "sim.simulate.default_physics = lambda: t.FAKE; "
            "from ppgp.cli import main; main(sys.argv[1:], prog_name='ppgp')")


@pytest.fixture
def fake(monkeypatch):
    monkeypatch.setattr("sim.simulate.default_physics", lambda: FAKE)
    monkeypatch.delenv(CRASH_ENV, raising=False)


def _plan(spec: str, n: int, path: Path) -> Path:
    """grasps.json planned on the unmasked package of ``spec`` (planner and truth agree)."""
    part = load_part(spec)
    masked = mask_part(part, np.zeros(len(part.mesh.faces), dtype=bool), "hull")
    poses = compute_stable_poses(part.mesh, center_mass=[0.0, 0.0, 0.0])
    document = plan_grasps(build_package(part, masked, poses), load_gripper("franka_hand"),
                           PlanParams(n=n, min_prob=0.02))
    write_json_atomic(path, document)
    return path


@pytest.fixture(scope="module")
def grasps_file(tmp_path_factory):
    return _plan(PART, 4, tmp_path_factory.mktemp("plan") / "grasps.json")


def _simulate(grasps, out, *extra):
    return run_cli("simulate", PART, "--grasps", grasps, "-o", out, *extra)


def _subprocess(grasps, out, *extra, env=None, wait=True):
    args = [sys.executable, "-c", FAKE_CLI, "simulate", PART, "--grasps", str(grasps),
            "-o", str(out), *extra]
    full_env = {**os.environ, **(env or {})}
    if wait:
        return subprocess.run(args, cwd=REPO, env=full_env, capture_output=True, text=True,
                              timeout=120)
    return subprocess.Popen(args, cwd=REPO, env=full_env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)


def _children(pid: int) -> list[int]:
    """Process ids whose parent is ``pid`` (Linux /proc; empty elsewhere)."""
    out = []
    for entry in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = entry.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            out.append(int(entry.parent.name))
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def _keyed(rows):
    """Rows by (pose_id, grasp_id, repeat), wall_time left out; asserts no key appears twice."""
    out = {}
    for row in rows:
        key = trial_key(row)
        assert key not in out, f"trial {key} recorded twice"
        out[key] = {k: v for k, v in row.items() if k != "wall_time"}
    return out


@pytest.fixture(scope="module")
def reference(grasps_file, tmp_path_factory):
    """An uninterrupted run in this process with one worker (the fake physics)."""
    out = tmp_path_factory.mktemp("ref") / "trials.jsonl"
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr("sim.simulate.default_physics", lambda: FAKE)
        mp.delenv(CRASH_ENV, raising=False)
        result = _simulate(grasps_file, out)
    assert result.exit_code == 0, result.stderr
    return _keyed(read_rows(out))


def _all_tasks(grasps_file):
    return {t.key for t in select_tasks(read_grasps(grasps_file))}


# ---------------------------------------------------------------------------------- rows


def test_rows_carry_the_required_keys(grasps_file, reference):
    part = load_part(PART)
    raw = Path(grasps_file).read_bytes()
    document = json.loads(raw)
    assert set(reference) == _all_tasks(grasps_file) and len(reference) == 6 * 4
    p_f = {(p["pose_id"], g["id"]): g["p_f"] for p in document["poses"] for g in p["grasps"]}
    for (pose_id, grasp_id, repeat), row in reference.items():
        assert repeat == 0 and row["repeats"] == 1 and row["tug_k"] == 2.0
        assert set(REQUIRED) - {"wall_time"} <= set(row)
        assert row["format"] == FORMAT and row["part"] == "connector"
        assert row["part_sha256"] == part.sha256
        assert row["grasps_sha256"] == hashlib.sha256(raw).hexdigest()
        assert row["method"] == "hull" and row["outcome"] in OUTCOMES
        assert row["p_f"] == p_f[pose_id, grasp_id]
        assert row["seed"] == trial_seed(0, pose_id, grasp_id)
        assert row["collides_true_part"] is False  # unmasked: planner and truth agree
        assert (row["run_seed"], row["shake"], row["density"]) == (0, False, 1200.0)
        assert row["coacd_threshold"] == DEFAULT_THRESHOLD


def test_summary_per_pose(grasps_file, fake, tmp_path):
    result = _simulate(grasps_file, tmp_path / "t.jsonl", "--max-grasps", "2")
    assert result.exit_code == 0, result.stderr
    lines = [line for line in result.stderr.splitlines() if line.startswith("ppgp: pose ")]
    assert len(lines) == 6 and all("2 trials" in line and "lifted" in line for line in lines)


def test_same_seed_same_rows_with_one_or_two_workers_and_in_another_process(
        grasps_file, reference, fake, tmp_path):
    two = tmp_path / "two.jsonl"
    assert _simulate(grasps_file, two, "--workers", "2").exit_code == 0
    assert _keyed(read_rows(two)) == reference
    other = tmp_path / "other.jsonl"
    done = _subprocess(grasps_file, other)
    assert done.returncode == 0, done.stderr
    assert _keyed(read_rows(other)) == reference
    reseeded = tmp_path / "seed1.jsonl"
    assert _simulate(grasps_file, reseeded, "--seed", "1").exit_code == 0
    assert _keyed(read_rows(reseeded)) != reference


def test_max_grasps_takes_the_top_grasps_of_each_pose(grasps_file, reference, fake, tmp_path):
    out = tmp_path / "t.jsonl"
    assert _simulate(grasps_file, out, "--max-grasps", "2").exit_code == 0
    rows = _keyed(read_rows(out))
    assert set(rows) == {k for k in reference if k[1] < 2}
    assert all(rows[k] == reference[k] for k in rows)
    # raising K on the same log resumes: only the new grasps run
    result = _simulate(grasps_file, out, "--max-grasps", "3")
    assert result.exit_code == 0 and "12 of 18 trials already recorded" in result.stderr
    assert set(_keyed(read_rows(out))) == {k for k in reference if k[1] < 3}


# ------------------------------------------------------------------------------- resume


def test_resume_after_sigkill_loses_and_duplicates_nothing(grasps_file, reference, tmp_path):
    out = tmp_path / "trials.jsonl"
    # killed from inside, right after 5 rows were written (one worker, in process)
    killed = _subprocess(grasps_file, out, env={CRASH_ENV: "5"})
    assert killed.returncode == -signal.SIGKILL
    assert len(read_rows(out)) == 5
    # killed from outside while two workers run (SIGKILL to the main process)
    proc = _subprocess(grasps_file, out, "--workers", "2", env={SLEEP_ENV: "0.05"}, wait=False)
    deadline = time.monotonic() + 60
    while len(read_rows(out)) < 9 and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.01)
    workers = _children(proc.pid)
    assert len(workers) >= 2 or not Path("/proc").exists()
    proc.kill()
    proc.wait(timeout=30)
    assert proc.returncode == -signal.SIGKILL
    deadline = time.monotonic() + 10  # the orphaned workers notice and exit
    while any(_alive(w) for w in workers) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not any(_alive(w) for w in workers), workers
    assert 9 <= len(read_rows(out)) < len(reference)
    _keyed(read_rows(out))  # nothing twice so far
    done = _subprocess(grasps_file, out, "--workers", "2")
    assert done.returncode == 0, done.stderr
    assert "already recorded" in done.stderr
    assert _keyed(read_rows(out)) == reference


def test_a_worker_that_dies_stops_the_run_and_keeps_the_rows(grasps_file, reference, tmp_path):
    out = tmp_path / "trials.jsonl"
    crashed = _subprocess(grasps_file, out, "--workers", "2", env={CRASH_ENV: "3"})
    lines = [line for line in crashed.stderr.splitlines() if line.strip()]
    assert crashed.returncode == 1 and len(lines) == 1, crashed.stderr
    assert "worker process died" in lines[0] and "rerun the same command" in lines[0]
    kept = _keyed(read_rows(out))
    assert 0 < len(kept) < len(reference) and all(kept[k] == reference[k] for k in kept)
    done = _subprocess(grasps_file, out, "--workers", "2")
    assert done.returncode == 0, done.stderr
    assert _keyed(read_rows(out)) == reference


@pytest.mark.parametrize("damage", ["no newline", "invalid json"])
def test_a_torn_last_line_is_dropped_and_rerun(grasps_file, reference, fake, tmp_path, damage):
    out = tmp_path / "trials.jsonl"
    assert _simulate(grasps_file, out).exit_code == 0
    data = out.read_bytes()
    last = data.rstrip(b"\n").rfind(b"\n") + 1
    torn = data[:-15] if damage == "no newline" else data[:last] + b'{"format": "ppgp.tr\n'
    out.write_bytes(torn)
    result = _simulate(grasps_file, out)
    assert result.exit_code == 0, result.stderr
    assert "dropped a torn last line" in result.stderr
    assert "23 of 24 trials already recorded" in result.stderr
    assert out.read_bytes().endswith(b"\n")
    assert _keyed(read_rows(out)) == reference


def test_a_log_of_another_run_is_refused(grasps_file, fake, tmp_path):
    out = tmp_path / "trials.jsonl"
    assert _simulate(grasps_file, out, "--max-grasps", "1").exit_code == 0
    before = out.read_bytes()
    assert_user_error(_simulate(grasps_file, out, "--seed", "3"), "--seed", "another -o")
    assert_user_error(_simulate(grasps_file, out, "--shake"), "--shake", "delete the file")
    assert_user_error(_simulate(grasps_file, out, "--coacd-threshold", "0.1"),
                      "--coacd-threshold", "another -o")
    other = _plan(PART, 3, tmp_path / "other.json")
    assert_user_error(_simulate(other, out), "grasps file (grasps_sha256)", "another -o")
    out.write_bytes(b"not json\n" + before)
    assert_user_error(_simulate(grasps_file, out), "line 1", "not a JSON trial row")
    out.write_bytes(before + before)
    assert_user_error(_simulate(grasps_file, out), "a second time")


def test_repeats_give_rows_keyed_by_repeat_with_their_own_seeds(grasps_file, reference, fake,
                                                               tmp_path):
    out = tmp_path / "t.jsonl"
    assert _simulate(grasps_file, out, "--max-grasps", "1", "--repeats", "3").exit_code == 0
    rows = _keyed(read_rows(out))
    assert set(rows) == {(p, g, r) for p, g, _ in reference if g < 1 for r in range(3)}
    for (p, g, r), row in rows.items():
        assert row["seed"] == trial_seed(0, p, g, r) and row["repeats"] == 3
    # repeat 0 keeps the seed a trial had before repeats: SeedSequence([seed, pose, grasp])
    assert trial_seed(4, 2, 7) == int(np.random.SeedSequence([4, 2, 7]).generate_state(1)[0])
    assert len({row["seed"] for row in rows.values()}) == len(rows)
    # resumable, and a log of another --repeats is refused by name
    assert "18 of 18 trials already recorded" in _simulate(
        grasps_file, out, "--max-grasps", "1", "--repeats", "3").stderr
    assert_user_error(_simulate(grasps_file, out, "--max-grasps", "1", "--repeats", "2"),
                      "--repeats", "another -o")


def test_plan_noise_reaches_the_physics_and_the_rows(grasps_file, fake, tmp_path):
    robustness = json.loads(Path(grasps_file).read_text())["parameters"]["robustness"]
    out = tmp_path / "plan.jsonl"
    assert _simulate(grasps_file, out, "--max-grasps", "1", "--noise", "plan",
                     "--noise-scale", "0.5", "--mu-sigma", "0.02", "--tug-k", "0").exit_code == 0
    row = read_rows(out)[0]
    half = [0.5 * robustness[f"sigma_{name}"] for name in
            ("gripper_translation", "gripper_rotation", "object_translation", "object_rotation")]
    assert row["settings_seen"] == [0.0, robustness["mu"], *half, 0.02]
    assert row["noise"] == {"gripper_translation_sigma": half[0], "gripper_rotation_sigma": half[1],
                            "object_translation_sigma": half[2], "object_rotation_sigma": half[3],
                            "mu_sigma": 0.02, "mu": robustness["mu"]}
    assert row["tug_k"] == 0.0
    none = tmp_path / "none.jsonl"
    assert _simulate(grasps_file, none, "--max-grasps", "1", "--gripper-sigma-t", "0.001"
                     ).exit_code == 0
    assert read_rows(none)[0]["settings_seen"] == [2.0, 0.5, 0.001, 0.0, 0.0, 0.0, 0.0]
    slippery = tmp_path / "slippery.jsonl"
    assert _simulate(grasps_file, slippery, "--max-grasps", "1", "--mu", "0.8",
                     "--grip-force", "20").exit_code == 0
    row = read_rows(slippery)[0]
    assert row["settings_seen"][1] == 0.8 and row["grip_force"] == 20.0
    base = ["--max-grasps", "1", "--noise", "plan", "--mu-sigma", "0.02"]
    assert "6 of 6 trials already recorded" in _simulate(
        grasps_file, out, *base, "--noise-scale", "0.5", "--tug-k", "0").stderr
    for changed, named in ((["--noise-scale", "0.6", "--tug-k", "0"], "--noise-scale"),
                           (["--noise-scale", "0.5", "--tug-k", "1"], "--tug-k"),
                           (["--noise-scale", "0.5"], "--tug-k")):
        assert_user_error(_simulate(grasps_file, out, *base, *changed), named, "another -o")


@pytest.mark.parametrize("options, named", [
    (["--repeats", "0"], "--repeats"), (["--noise", "plan", "--noise-scale", "-1"], "--noise-scale"),
    (["--noise-scale", "0.5"], "--noise plan"), (["--gripper-sigma-t", "-0.001"], "--gripper-sigma-t"),
    (["--mu-sigma", "nan"], "--mu-sigma"), (["--tug-k", "-1"], "--tug-k"),
    (["--noise", "sometimes"], "--noise"), (["--mu", "0"], "--mu"),
    (["--grip-force", "-5"], "--grip-force"), (["--grip-force", "1e9"], "--grip-force")])
def test_bad_noise_options_are_one_line_errors_and_write_nothing(grasps_file, fake, tmp_path,
                                                                 options, named):
    out = tmp_path / "t.jsonl"
    assert_user_error(_simulate(grasps_file, out, *options), named)
    assert not out.exists()


def test_plan_noise_needs_the_plans_noise_model(grasps_file, fake, tmp_path):
    document = json.loads(Path(grasps_file).read_text())
    del document["parameters"]["robustness"]
    bare = tmp_path / "bare.json"
    write_json_atomic(bare, document)
    assert _simulate(bare, tmp_path / "none.jsonl", "--max-grasps", "1").exit_code == 0
    assert_user_error(_simulate(bare, tmp_path / "t.jsonl", "--noise", "plan"),
                      "records no parameters.robustness", "--noise none")
    document["parameters"]["robustness"] = {"mu": -1}
    write_json_atomic(bare, document)
    assert_user_error(_simulate(bare, tmp_path / "t.jsonl"), "parameters.robustness.mu")


def test_rates_per_grasp_with_their_wilson_intervals():
    rows = [{"pose_id": 0, "grasp_id": 1, "p_f": 0.3, "outcome": o}
            for o in ("success", "slipped", "success", "sim_error")]
    rows += [{"pose_id": 0, "grasp_id": 0, "p_f": 0.9, "outcome": "dropped_in_tug"},
             {"pose_id": 0, "grasp_id": 2, "p_f": 0.5, "outcome": "sim_error"}]
    rates = grasp_rates(rows)
    assert [(r["grasp_id"], r["trials"], r["successes"], r["p_f"]) for r in rates] == [
        (0, 1, 0, 0.9), (1, 3, 2, 0.3), (2, 0, 0, 0.5)]
    assert rates[1]["rate"] == pytest.approx(2 / 3)
    # Wilson 95 % for 2 of 3: 0.2077 to 0.9385; 0 of 1: 0 to 0.7935
    assert (rates[1]["low"], rates[1]["high"]) == pytest.approx((0.2077, 0.9385), abs=1e-4)
    assert (rates[0]["low"], rates[0]["high"]) == pytest.approx((0.0, 0.7935), abs=1e-4)
    assert rates[2]["rate"] is None and rates[2]["low"] is None
    json.dumps(rates, allow_nan=False)


def test_the_coacd_threshold_reaches_the_part_body_and_the_rows(grasps_file, tmp_path,
                                                               monkeypatch):
    asked = []

    def prepare(part, cache_dir=None, density=1200.0, threshold=None):
        asked.append(threshold)
        return fake_prepare_part_body(part, cache_dir, density, threshold)

    monkeypatch.setattr("sim.simulate.default_physics",
                        lambda: dataclasses.replace(FAKE, prepare_part_body=prepare))
    monkeypatch.delenv(CRASH_ENV, raising=False)
    out = tmp_path / "t.jsonl"
    assert _simulate(grasps_file, out, "--max-grasps", "1", "--coacd-threshold", "0.03"
                     ).exit_code == 0
    assert asked == [0.03]
    assert {row["coacd_threshold"] for row in read_rows(out)} == {0.03}
    for bad in ("0", "1.5"):
        result = _simulate(grasps_file, tmp_path / "x.jsonl", "--coacd-threshold", bad)
        assert result.exit_code == 2 and "--coacd-threshold" in result.stderr


def test_two_runs_cannot_write_one_log_at_once(tmp_path):
    from planner.errors import PpgpError
    from sim.trial_log import TrialLog

    with TrialLog(tmp_path / "t.jsonl", {}):
        with pytest.raises(PpgpError, match="being written by another ppgp simulate"):
            TrialLog(tmp_path / "t.jsonl", {})
    TrialLog(tmp_path / "t.jsonl", {}).close()  # free again once the first is closed


# --------------------------------------------------------------------- the grasps file


def test_grasps_for_another_part_are_refused(grasps_file, fake, tmp_path):
    result = run_cli("simulate", "builtin:shaft", "--grasps", grasps_file,
                     "-o", tmp_path / "t.jsonl")
    assert_user_error(result, "planned for another part", "builtin:shaft")
    assert not (tmp_path / "t.jsonl").exists()


def _broken(document, how):
    pose = document["poses"][0]
    grasp = pose["grasps"][0]
    if how == "format":
        document["format"] = "ppgp.poses/1"
    elif how == "nan":
        return json.dumps(document).replace(json.dumps(grasp["width"]), "NaN", 1)
    elif how == "huge":
        return json.dumps(document).replace(json.dumps(grasp["width"]), "1e999", 1)
    elif how == "missing":
        del grasp["T_part_gripper"]
    elif how == "not rigid":
        grasp["T_part_gripper"][0][0] = 2.0
    elif how == "p_f":
        grasp["p_f"] = 1.5
    elif how == "duplicate":
        pose["grasps"][1]["id"] = grasp["id"]
    elif how == "gripper":
        del document["gripper"]["max_opening"]
    elif how == "poses":
        document["poses"] = {}
    elif how == "text":
        return "{ not json"
    return json.dumps(document)


@pytest.mark.parametrize("how", ["format", "nan", "huge", "missing", "not rigid", "p_f",
                                 "duplicate", "gripper", "poses", "text"])
def test_a_malformed_grasps_file_is_refused(grasps_file, fake, tmp_path, how):
    bad = tmp_path / "bad.json"
    bad.write_text(_broken(json.loads(Path(grasps_file).read_text()), how))
    assert_user_error(_simulate(bad, tmp_path / "t.jsonl"), "grasps file", "ppgp plan")


def test_a_missing_grasps_file_is_refused(fake, tmp_path):
    assert_user_error(_simulate(tmp_path / "none.json", tmp_path / "t.jsonl"), "not found")


# -------------------------------------------------------------- true-part collision flag


def test_collides_true_part_for_a_grasp_moved_into_the_part(grasps_file, fake, tmp_path):
    document = json.loads(Path(grasps_file).read_text())
    grasp = document["poses"][0]["grasps"][0]
    T = np.array(grasp["T_part_gripper"])
    T[:3, 3] += T[:3, 1] * 0.75 * grasp["width"]  # slide along the closing axis: a finger in
    grasp["T_part_gripper"] = T.tolist()
    moved = tmp_path / "moved.json"
    write_json_atomic(moved, document)
    out = tmp_path / "t.jsonl"
    assert _simulate(moved, out, "--max-grasps", "2").exit_code == 0
    flags = {k: r["collides_true_part"] for k, r in _keyed(read_rows(out)).items()}
    assert flags.pop((0, 0, 0)) is True
    assert len(flags) == 11 and not any(flags.values())


def test_true_collision_ignores_the_table_and_checks_from_below(grasps_file):
    part = load_part(PART)
    grasps = read_grasps(grasps_file)
    checker = TrueCollision.for_part(part, grasps.gripper, grasps.backoff, grasps.clearance)
    pose = grasps.poses[0]
    frames = np.array([g["T_part_gripper"] for g in pose["grasps"]])
    widths = np.array([g["width"] for g in pose["grasps"]])
    assert not checker.collides(frames, widths).any()
    # the same grasps with the part sunk 5 cm into the table: the planner's check (with the
    # table) rejects them, the true-part check (the part alone) still finds them free
    sunk = pose["T_table_part"].copy()
    sunk[2, 3] -= 0.05
    with_table = CollisionChecker(part.mesh.vertices, part.mesh.faces, grasps.gripper,
                                  backoff=grasps.backoff, clearance=grasps.clearance)
    assert with_table.check(frames, widths, sunk).table_collision.all()
    assert not checker.collides(frames, widths).any()
    # slid into the part, and the same approached from below (turned over about x)
    inside = frames.copy()
    inside[:, :3, 3] += inside[:, :3, 1] * 0.75 * widths[:, None]
    assert checker.collides(inside, widths).all()
    assert checker.collides(inside @ np.diag([1.0, -1.0, -1.0, 1.0]), widths).all()
    # a part wider than the gripper opens: checked at full opening, the fingers are in it
    narrow = dataclasses.replace(grasps.gripper, max_opening=0.6 * widths.min())
    checker = TrueCollision.for_part(part, narrow, grasps.backoff, grasps.clearance)
    assert checker.collides(frames, widths).all()


# ---------------------------------------------------------------------- the real physics
# coacd takes minutes on the built-in parts, so the real trials run on a box (one convex piece)


@pytest.fixture(scope="module")
def real_box(tmp_path_factory):
    pytest.importorskip("sim.trial")
    folder = tmp_path_factory.mktemp("real")
    mesh = folder / "box.stl"
    trimesh.creation.box((0.05, 0.03, 0.02)).export(mesh)
    spec = str(mesh)
    grasps = _plan(spec, 3, folder / "grasps.json")
    document = json.loads(grasps.read_text())
    grasp = document["poses"][0]["grasps"][0]
    T = np.array(grasp["T_part_gripper"])
    T[:3, 3] += T[:3, 1] * 0.75 * grasp["width"]  # a finger through the part
    grasp["T_part_gripper"] = T.tolist()
    moved = folder / "moved.json"
    write_json_atomic(moved, document)
    return spec, grasps, moved, folder / "cache"


def _real(spec, grasps, out, cache, *extra, k=3):
    return run_cli("simulate", spec, "--units", "m", "--grasps", grasps, "--max-grasps", k,
                   "--cache", cache, "-o", out, *extra)


def test_real_physics_rows_do_not_depend_on_the_workers(real_box, tmp_path):
    spec, grasps, _, cache = real_box
    one, two = tmp_path / "one.jsonl", tmp_path / "two.jsonl"
    result = _real(spec, grasps, one, cache)
    assert result.exit_code == 0, result.stderr
    rows = read_rows(one)
    poses = {p["pose_id"]: len(p["grasps"]) for p in json.loads(grasps.read_text())["poses"]}
    assert len(rows) == sum(min(3, k) for k in poses.values()) > 0
    for row in rows:
        assert set(REQUIRED) <= set(row) and row["outcome"] in OUTCOMES
        assert row["collides_true_part"] is False
    assert sum(r["outcome"] == "success" for r in rows) >= len(rows) // 2  # a box is easy
    result = _real(spec, grasps, two, cache, "--workers", "2")
    assert result.exit_code == 0, result.stderr
    assert _keyed(read_rows(two)) == _keyed(rows)
    # under the plan's noise, several trials per grasp: the same rows with 1 or 2 workers
    noisy = ("--noise", "plan", "--noise-scale", "0.5", "--repeats", "2")
    one, two = tmp_path / "noisy1.jsonl", tmp_path / "noisy2.jsonl"
    assert _real(spec, grasps, one, cache, *noisy, k=1).exit_code == 0
    assert _real(spec, grasps, two, cache, *noisy, "--workers", "2", k=1).exit_code == 0
    rows = _keyed(read_rows(one))
    assert rows == _keyed(read_rows(two)) and len(rows) == 2 * len(poses)
    assert len({tuple(r["gripper_dx"]) for r in rows.values()}) == len(rows)  # all drawn


def test_real_physics_resumes_after_sigkill(real_box, tmp_path):
    spec, grasps, _, cache = real_box
    reference, out = tmp_path / "ref.jsonl", tmp_path / "trials.jsonl"
    assert _real(spec, grasps, reference, cache).exit_code == 0
    expected = _keyed(read_rows(reference))
    command = [str(Path(sys.executable).with_name("ppgp")), "simulate", spec, "--units", "m",
               "--grasps", str(grasps), "--max-grasps", "3", "--cache", str(cache),
               "-o", str(out)]
    proc = subprocess.Popen(command, cwd=REPO, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 60
    while (not out.exists() or len(read_rows(out)) < 3) and time.monotonic() < deadline:
        time.sleep(0.01)
    proc.kill()
    proc.wait(timeout=30)
    assert 3 <= len(read_rows(out)) < len(expected)
    done = subprocess.run(command, cwd=REPO, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert _keyed(read_rows(out)) == expected


def test_real_physics_a_grasp_through_the_part(real_box, tmp_path):
    spec, _, moved, cache = real_box
    out = tmp_path / "t.jsonl"
    assert _real(spec, moved, out, cache, k=1).exit_code == 0
    row = _keyed(read_rows(out))[0, 0, 0]
    assert row["collides_true_part"] is True
    assert row["outcome"] == "approach_collision_part", row


def test_a_real_physics_failure_becomes_sim_error_rows_and_the_run_goes_on(real_box, tmp_path):
    """The real trial code on a part body whose convex pieces are gone from the cache (a
    cleared or damaged $PPGP_CACHE): PyBullet cannot load the URDF, so the pose cannot be
    settled and every trial, settling for itself inside its guard, records sim_error with
    PyBullet's message; the run still writes every row and exits 0."""
    import shutil

    spec, grasps, _, cache = real_box
    assert _real(spec, grasps, tmp_path / "ok.jsonl", cache).exit_code == 0  # builds the cache
    damaged = tmp_path / "cache"
    shutil.copytree(cache, damaged)
    pieces = list(damaged.glob("coacd/*/piece_*.obj"))
    assert pieces
    for piece in pieces:
        piece.unlink()
    out = tmp_path / "t.jsonl"
    result = _real(spec, grasps, out, damaged)
    assert result.exit_code == 0, result.stderr
    rows = read_rows(out)
    assert len(rows) == len(read_rows(tmp_path / "ok.jsonl")) > 1
    for row in rows:
        assert row["outcome"] == "sim_error", row
        assert row["error"].startswith("error: Cannot load URDF file"), row["error"]
        assert set(REQUIRED) <= set(row)
    assert "sim_error" in result.stderr  # the summary counts them


@pytest.mark.parametrize("bad", [0.0, 1.5, float("nan"), "0.02"])
def test_the_api_refuses_a_bad_coacd_threshold_before_writing_a_log(grasps_file, tmp_path, bad):
    from planner.errors import PpgpError
    from sim.simulate import simulate

    out = tmp_path / "t.jsonl"
    with pytest.raises(PpgpError, match="--coacd-threshold"):
        simulate(load_part(PART), read_grasps(grasps_file), out, coacd_threshold=bad,
                 physics=FAKE)
    assert not out.exists()
