"""Collision-aware robustness P_S and the clearance margin (planner.service.robustness, plan)."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
import trimesh

from grippers import load_gripper
from planner.owner.masking import mask_part
from planner.owner.part import load_part
from planner.owner.stable_poses import part_stable_poses
from planner.owner.upload import build_package
from planner.package import read_package, write_package
from planner.roles import ROLE_PUBLIC
from planner.service.collision import FLAG_NAMES, CollisionChecker
from planner.service.params import MARGIN_COST
from planner.service.plan import BLOCK, PlanParams, _candidates, _PoseCollisions, plan_grasps
from planner.service.quality import characteristic_length, ferrari_canny
from planner.rotations import axis_angle_matrix
from planner.service.rays import RayScene
from planner.service.robustness import (
    VERDICTS,
    RobustnessParams,
    close_jaws,
    force_closure,
    probability_success,
    sample_verdicts,
)
from tests.conftest import REPO, shared_path
from tests.helpers import assert_user_error, run_cli

GRIPPER = load_gripper("franka_hand")  # fingers 54 x 20 x 12 mm, tips 9 mm below the centre
QUIET = RobustnessParams(sigma_object_translation=0.0, sigma_object_rotation=0.0,
                         sigma_gripper_translation=0.0, sigma_gripper_rotation=0.0,
                         sigma_mu=0.0)
UPRIGHT = np.eye(4)  # part frame = table frame: the table is z = 0 of the part frame

# A block 30 (x) by 60 (y) by 40 (z) mm on the table, grasped across y at 30 mm height: width
# 60 mm, jaws open to 70 mm, so the fingers' outer faces are at y = +-47 mm and their tips at
# z = 21 mm. The jaws start closing at y = +-40 mm (half of franka's 80 mm), inside the
# fingers, so a wall beyond y = 47 mm is invisible to the jaws (to P_F) but not to the fingers.
CENTER = np.array([[0.0, 0.0, 0.030]])
AXIS = np.array([[0.0, 1.0, 0.0]])
WIDTH = np.array([0.060])
FINGER_OUTER = 0.047


def _box(lo, hi):
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    return trimesh.creation.box(hi - lo, trimesh.transformations.translation_matrix((lo + hi) / 2))


def _block(wall_gap: float | None = None, height: float = 0.040):
    """The block, plus a 5 mm wall ``wall_gap`` beyond finger 2's outer face (None: no wall)."""
    parts = [_box((-0.015, -0.030, 0.0), (0.015, 0.030, height))]
    if wall_gap is not None:
        y = FINGER_OUTER + wall_gap
        parts.append(_box((-0.040, y, 0.0), (0.040, y + 0.005, 0.060)))
    mesh = trimesh.util.concatenate(parts)
    return mesh, RayScene(mesh.vertices, mesh.faces), np.full(len(mesh.faces), ROLE_PUBLIC,
                                                               np.uint8)


def _ps(mesh, scene, roles, params, margin=0.0, center=CENTER, seed=0, gripper=GRIPPER):
    checker = CollisionChecker(mesh.vertices, mesh.faces, gripper, margin=margin)
    return probability_success(scene, roles, checker, center, AXIS, WIDTH, UPRIGHT, params,
                               np.random.default_rng(seed))


def test_a_wall_beside_the_finger_lowers_p_s_not_p_f():
    # noise small enough that the fingers' 5 mm standoff from the block is rarely used up
    params = RobustnessParams(samples=400, sigma_object_translation=0.002,
                              sigma_gripper_translation=0.002, sigma_object_rotation=0.02,
                              sigma_gripper_rotation=0.02)
    wall = _block(wall_gap=0.001)  # 1 mm beyond finger 2
    p_f_wall, p_s_wall = _ps(*wall, params)
    p_f_open, p_s_open = _ps(*_block(), params)
    # the same samples: the wall is outside the jaws' travel, so force closure is unchanged
    assert p_f_wall[0] == p_f_open[0] == 1.0
    assert _ps(*wall, QUIET)[1][0] == 1.0  # nominally free
    assert p_s_open[0] > 0.8
    assert p_s_wall[0] < p_s_open[0] - 0.3
    assert p_s_wall[0] < p_f_wall[0] - 0.4


