"""The comparators of the evaluation (sim.evaluation.comparators): the four scores of a
calibration grasp from its plan and package, their AUCs on the same trials, the paired gain of
P_S over P_F; and a ps plan's trials ranked and recorded by P_S (sim.simulate)."""

from __future__ import annotations

import numpy as np
import pytest

from grippers import load_gripper
from planner.owner.masking import mask_part
from planner.owner.part import load_part
from planner.owner.stable_poses import part_stable_poses
from planner.owner.upload import build_package
from planner.service.plan import PlanParams, plan_grasps
from planner.service.quality import characteristic_length, ferrari_canny
from planner.service.robustness import RobustnessParams, force_closure
from sim.evaluation.calibration import calibration_report, paired_auc_difference, roc_auc
from sim.evaluation.comparators import (
    PROBABILITIES,
    SCORES,
    comparator_metrics,
    execution_scores,
    grasp_scores,
)
from sim.simulate import make_row, read_grasps, select_tasks

GRIPPER = load_gripper("franka_hand")
QUIET = RobustnessParams(sigma_object_translation=0.0, sigma_object_rotation=0.0,
                         sigma_gripper_translation=0.0, sigma_gripper_rotation=0.0,
                         sigma_mu=0.0)


# ----------------------------------------------------------------------- scores on rows


def _rows(seed: int = 0, grasps: int = 30, repeats: int = 4) -> list[dict]:
    """Trials of two parts and two methods: each grasp a true success probability q; P_S is
    q (a perfect ranking), P_F a noisy copy, force closure 1, epsilon reversed; at the
    execution noise P_S a less noisy copy, E_S that copy scaled (the same ranking) and P_F a
    constant."""
    rng = np.random.default_rng(seed)
    rows = []
    for part in ("a", "b"):
        for method in ("unmasked", "hull"):
            for g in range(grasps):
                q = rng.uniform()
                p_f = float(np.clip(q + rng.normal(0, 0.3), 0, 1))
                p_s_exec = float(np.clip(q + rng.normal(0, 0.1), 0, 1))
                for repeat in range(repeats):
                    rows.append({"part": part, "method": method, "pose_id": 0, "grasp_id": g,
                                 "repeat": repeat,
                                 "outcome": "success" if rng.uniform() < q else "dropped_in_lift",
                                 "p_f": p_f, "p_s": q, "force_closure": 1.0, "epsilon": 1 - q,
                                 "p_f_exec": 0.5, "p_s_exec": p_s_exec,
                                 "e_s_exec": 0.02 * p_s_exec})
    return rows


def test_comparators_score_every_metric_on_the_same_trials():
    rows = _rows()
    rows[3]["outcome"] = "sim_error"  # left out
    metrics = comparator_metrics(rows, ["unmasked", "hull"], seed=0)
    assert metrics["scores"] == list(SCORES)
    pooled = metrics["pooled"]
    assert pooled["trials"] == len(rows) - 1
    scores = pooled["scores"]
    kept = [r for r in rows if r["outcome"] != "sim_error"]
    success = [r["outcome"] == "success" for r in kept]
    for name in SCORES:
        auc = roc_auc([r[name] for r in kept], success)
        assert scores[name]["auc"]["value"] == pytest.approx(auc)
        assert scores[name]["auc"]["lo"] <= scores[name]["auc"]["value"] <= scores[name]["auc"]["hi"]
        assert {p["part"] for p in scores[name]["per_part"]} == {"a", "b"}
        assert ("ceiling" in scores[name]["auc"]) == (name in PROBABILITIES)
    assert scores["force_closure"]["auc"]["value"] == 0.5  # a constant ranks nothing
    assert scores["p_f_exec"]["auc"]["value"] == 0.5
    assert scores["epsilon"]["auc"]["value"] == pytest.approx(1 - scores["p_s"]["auc"]["value"])
    gain = pooled["ps_minus_pf"]
    assert gain["auc"]["value"] == pytest.approx(scores["p_s"]["auc"]["value"]
                                                 - scores["p_f"]["auc"]["value"])
    assert gain["auc"]["value"] > 0 and gain["auc"]["lo"] > 0  # P_S is the better ranking
    executed = pooled["ps_minus_pf_exec"]
    assert executed["auc"]["value"] == pytest.approx(scores["p_s_exec"]["auc"]["value"] - 0.5)
    assert executed["auc"]["lo"] > 0
    same = pooled["es_minus_ps_exec"]  # a scaled copy ranks the same on every resample
    assert same["auc"] == {"value": 0.0, "lo": 0.0, "hi": 0.0}
    assert scores["e_s_exec"]["auc"]["value"] == scores["p_s_exec"]["auc"]["value"]
    assert set(metrics["methods"]) == {"unmasked", "hull"}
    assert metrics == comparator_metrics(rows, ["unmasked", "hull"], seed=0)  # same seed


