"""The executable-set sample and the plans derived by tau, against real plans."""

from __future__ import annotations

import numpy as np
import pytest

from grippers import load_gripper
from planner.owner.part import load_part
from planner.owner.masking import mask_part
from planner.owner.stable_poses import compute_stable_poses
from planner.owner.upload import build_package
from planner.service.plan import PlanParams, plan_grasps
from sim.evaluation.executable import (
    GraspArrays,
    at_tau,
    coverage_against,
    e_seed,
    plan_at_tau,
    pose_arrays,
)

HAND = load_gripper("franka_hand")


@pytest.fixture(scope="module")
def shaft_package():
    part = load_part("builtin:shaft", units="m")
    poses = compute_stable_poses(part.mesh, center_mass=[0.0, 0.0, 0.0])
    private = np.zeros(len(part.mesh.faces), dtype=bool)
    return build_package(part, mask_part(part, private, "delete"), poses)


@pytest.mark.parametrize("tau", [0.2, 0.5, 0.8])
def test_a_plan_derived_from_a_tau_zero_plan_is_the_plan_at_that_tau(shaft_package, tau):
    low = pose_arrays(plan_grasps(shaft_package, HAND, PlanParams(n=3000, tau=0.0, seed=3, contact_cap=400)))
    high = pose_arrays(plan_grasps(shaft_package, HAND, PlanParams(n=150, tau=tau, seed=3, contact_cap=400)))
    compared = 0
    for pose_id, planned in high.items():
        derived, exact = plan_at_tau(low[pose_id], tau, 150)
        if not exact:
            continue
        compared += 1
        assert np.array_equal(derived.candidate, planned.candidate)
        np.testing.assert_array_equal(derived.p_f, planned.p_f)
        np.testing.assert_array_equal(derived.centers, planned.centers)
        assert np.all(derived.p_f > tau)
    assert compared >= 1


def test_arrays_are_in_candidate_order_and_exhaustion_is_detected(shaft_package):
    doc = plan_grasps(shaft_package, HAND, PlanParams(n=100000, tau=0.0, seed=1, contact_cap=300))
    arrays = pose_arrays(doc)
    for pose in doc["poses"]:
        a = arrays[pose["pose_id"]]
        assert np.all(np.diff(a.candidate) > 0)
        assert a.exhausted == (len(a) < 100000)
        # every candidate was walked: the plan at any tau is exact from it
        assert plan_at_tau(a, 0.99, 10**6)[1]
    capped = pose_arrays(plan_grasps(shaft_package, HAND, PlanParams(n=5, tau=0.0, seed=1, contact_cap=300)))
    assert not any(a.exhausted for a in capped.values() if len(a) == 5)


def _arrays(centers, axes, p_f):
    k = len(p_f)
    return GraspArrays(np.asarray(centers, float).reshape(k, 3), np.asarray(axes, float)
                       .reshape(k, 3), np.asarray(p_f, float), np.arange(k), False)


def test_coverage_against_a_known_sample():
    z = [0.0, 0.0, 1.0]
    e = _arrays([[0, 0, 0], [0.1, 0, 0], [0.2, 0, 0], [0.3, 0, 0]], [z] * 4, [0.5, 0.1, 0.9, 0.3])
    gamma = _arrays([[0, 0, 0]], [z], [0.5])
    lam = 2.0  # diameter 0.5 m
    c = coverage_against(gamma, e, lam)
    # farthest executable grasp is 0.3 m away: delta = lam * 0.3
    assert c["coverage"] == pytest.approx(np.exp(-0.6))
    # the first half of the sample is the first two grasps: farthest 0.1 m
    assert c["coverage_half_sample"] == pytest.approx(np.exp(-0.2))
    assert (c["grasps"], c["executable"]) == (1, 4)
    robust = at_tau(e, 0.4)
    assert np.array_equal(robust.candidate, [0, 2])
    assert coverage_against(gamma, robust, lam)["coverage"] == pytest.approx(np.exp(-0.4))


def test_the_sample_seed_is_not_the_campaign_seed():
    assert e_seed(0) != 0 and e_seed(0) != e_seed(1) and e_seed(5) == e_seed(5)