def test_the_margin_refuses_a_sweep_within_it_and_zero_accepts_it():
    wall = _block(wall_gap=0.0015)  # the wall 1.5 mm from finger 2
    assert _ps(*wall, QUIET, margin=0.0)[1][0] == 1.0
    assert _ps(*wall, QUIET, margin=0.002)[1][0] == 0.0
    assert _ps(*wall, QUIET, margin=0.001)[1][0] == 1.0
    # the table is exact: the margin is not kept from it. Fingertips 1.5 mm above it (grasp
    # centre at 9 + 1.5 mm), the contacts held at the grasp depth (no pads to slide along):
    # free at any margin; 0.5 mm into it: refused at any margin
    low = _block(height=0.020)
    fixed = replace(GRIPPER, pad_length=0.0)
    for height, free in ((0.0105, 1.0), (0.0085, 0.0)):
        center = np.array([[0.0, 0.0, height]])
        for margin in (0.0, 0.002):
            assert _ps(*low, QUIET, margin=margin, center=center, gripper=fixed)[1][0] == free
            checker = CollisionChecker(low[0].vertices, low[0].faces, fixed, margin=margin)
            frames = checker.grasp_frames(center, AXIS, WIDTH, UPRIGHT)[2]
            assert checker.check(frames, WIDTH, UPRIGHT).table_collision[0] == (free == 0.0)
    # franka's pads let the low one slide 0.5 mm back: free, in the nominal check and in P_S
    assert _ps(*low, QUIET, margin=0.002, center=np.array([[0.0, 0.0, 0.0085]]))[1][0] == 1.0


@pytest.fixture(scope="module")
def bracket():
    """Candidates of the slotted bracket (unmasked) in its most probable pose."""
    part = load_part("builtin:slotted_bracket")
    package = build_package(part, mask_part(part, np.zeros(len(part.mesh.faces), bool),
                                            "delete"), part_stable_poses(part))
    candidates, _ = _candidates(package, GRIPPER, PlanParams(),
                                np.random.SeedSequence(0).spawn(3))
    take = slice(0, 600)
    return (package, candidates.centers[take], candidates.axes[take],
            candidates.widths[take])


def _bracket_ps(bracket, params, seed, only=None):
    """(p_f, p_s) of the bracket's candidates in its top pose, and what they were made from."""
    package, centers, axes, widths = bracket
    pose = package.poses[0].T_table_part
    scene = RayScene(package.vertices, package.faces)
    checker = CollisionChecker(package.vertices, package.faces, GRIPPER)
    p_f, p_s = probability_success(scene, package.roles, checker, centers, axes, widths, pose,
                                   params, np.random.default_rng(seed), only=only)
    return p_f, p_s, (scene, checker, pose)


def test_zero_noise_p_s_is_the_nominal_check(bracket):
    package, centers, axes, widths = bracket
    p_f, p_s, (scene, checker, pose) = _bracket_ps(bracket, QUIET, 0)
    frames = checker.grasp_frames(centers, axes, widths, pose)[2]
    free = checker.check(frames, widths, pose).free
    closing = close_jaws(scene, centers, axes, GRIPPER.max_opening)
    faces = closing.faces
    public = np.all(faces >= 0, axis=1) & np.all(
        package.roles[np.maximum(faces, 0)] == ROLE_PUBLIC, axis=1)
    front = ((np.einsum("ij,ij->i", closing.normals[:, 0], axes) < 0)
             & (np.einsum("ij,ij->i", closing.normals[:, 1], axes) > 0))
    closed = public & front & force_closure(closing.contacts[:, 0], closing.contacts[:, 1],
                                            closing.normals[:, 0], closing.normals[:, 1], 0.5)
    assert set(np.unique(p_s)) == {0.0, 1.0}
    np.testing.assert_array_equal(p_s, (free & closed).astype(float))
    np.testing.assert_array_equal(p_f, closed.astype(float))