def test_a_perfect_score_has_auc_one_pooled_and_within_part():
    rows = _rows(1)
    for r in rows:  # outcomes that the score orders perfectly
        r["p_s"] = 1.0 if r["outcome"] == "success" else 0.0
    scores = comparator_metrics(rows, ["unmasked", "hull"], seed=1)["pooled"]["scores"]
    assert scores["p_s"]["auc"]["value"] == 1.0 == scores["p_s"]["auc_within_part"]["value"]
    assert all(p["auc"]["value"] == 1.0 for p in scores["p_s"]["per_part"])


def test_the_paired_interval_comes_from_the_reports_resamples():
    rows = _rows(2)
    y = np.array([r["outcome"] == "success" for r in rows])
    part = np.array([r["part"] for r in rows], dtype=object)
    grasp = np.array([f"{r['method']}/{r['grasp_id']}" for r in rows], dtype=object)
    a = np.array([r["p_f"] for r in rows])
    # a score against itself: every resample's difference is 0
    same = paired_auc_difference(a, a, y, part, grasp, np.random.default_rng(5), resamples=200)
    assert same["auc"] == {"value": 0.0, "lo": 0.0, "hi": 0.0}
    # a score plus a constant offset in one part changes the pooled AUC, not the within-part
    b = a + (part == "a") * 0.5
    moved = paired_auc_difference(a, b, y, part, grasp, np.random.default_rng(5), resamples=200)
    assert moved["auc_within_part"] == {"value": 0.0, "lo": 0.0, "hi": 0.0}
    report_a = calibration_report(a, y, part, grasp, np.random.default_rng(5), probability=False,
                                  resamples=200)
    report_b = calibration_report(b, y, part, grasp, np.random.default_rng(5), probability=False,
                                  resamples=200)
    assert moved["auc"]["value"] == pytest.approx(report_b["auc"]["value"]
                                                  - report_a["auc"]["value"])


# ------------------------------------------------------------------ scores from a plan


@pytest.fixture(scope="module")
def bracket_part():
    return load_part("builtin:slotted_bracket")


@pytest.fixture(scope="module")
def bracket(bracket_part):
    part = bracket_part
    return build_package(part, mask_part(part, np.zeros(len(part.mesh.faces), bool), "delete"),
                         part_stable_poses(part))


def _plan(package, **changes):
    return plan_grasps(package, GRIPPER, PlanParams(n=25, tau=0.0, min_prob=0.2, **changes))


def test_scores_of_a_pf_plan(bracket):
    document = _plan(bracket)
    grasps = read_grasps(document)
    scores = grasp_scores(bracket, GRIPPER, document, grasps, 0, "delete")
    chosen = [(p["pose_id"], g) for p in grasps.poses for g in p["grasps"]]
    assert chosen and set(scores) == {(pose, g["id"]) for pose, g in chosen}
    for pose, g in chosen:
        c, n = np.array(g["contacts"]), np.array(g["normals"])
        s = scores[(pose, g["id"])]
        assert s["force_closure"] == float(force_closure(c[:1], c[1:], n[:1], n[1:], 0.5)[0])
        assert 0.0 <= s["p_s"] <= 1.0 and s["epsilon"] >= 0.0
        if s["epsilon"] > 0:  # the linearised cones lie inside the exact ones
            assert s["force_closure"] == 1.0
    values = np.array([[s["epsilon"], s["p_s"]] for s in scores.values()])
    assert len(np.unique(values[:, 0])) > 1 and len(np.unique(values[:, 1])) > 1
    assert scores == grasp_scores(bracket, GRIPPER, document, grasps, 0, "delete")
    assert scores != grasp_scores(bracket, GRIPPER, document, grasps, 1, "delete")