def test_p_s_verdicts_at_the_planned_frames_are_zero_noise_p_s(bracket):
    """sample_verdicts (P_S's sample test at given gripper poses, the model's verdict on a
    physics trial) at the planner's own frames: success exactly where zero-noise P_S is 1, no
    closure where the gripper is free and P_F is 0, and the checker's kind of collision."""
    package, centers, axes, widths = bracket
    p_f, p_s, (scene, checker, pose) = _bracket_ps(bracket, QUIET, 0)
    _, _, frames, slide = checker.grasp_frames(centers, axes, widths, pose)
    codes = sample_verdicts(scene, package.roles, checker, frames, slide, widths,
                            np.full(len(widths), QUIET.mu), pose)
    hit = checker.check(frames, widths, pose)
    np.testing.assert_array_equal(codes == 0, p_s == 1.0)
    np.testing.assert_array_equal(codes == 1, hit.free & (p_f == 0.0))
    np.testing.assert_array_equal(codes == 3, hit.table_collision | hit.from_below)
    np.testing.assert_array_equal(codes >= 2, ~hit.free)
    assert {0, 2, 3} <= set(codes.tolist())  # the candidates close; some hit part or table


def test_p_s_verdicts_say_what_stops_a_moved_gripper():
    """The block's grasp, the gripper moved as an execution could move it: 2 mm towards a
    wall 1 mm beyond finger 2, 25 mm down (fingertips 4 mm into the table), turned 5 degrees
    about the approach (outside a friction cone of 0.05, inside one of 0.5)."""
    def verdict(block, T, mu=QUIET.mu):
        mesh, scene, roles = block
        checker = CollisionChecker(mesh.vertices, mesh.faces, GRIPPER)
        return VERDICTS[sample_verdicts(scene, roles, checker, T[None], [0.0], WIDTH, [mu],
                                        UPRIGHT)[0]]

    wall, block = _block(wall_gap=0.001), _block()
    checker = CollisionChecker(block[0].vertices, block[0].faces, GRIPPER)
    _, _, frames, slide = checker.grasp_frames(CENTER, AXIS, WIDTH, UPRIGHT)
    T = frames[0]
    assert slide[0] == 0.0
    assert verdict(wall, T) == verdict(block, T) == "success"
    toward, down, turned = T.copy(), T.copy(), T.copy()
    toward[:3, 3] += [0.0, 0.002, 0.0]
    assert verdict(wall, toward) == "collision_part" and verdict(block, toward) == "success"
    down[:3, 3] -= [0.0, 0.0, 0.025]
    assert verdict(block, down) == "collision_table"
    turned[:3, :3] = axis_angle_matrix(np.array([0.0, 0.0, 1.0]), np.radians(5.0)) @ T[:3, :3]
    assert verdict(block, turned, mu=0.05) == "no_closure"
    assert verdict(block, turned, mu=0.5) == "success"


def test_zero_noise_robust_epsilon_is_the_nominal_epsilon(bracket):
    """With every sigma 0 each sample is the nominal grasp: E_S is the Ferrari-Canny epsilon of
    the nominal contacts where the nominal check passes, and 0 where it fails; asking for it
    draws the same samples (P_F and P_S unchanged)."""
    package, centers, axes, widths = bracket
    p_f, p_s, (scene, checker, pose) = _bracket_ps(bracket, QUIET, 0)
    length = characteristic_length(package.vertices)
    q_f, q_s, e_s = probability_success(scene, package.roles, checker, centers, axes, widths,
                                        pose, QUIET, np.random.default_rng(0), length=length)
    np.testing.assert_array_equal(q_f, p_f)
    np.testing.assert_array_equal(q_s, p_s)
    closing = close_jaws(scene, centers, axes, GRIPPER.max_opening)
    nominal = ferrari_canny(closing.contacts, closing.normals, QUIET.mu, length)
    assert (p_s == 1.0).sum() > 50 and nominal[p_s == 1.0].min() > 0
    np.testing.assert_allclose(e_s[p_s == 1.0], nominal[p_s == 1.0], rtol=1e-6, atol=1e-9)
    assert np.all(e_s[p_s == 0.0] == 0.0)


def test_a_wall_beside_the_finger_lowers_robust_epsilon_with_p_s():
    """The wall outside the jaws' travel leaves force closure alone and takes away the samples
    whose finger hits it: E_S falls with P_S, and a sample that fails scores 0."""
    params = RobustnessParams(samples=400, sigma_object_translation=0.002,
                              sigma_gripper_translation=0.002, sigma_object_rotation=0.02,
                              sigma_gripper_rotation=0.02)
    scores = {}
    for name, (mesh, scene, roles) in (("wall", _block(wall_gap=0.001)), ("open", _block())):
        checker = CollisionChecker(mesh.vertices, mesh.faces, GRIPPER)
        scores[name] = probability_success(scene, roles, checker, CENTER, AXIS, WIDTH, UPRIGHT,
                                           params, np.random.default_rng(0),
                                           length=characteristic_length(mesh.vertices))
    (f_wall, s_wall, e_wall), (f_open, s_open, e_open) = scores["wall"], scores["open"]
    assert f_wall[0] == f_open[0] == 1.0 and s_wall[0] < s_open[0] - 0.3
    # the same force-closure samples, fewer of them free: E_S per free sample is about the same
    assert e_wall[0] < e_open[0] * (s_wall[0] / s_open[0]) * 1.2
    assert e_wall[0] > 0 and e_open[0] > 0


def test_p_s_never_exceeds_p_f_and_only_subsets_are_evaluated(bracket):
    p_f, p_s, _ = _bracket_ps(bracket, RobustnessParams(), 3)
    assert np.all(p_s <= p_f) and p_s.max() > 0 and np.any(p_s < p_f)
    only = np.arange(len(p_f)) % 3 == 0
    q_f, q_s, _ = _bracket_ps(bracket, RobustnessParams(), 3, only=only)
    np.testing.assert_array_equal(q_s[only], p_s[only])
    np.testing.assert_array_equal(q_f[only], p_f[only])
    assert np.isnan(q_s[~only]).all()


def test_a_ps_plan_ranks_by_p_s_records_both_and_its_noise_model(bracket):
    package = bracket[0]
    document = plan_grasps(package, GRIPPER, PlanParams(n=40, metric="ps"))
    assert document["parameters"]["metric"] == "ps"
    assert document["parameters"]["robustness"]["object_noise"] == "in_plane"
    assert document["parameters"]["clearance_margin"] == PlanParams().clearance_margin == 0.002
    grasps = [g for pose in document["poses"] for g in pose["grasps"]]
    assert grasps
    for pose in document["poses"]:
        p_s = [g["p_s"] for g in pose["grasps"]]
        assert p_s == sorted(p_s, reverse=True) and all(p > 0.01 for p in p_s)
    assert all(g["p_s"] <= g["p_f"] for g in grasps)
    pf_plan = plan_grasps(package, GRIPPER, PlanParams(n=40))
    assert pf_plan["parameters"]["robustness"]["object_noise"] == "isotropic"
    assert all(g["p_s"] is None for pose in pf_plan["poses"] for g in pose["grasps"])


@pytest.fixture(scope="module")
def bracket_file(tmp_path_factory, bracket):
    path = tmp_path_factory.mktemp("ps") / "bracket.ppgp"
    write_package(path, bracket[0])
    return path