def test_without_noise_the_computed_p_s_is_the_nominal_check(bracket):
    """Every planned grasp passed the nominal collision and closing tests, so with every sigma
    0 its P_S is 1."""
    document = _plan(bracket, robustness=QUIET)
    scores = grasp_scores(bracket, GRIPPER, document, read_grasps(document), 0, "delete")
    assert scores and all(s["p_s"] == 1.0 for s in scores.values())


def _noise(scale: float) -> dict:
    """A trial row's ``noise`` at ``scale`` times the plan's sigmas (the default mu)."""
    r = RobustnessParams()
    return {"gripper_translation_sigma": scale * r.sigma_gripper_translation,
            "gripper_rotation_sigma": scale * r.sigma_gripper_rotation,
            "object_translation_sigma": scale * r.sigma_object_translation,
            "object_rotation_sigma": scale * r.sigma_object_rotation,
            "mu_sigma": scale * r.sigma_mu, "mu": r.mu}


def test_execution_scores_follow_the_trials_noise(bracket):
    """At zero execution noise P_F and P_S at the execution noise are the nominal checks (1
    for every planned grasp) and E_S the planned contacts' epsilon; at the plan's noise they
    fall, P_S never above P_F, E_S 0 where P_S is; the same seed gives the same numbers."""
    document = _plan(bracket)
    grasps = read_grasps(document)
    quiet = execution_scores(bracket, GRIPPER, document, grasps, _noise(0.0), 0, "delete")
    assert quiet and all(s["p_f_exec"] == s["p_s_exec"] == 1.0 for s in quiet.values())
    length = characteristic_length(bracket.vertices)
    for pose in document["poses"]:
        for g in pose["grasps"]:
            nominal = ferrari_canny(np.array([g["contacts"]]), np.array([g["normals"]]),
                                    RobustnessParams().mu, length)[0]
            assert quiet[(pose["pose_id"], g["id"])]["e_s_exec"] == pytest.approx(nominal,
                                                                                 rel=1e-6)
    noisy = execution_scores(bracket, GRIPPER, document, grasps, _noise(1.0), 0, "delete")
    assert set(noisy) == set(quiet)
    assert all(s["p_s_exec"] <= s["p_f_exec"] for s in noisy.values())
    assert all(s["e_s_exec"] == 0.0 for s in noisy.values() if s["p_s_exec"] == 0.0)
    assert np.mean([s["p_s_exec"] for s in noisy.values()]) < 0.95
    assert noisy == execution_scores(bracket, GRIPPER, document, grasps, _noise(1.0), 0, "delete")


def test_a_ps_plan_gives_its_own_p_s_and_its_trials_rank_and_record_it(bracket, bracket_part):
    document = _plan(bracket, metric="ps")
    grasps = read_grasps(document)
    assert grasps.metric == "ps"
    scores = grasp_scores(bracket, GRIPPER, document, grasps, 0, "delete")
    for pose in grasps.poses:
        for g in pose["grasps"]:
            assert scores[(pose["pose_id"], g["id"])]["p_s"] == g["p_s"]
    tasks = select_tasks(grasps, max_grasps=5)
    for pose in grasps.poses:
        by_p_s = sorted(pose["grasps"], key=lambda g: -g["p_s"])[:5]
        assert [t.grasp_id for t in tasks if t.pose_id == pose["pose_id"]] == \
            [g["id"] for g in by_p_s]
    assert all(t.p_s is not None for t in tasks)
    row = make_row(bracket_part, grasps, tasks[0], False, {"outcome": "success"}, {})
    assert row["p_s"] == tasks[0].p_s and list(row).index("p_s") == list(row).index("p_f") + 1
    pf_grasps = read_grasps(_plan(bracket))
    pf_tasks = select_tasks(pf_grasps, max_grasps=5)
    assert all(t.p_s is None for t in pf_tasks)
    assert "p_s" not in make_row(bracket_part, pf_grasps, pf_tasks[0], False,
                                 {"outcome": "success"}, {})