def test_ps_same_seed_same_bytes_and_workers_do_not_matter(bracket_file, tmp_path):
    runs = (("a", []), ("b", ["--workers", "2"]), ("c", ["--seed", "1"]))
    for name, extra in runs:
        result = run_cli("plan", bracket_file, "--metric", "ps", "--n", "50", "--samples", "5",
                         "--min-prob", "0.2", *extra, "-o", tmp_path / f"{name}.json")
        assert result.exit_code == 0, result.stderr
    a, b, c = ((tmp_path / f"{k}.json").read_bytes() for k, _ in runs)
    assert a == b and a != c
    # more than one block of candidates: two workers computed the first two blocks at once
    assert json.loads(a)["candidates"]["antipodal"] > 2 * BLOCK


@pytest.mark.parametrize("args, fragment", [
    (["--clearance-margin", "-0.001"], "--clearance-margin"),
    (["--clearance-margin", "0.5"], "--clearance-margin"),
    (["--metric", "pq"], "--metric"),
])
def test_bad_metric_or_margin_give_one_line(bracket_file, tmp_path, args, fragment):
    assert_user_error(run_cli("plan", bracket_file, *args, "-o", tmp_path / "g.json"), fragment)
    assert not (tmp_path / "g.json").exists()


@pytest.mark.shared_parts
@pytest.mark.parametrize("metric", ["pf", "ps"])
def test_a_pose_the_margin_blocks_is_planned_without_it_and_says_so(metric, tmp_path):
    """ariac_gasket with its hole boxed (shared12's label, bbox) lying flat: a 2 mm margin
    blocks every candidate, so those poses are planned without it (``clearance_margin`` 0,
    with grasps); in its other poses the margin is kept and each grasp's sweep clears the
    masked part by it. A pose is waived only where its margin test says so."""
    made = run_cli("mask", shared_path("ariac_gasket"), "--units", "m", "--method", "bbox",
                   "--no-stand-check",
                   "--labels", REPO / "campaigns" / "labels" / "ariac_gasket.labels.json",
                   "-o", tmp_path / "gasket.ppgp")
    assert made.exit_code == 0, made.stderr
    package = read_package(tmp_path / "gasket.ppgp")
    params = PlanParams(n=20, metric=metric, min_prob=0.03, clearance_margin=0.002)  # sides: 0.036+
    looked = []  # candidates looked at, per pose, as the progress callback tells them
    document = plan_grasps(package, GRIPPER, params,
                           progress=lambda k, total: looked.__setitem__(-1, looked[-1] + k),
                           poses_done=lambda done, total: looked.append(0))
    candidates, _ = _candidates(package, GRIPPER, params, np.random.SeedSequence(0).spawn(4))
    assert looked[-1] == 0 and len(looked) == len(document["poses"]) + 1
    assert all(0 < k <= len(candidates.widths) for k in looked[:-1])  # a waived pose once
    strict = CollisionChecker(package.vertices, package.faces, GRIPPER, margin=0.002)
    kept = 0
    for pose in document["poses"]:
        assert pose["grasps"], pose["pose_id"]
        T = np.array(pose["T_table_part"])
        test = pose["margin_test"]
        if pose["clearance_margin"] < 0.002:  # at half the margin where that leaves a grasp
            assert test["with"] is None or test["without"] - test["with"] > MARGIN_COST
            assert (pose["clearance_margin"] == 0.001) == (test["half"] is not None)
            if test["with"] is None:  # the flat poses: the margin blocks every candidate
                _, _, frames, _ = strict.grasp_frames(candidates.centers, candidates.axes,
                                                      candidates.widths, T)
                assert not strict.check(frames, candidates.widths, T).free.any()
        else:
            assert test is None or test["without"] is None or (
                test["without"] - test["with"] <= MARGIN_COST)
            assert pose["clearance_margin"] == 0.002
            kept += 1
            widths = np.array([g["width"] for g in pose["grasps"]])
            frames = np.array([g["T_part_gripper"] for g in pose["grasps"]])
            assert strict.check(frames, widths, T).free.all()
    assert kept and kept < len(document["poses"])


@pytest.fixture(scope="module")
def pulley_package(tmp_path_factory):
    """ariac_pulley with its hub boxed (the catalogue's label, bbox): lying flat, its most
    robust grasps reach into the 8-15 mm web between rim and hub, 0.8-1.8 mm from the walls."""
    path = tmp_path_factory.mktemp("pulley") / "pulley.ppgp"
    made = run_cli("mask", shared_path("ariac_pulley"), "--units", "m", "--method", "bbox",
                   "--no-stand-check",
                   "--labels", REPO / "campaigns" / "labels" / "ariac_pulley.labels.json",
                   "-o", path)
    assert made.exit_code == 0, made.stderr
    return path, read_package(path)


@pytest.mark.shared_parts
def test_a_margin_that_costs_the_best_grasps_is_halved_at_every_tau(pulley_package, tmp_path):
    """The 2 mm margin leaves ariac_pulley's two flat poses only grasps far less robust than
    those it blocks (their fingers reach into the web 0.8-1.8 mm from the walls), so both are
    planned at half of it, 1 mm, with the most robust grasps that keep 1 mm: the grasps a
    1 mm plan gives where 1 mm costs nothing. The test depends on geometry and P_F only, so a
    plan made directly at tau = 0.5 halves the same poses and holds exactly the grasps of the
    tau = 0.01 plan above 0.5 (which walked every candidate)."""
    path, package = pulley_package
    params = PlanParams(n=1000, min_prob=0.1)  # more than either walk accepts
    document = plan_grasps(package, GRIPPER, params)
    strict, half = (CollisionChecker(package.vertices, package.faces, GRIPPER, margin=m)
                    for m in (0.002, 0.001))
    for pose in document["poses"]:
        test = pose["margin_test"]
        assert pose["clearance_margin"] == 0.001
        assert test["without"] - test["with"] > MARGIN_COST  # 0.60 / 0.44 and 0.68 / 0.40
        best = pose["grasps"][0]["p_f"]
        assert best == test["half"] > test["with"] + MARGIN_COST
        assert pose["counts"]["accepted"] < params.n
        widths = np.array([g["width"] for g in pose["grasps"]])
        frames = np.array([g["T_part_gripper"] for g in pose["grasps"]])
        T = np.array(pose["T_table_part"])
        assert half.check(frames, widths, T).free.all()
        assert not strict.check(frames[:1], widths[:1], T).free[0]  # the best is within 2 mm
    high = plan_grasps(package, GRIPPER, replace(params, tau=0.5))
    direct = plan_grasps(package, GRIPPER, replace(params, clearance_margin=0.001))
    kept = 0
    for low_pose, high_pose, direct_pose in zip(document["poses"], high["poses"],
                                                direct["poses"], strict=True):
        assert high_pose["clearance_margin"] == 0.001
        assert high_pose["margin_test"] == low_pose["margin_test"]
        above = sorted(g["candidate"] for g in low_pose["grasps"] if g["p_f"] > 0.5)
        assert above and sorted(g["candidate"] for g in high_pose["grasps"]) == above
        if direct_pose["clearance_margin"] == 0.001:  # where 1 mm costs it nothing
            kept += 1
            assert [(g["candidate"], g["p_f"]) for g in direct_pose["grasps"]] == [
                (g["candidate"], g["p_f"]) for g in low_pose["grasps"]]
    assert kept  # pose 0 (1 mm costs pose 1 0.12 of P_F, so a 1 mm plan halves it again)
    made = run_cli("plan", path, "--n", "100", "--min-prob", "0.1", "-o", tmp_path / "g.json")
    assert made.exit_code == 0, made.stderr
    assert ("clearance margin lowered the best P_F to 0.44 (0.60 or more without it), so this "
            "pose is planned at 1 mm (best 0.60)") in made.stderr


@pytest.fixture(scope="module")
def connector_package():
    """The built-in connector, unmasked, with its six stable poses: every pose's best P_S
    grasps are within 2 mm of the part."""
    part = load_part("builtin:connector")
    return build_package(part, mask_part(part, np.zeros(len(part.mesh.faces), bool), "delete"),
                         part_stable_poses(part))


def test_collisions_at_a_smaller_margin_are_those_of_a_fresh_check(connector_package):
    """_PoseCollisions answers a smaller margin from the plan's (checking again only what it
    cannot infer); its flags are exactly a checker's at that margin, whichever margin was asked
    first."""
    package = connector_package
    params = PlanParams()
    candidates, _ = _candidates(package, GRIPPER, params, np.random.SeedSequence(0).spawn(4))
    checkers = {m: CollisionChecker(package.vertices, package.faces, GRIPPER, margin=m)
                for m in (0.002, 0.001, 0.0)}
    pose = package.poses[0]
    blocks = range(-(-len(candidates.widths) // BLOCK))
    for order in ((0.0, 0.001), (0.001, 0.0)):
        collisions = _PoseCollisions(pose, candidates, checkers[0.002])
        for margin in order:
            for block in blocks:
                rows = slice(block * BLOCK, (block + 1) * BLOCK)
                _, _, frames, _ = checkers[margin].grasp_frames(
                    candidates.centers[rows], candidates.axes[rows], candidates.widths[rows],
                    pose.T_table_part)
                fresh = checkers[margin].check(frames, candidates.widths[rows],
                                               pose.T_table_part)
                got = collisions.block(block, checkers[margin])
                for name in FLAG_NAMES:
                    assert np.array_equal(getattr(got, name), getattr(fresh, name)), name
        freed = sum(int((collisions.block(b, checkers[0.0]).free
                         & ~collisions.block(b).free).sum()) for b in blocks)
        assert freed > 100  # the margin blocks many candidates that margin 0 frees


def test_a_ps_margin_test_decides_as_the_exhaustive_one_and_halves_to_a_half_plan(
        connector_package):
    """With P_S the margin test stops at the first block that beats the kept best by more than
    MARGIN_COST, so its ``without`` is a lower bound of the exhaustive best without the margin
    (a plan at margin 0 that keeps every grasp), and exact where the margin is kept. It decides
    as the exhaustive comparison would, and a pose it halves gets exactly the grasps (and P_S,
    from the same samples) of a plan made at half the margin where that plan keeps it."""
    package = connector_package
    plans = {m: plan_grasps(package, GRIPPER, PlanParams(n=100_000, tau=0.0, min_prob=0.0,
                                                         metric="ps", clearance_margin=m))
             for m in (0.002, 0.001, 0.0)}
    exhaustive = {p["pose_id"]: max(g["p_s"] for g in p["grasps"]) for p in plans[0.0]["poses"]}
    lower, kept = 0, 0
    for margin in (0.002, 0.001):
        for pose in plans[margin]["poses"]:
            test, best = pose["margin_test"], exhaustive[pose["pose_id"]]
            halved = pose["clearance_margin"] < margin
            assert halved == (best - test["with"] > MARGIN_COST)
            assert test["without"] <= best
            if halved:
                assert test["without"] - test["with"] > MARGIN_COST
                assert pose["clearance_margin"] == margin / 2
                assert test["half"] == max(g["p_s"] for g in pose["grasps"])
                lower += test["without"] < best
            else:
                assert test["without"] == best and test["half"] is None
                kept += 1
    assert lower and kept  # the shortcut was taken, and the exact case seen
    direct = {p["pose_id"]: p for p in plans[0.001]["poses"]}
    matched = 0
    for pose in plans[0.002]["poses"]:
        half = direct[pose["pose_id"]]
        if pose["clearance_margin"] == 0.001 and half["clearance_margin"] == 0.001:
            assert [(g["candidate"], g["p_s"]) for g in pose["grasps"]] == [
                (g["candidate"], g["p_s"]) for g in half["grasps"]]
            matched += 1
    assert matched
