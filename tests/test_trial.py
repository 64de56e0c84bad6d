"""The physics of one trial: the TRUE part body (coacd, cache, mass), settling, and run_trial.

Boxes are built with trimesh, written as STL and loaded through load_part like any part; the
coacd cache lives in a temporary folder. Grasps are built the way the planner builds them
(gripper_frames with the approach most aligned with the table's downward normal).
"""

from __future__ import annotations

import json
import math
import multiprocessing
import os
import pickle
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import pybullet as p
import pytest
import trimesh

import sim.body
from grippers import load_gripper
from planner.errors import PpgpError
from planner.jsonio import to_jsonable
from planner.owner.part import load_part
from planner.owner.stable_poses import compute_stable_poses
from planner.service.gripper_pose import approach_for_pose, gripper_frames
from sim.body import PartBody, load_part_body, prepare_part_body, read_manifest
from sim.perturbation import Perturbation, draw
from sim.trial import TrialSettings, pregrasp_scene, run_trial, settle_pose
from sim.trial_log import OUTCOMES
from tests.conftest import shared_path

FRANKA = load_gripper("franka_hand")
SETTINGS = TrialSettings()


def _export(mesh: trimesh.Trimesh, folder, name: str):
    path = folder / f"{name}.stl"
    mesh.export(path)
    return load_part(path, units="m")


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    return tmp_path_factory.mktemp("trial")


@pytest.fixture(scope="module")
def cache(folder):
    return folder / "cache"


@pytest.fixture(scope="module")
def box(folder):
    """A 40 x 40 x 80 mm box: part frame x is the 80 mm axis."""
    return _export(trimesh.creation.box([0.04, 0.04, 0.08]), folder, "box")


@pytest.fixture(scope="module")
def box_body(box, cache):
    return prepare_part_body(box, cache_dir=cache)


@pytest.fixture(scope="module")
def resting(box):
    """The box's most probable stable pose: lying on a 40 x 80 face."""
    pose = compute_stable_poses(box.mesh, center_mass=[0.0, 0.0, 0.0])[0]
    return np.array(pose.T_table_part)


def _grasp(center, axis, width, T_table_part, grasp_id=0) -> dict:
    """A grasp record as grasps.json holds it (JSON round trip: lists, not arrays)."""
    center = np.asarray(center, dtype=float)
    axis = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    approach, theta = approach_for_pose(axis[None], T_table_part)
    T = gripper_frames(center[None], axis[None], approach)[0]
    record = {"id": grasp_id, "center": center, "axis": axis, "width": float(width),
              "approach": approach[0], "theta": theta[0], "T_part_gripper": T,
              "contacts": np.stack([center - width / 2 * axis, center + width / 2 * axis]),
              "normals": np.stack([-axis, axis]), "p_f": 1.0}
    return json.loads(json.dumps(to_jsonable(record)))


def _down(T_table_part) -> np.ndarray:
    """The table's downward normal in the part frame."""
    return np.asarray(T_table_part)[:3, :3].T @ np.array([0.0, 0.0, -1.0])


def _across(T_table_part) -> np.ndarray:
    """The horizontal part-frame direction across the box (perpendicular to its long x)."""
    return np.cross(_down(T_table_part), [1.0, 0.0, 0.0])


def _trial(body, T, grasp, gripper=FRANKA, settings=SETTINGS, seed=0) -> dict:
    row = run_trial(body, gripper.to_dict() if hasattr(gripper, "to_dict") else gripper, 0,
                    T.tolist(), grasp, settings, seed)
    json.dumps(row, allow_nan=False)  # JSON-ready
    assert row["outcome"] in OUTCOMES
    return row


# ------------------------------------------------------------------------------ outcomes


def test_a_pose_settled_once_gives_the_row_a_trial_settling_itself_gives(box_body, resting):
    grasp = _grasp([0, 0, 0], _across(resting), 0.04, resting)
    alone = _trial(box_body, resting, grasp)
    settled = settle_pose(box_body, resting.tolist(), SETTINGS)
    given = run_trial(box_body, FRANKA.to_dict(), 0, resting.tolist(), grasp, SETTINGS, 0,
                      settled)
    alone.pop("wall_time"), given.pop("wall_time")
    assert given == alone and alone["outcome"] == "success"


def test_box_grasped_across_opposite_faces_from_above_is_lifted(box_body, resting):
    row = _trial(box_body, resting, _grasp([0, 0, 0], _across(resting), 0.04, resting))
    assert row["outcome"] == "success", row
    assert row["lift_height"] >= 0.08
    assert row["contacts_end"] >= 2 and not row["unstable"]
    assert row["penetration_pregrasp"] == 0.0
    assert row["closed_opening"] == pytest.approx(0.04, abs=0.001)  # squeezing the 40 mm box
    assert row["slip"] < 0.01  # PyBullet friction creeps a few mm per second of hold


def test_shake_tier_keeps_a_firm_grasp(box_body, resting):
    grasp = _grasp([0, 0, 0], _across(resting), 0.04, resting)
    calm = _trial(box_body, resting, grasp)
    shaken = _trial(box_body, resting, grasp, settings=TrialSettings(shake=True))
    assert shaken["outcome"] == "success"
    assert shaken["steps"] == calm["steps"] + SETTINGS.steps(SETTINGS.shake_time)


def test_a_finger_coming_down_through_the_part_is_an_approach_collision(box_body, resting):
    across = _across(resting)
    # centre 20 mm off along the closing axis: finger 1 (inner face 25 mm from the centre)
    # comes down 5 mm inside the box's side
    row = _trial(box_body, resting, _grasp(0.02 * across, across, 0.04, resting))
    assert row["outcome"] == "approach_collision_part", row
    assert row["closed_opening"] is None and row["lift_height"] == 0.0


def test_a_grasp_below_the_table_is_an_approach_collision_with_the_table(box_body, resting):
    # centre 3 mm above the table: the fingertips (9 mm below the centre) reach 6 mm into it
    centre = (0.02 - 0.003) * _down(resting)
    row = _trial(box_body, resting, _grasp(centre, _across(resting), 0.04, resting))
    assert row["outcome"] == "approach_collision_table", row
    assert row["penetration_pregrasp"] == 0.0  # the pre-grasp pose 10 cm up is clear


def test_penetration_at_the_pregrasp_pose_is_measured_and_stops_the_trial(box_body, resting):
    # approach from the side at table height: the 20 mm wide fingers already stand 7 mm deep
    # in the table at the pre-grasp pose
    x = np.array([1.0, 0.0, 0.0])
    axis = _across(resting)
    centre = 0.017 * _down(resting)
    grasp = _grasp(centre, axis, 0.04, resting)
    T = gripper_frames(centre[None], axis[None], x[None])[0]
    grasp["T_part_gripper"] = T.tolist()
    row = _trial(box_body, resting, grasp)
    assert row["outcome"] == "approach_collision_table", row
    assert row["penetration_pregrasp"] > 0.005
    assert row["steps"] == settle_pose(box_body, resting, SETTINGS)["steps"]  # no approach


def test_a_part_too_heavy_for_the_grip_force_drops(box, box_body, resting, cache):
    grasp = _grasp([0, 0, 0], _across(resting), 0.04, resting)
    # friction holds 2 * mu * F = 70 N with the Franka's 70 N: 7.1 kg; a 12 kg box slips out
    heavy = prepare_part_body(box, cache_dir=cache, density=12.0 / box.volume)
    assert heavy.mass == pytest.approx(12.0)
    row = _trial(heavy, resting, grasp)
    assert row["outcome"] == "dropped_in_lift", row
    assert row["lift_height"] < 0.01
    # the 0.154 kg box needs m g / (2 mu) = 1.5 N of grip: 0.75 N drops it, 3 N lifts it
    needed = box_body.mass * 9.81 / (2 * SETTINGS.mu)
    weak = dict(FRANKA.to_dict(), max_grip_force=0.5 * needed)
    firm = dict(FRANKA.to_dict(), max_grip_force=2.0 * needed)
    assert _trial(box_body, resting, grasp, gripper=weak)["outcome"] == "dropped_in_lift"
    assert _trial(box_body, resting, grasp, gripper=firm)["outcome"] == "success"


def test_a_part_wider_than_the_opening_misses_or_collides(box_body, resting):
    # along the 80 mm axis with the ABB YuMi (50 mm opening): the fingers come down on the box
    yumi = load_gripper("abb_yumi")
    row = _trial(box_body, resting, _grasp([0, 0, 0], [1.0, 0, 0], 0.08, resting), gripper=yumi)
    assert row["outcome"] in ("approach_collision_part", "missed"), row
    assert row["lift_height"] < 0.01


def test_closing_on_nothing_is_a_miss(box_body, resting):
    # a grasp 10 cm along the box's long axis, 6 cm beyond its end: the jaws close on air
    row = _trial(box_body, resting, _grasp([0.1, 0, 0], _across(resting), 0.04, resting))
    assert row["outcome"] == "missed", row
    assert row["closed_opening"] < 0.002 and row["contacts_end"] == 0


# ------------------------------------------------------------------------ reproducibility


def _row_in_child(args):
    body, gripper, T, grasp = args
    return run_trial(body, gripper, 3, T, grasp, TrialSettings(), 7)


def _strip(row: dict) -> dict:
    return {k: v for k, v in row.items() if k != "wall_time"}


def test_the_same_inputs_give_the_same_row_in_another_process(box_body, resting):
    grasp = _grasp([0.01, 0, 0], _across(resting), 0.04, resting)
    args = (box_body, FRANKA.to_dict(), resting.tolist(), grasp)
    here = [_row_in_child(args), _row_in_child(args)]
    with ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn")) as pool:
        there = list(pool.map(_row_in_child, [args, args]))
    assert here[0]["outcome"] == "success"
    assert _strip(here[0]) == _strip(here[1]) == _strip(there[0]) == _strip(there[1])
    assert here[0]["pose_id"] == 3 and here[0]["seed"] == 7 and here[0]["grasp_id"] == 0


def test_a_row_does_not_depend_on_the_trials_run_before_it_in_the_process(box, box_body,
                                                                          resting, cache):
    # the scene is rebuilt per trial (module docstring): a trial of another body (a 12 kg box
    # that drops) and another lift of this box in between, all from poses settled once as the
    # runner does, leave nothing behind that changes the row (keeping the bodies loaded and
    # resetting them did: docs/benchmarks.md, "Trials")
    heavy = prepare_part_body(box, cache_dir=cache, density=12.0 / box.volume)
    settled = {b: settle_pose(b, resting.tolist(), SETTINGS) for b in (box_body, heavy)}
    grasp = _grasp([0.01, 0, 0], _across(resting), 0.04, resting)
    other = _grasp([-0.015, 0, 0], _across(resting), 0.04, resting)

    def trial(body, g):
        return run_trial(body, FRANKA.to_dict(), 0, resting.tolist(), g, SETTINGS, 5,
                         settled[body])

    first = trial(box_body, grasp)
    assert trial(heavy, grasp)["outcome"] == "dropped_in_lift"
    assert trial(box_body, other)["outcome"] == "success"
    again = trial(box_body, grasp)
    assert first["outcome"] == "success" and _strip(again) == _strip(first)


def test_inputs_are_small_and_picklable(box_body):
    assert pickle.loads(pickle.dumps(box_body)) == box_body
    assert pickle.loads(pickle.dumps(SETTINGS)) == SETTINGS
    assert len(pickle.dumps(box_body)) < 1000
    assert TrialSettings(**SETTINGS.to_dict()) == SETTINGS


def test_the_seed_only_matters_with_a_perturbation(box_body, resting):
    grasp = _grasp([0, 0, 0], _across(resting), 0.04, resting)
    a, b = _trial(box_body, resting, grasp, seed=1), _trial(box_body, resting, grasp, seed=2)
    assert _strip(a) | {"seed": 0} == _strip(b) | {"seed": 0}
    assert a["gripper_dx"] == [0.0] * 3 and a["object_dyaw"] == 0.0 and a["mu"] == SETTINGS.mu
    c, d, e = (_trial(box_body, resting, grasp, settings=NOISY, seed=s) for s in (1, 2, 1))
    assert _strip(c) | {"seed": 0} != _strip(d) | {"seed": 0}
    assert _strip(c) == _strip(e)  # the same seed: the same perturbation and row
    assert c["gripper_dx"] == list(draw(NOISY, 1).gripper_dx) != d["gripper_dx"]
    assert c["mu"] == draw(NOISY, 1).mu != SETTINGS.mu


NOISY = TrialSettings(gripper_translation_sigma=0.003, gripper_rotation_sigma=0.05,
                      object_translation_sigma=0.005, object_rotation_sigma=0.1, mu_sigma=0.1)


def _angle(Ra, Rb) -> float:
    return math.acos(min(1.0, (np.trace(Ra.T @ Rb) - 1.0) / 2.0))


def test_the_executed_gripper_is_moved_by_the_drawn_perturbation(box_body, resting):
    grasp = _grasp([0, 0, 0], _across(resting), 0.04, resting)
    settled = settle_pose(box_body, resting, SETTINGS)
    T_rest = np.array(settled["T_table_part"])
    T_pg = np.array(grasp["T_part_gripper"])
    nominal = pregrasp_scene(box_body, FRANKA, settled, T_pg, draw(SETTINGS, 3), 0.04, SETTINGS)
    T_nominal = nominal.hand.pose()
    drawn = draw(NOISY, 3)
    scene = pregrasp_scene(box_body, FRANKA, settled, T_pg, drawn, 0.04, NOISY)
    T_world = scene.hand.pose()  # the gripper loaded at the pre-grasp, as PyBullet has it
    expected = T_rest @ drawn.gripper_pose(T_pg)
    expected[:3, 3] -= SETTINGS.approach_distance * expected[:3, 2]
    np.testing.assert_allclose(T_world, expected, atol=1e-6)
    # by the drawn amount: the rotation angle |dr|, and at the grasp centre the shift dx
    # (part frame, rotated into the world by the resting pose)
    turned = _angle(T_nominal[:3, :3], T_world[:3, :3])
    assert turned == pytest.approx(np.linalg.norm(drawn.gripper_dr), abs=1e-6) and turned > 0.01
    centre = T_world[:3, 3] + SETTINGS.approach_distance * T_world[:3, 2]
    centre0 = T_nominal[:3, 3] + SETTINGS.approach_distance * T_nominal[:3, 2]
    np.testing.assert_allclose(centre - centre0, T_rest[:3, :3] @ drawn.gripper_dx, atol=1e-6)


def test_a_resting_part_is_moved_in_the_plane_and_never_tilted(box_body, resting):
    grasp = _grasp([0, 0, 0], _across(resting), 0.04, resting)
    settled = settle_pose(box_body, resting, SETTINGS)
    T_rest = np.array(settled["T_table_part"])
    big = TrialSettings(object_translation_sigma=0.02, object_rotation_sigma=1.0)
    for seed in range(3):
        drawn = draw(big, seed)
        assert drawn.gripper_dx == (0.0, 0.0, 0.0) and abs(drawn.object_dyaw) > 0.05
        scene = pregrasp_scene(box_body, FRANKA, settled, np.array(grasp["T_part_gripper"]),
                               drawn, 0.04, big)
        for _ in range(120):  # half a second: it stays at rest where it was put
            scene.world.step()
        T = scene.world.pose(scene.part)
        # the table normal in the part frame is the settled one: no tilt
        np.testing.assert_allclose(T[:3, :3].T[:, 2], T_rest[:3, :3].T[:, 2], atol=1e-3)
        np.testing.assert_allclose(T[:3, 3] - T_rest[:3, 3],
                                   [drawn.object_dx, drawn.object_dy, 0.0], atol=5e-4)
        assert _angle(T_rest[:3, :3], T[:3, :3]) == pytest.approx(abs(drawn.object_dyaw),
                                                                  abs=2e-3)


def test_the_gripper_in_the_resting_part_frame_is_the_one_the_physics_executes(box_body,
                                                                               resting):
    """Perturbation.gripper_in_part (what P_S's verdict on a trial tests) is the executed
    gripper seen from the part as PyBullet holds both at the pre-grasp, for a row's recorded
    perturbation with gripper and object noise."""
    grasp = _grasp([0, 0, 0], _across(resting), 0.04, resting)
    settled = settle_pose(box_body, resting, SETTINGS)
    T_rest = np.array(settled["T_table_part"])
    T_pg = np.array(grasp["T_part_gripper"])
    both = TrialSettings(gripper_translation_sigma=0.004, gripper_rotation_sigma=0.1,
                         object_translation_sigma=0.01, object_rotation_sigma=0.3, mu_sigma=0.1)
    for seed in range(3):
        drawn = draw(both, seed)
        recorded = Perturbation.of_row(json.loads(json.dumps(drawn.row_fields())))
        assert recorded == drawn
        scene = pregrasp_scene(box_body, FRANKA, settled, T_pg, drawn, 0.04, both)
        T_hand = scene.hand.pose()
        T_hand[:3, 3] += both.approach_distance * T_hand[:3, 2]  # at the grasp
        seen = np.linalg.solve(scene.world.pose(scene.part), T_hand)
        np.testing.assert_allclose(recorded.gripper_in_part(T_rest, T_pg), seen, atol=1e-5)
        assert np.linalg.norm(seen[:3, 3] - T_pg[:3, 3]) > 1e-3  # it did move


def test_a_tug_of_k_0_is_no_tug(box_body, resting):
    grasp = _grasp([0.01, 0, 0], _across(resting), 0.04, resting)
    none = _trial(box_body, resting, grasp, settings=TrialSettings(tug_k=0.0))
    inert = TrialSettings(tug_k=0.0, tug_time=2.0, tug_angle=1.0, slip_limit=1e-9)
    assert _strip(_trial(box_body, resting, grasp, settings=inert)) == _strip(none)
    tugged = _trial(box_body, resting, grasp, settings=TrialSettings(tug_k=2.0))
    assert none["outcome"] == tugged["outcome"] == "success"
    assert tugged["steps"] == none["steps"] + 5 * SETTINGS.steps(SETTINGS.tug_time)
    assert tugged["slip_hold"] < SETTINGS.slip_limit


def test_a_tug_pulls_a_part_out_of_a_weak_grip(box, box_body, resting, cache):
    grasp = _grasp([0, 0, 0], _across(resting), 0.04, resting)
    # the 0.154 kg box needs m g / (2 mu) = 1.5 N to be held; 3 N holds its weight, not 3 times
    # its weight (the tilted tugs add their pull to gravity's)
    firm = dict(FRANKA.to_dict(), max_grip_force=2.0 * box_body.mass * 9.81 / (2 * SETTINGS.mu))
    assert _trial(box_body, resting, grasp, gripper=firm,
                  settings=TrialSettings(tug_k=0.0))["outcome"] == "success"
    row = _trial(box_body, resting, grasp, gripper=firm, settings=TrialSettings(tug_k=3.0))
    assert row["outcome"] in ("dropped_in_tug", "slipped"), row
    assert row["lift_height"] < 0.05 or row["slip_hold"] > SETTINGS.slip_limit


def test_bad_inputs_are_user_errors(box_body, resting):
    grasp = _grasp([0, 0, 0], _across(resting), 0.04, resting)
    with pytest.raises(PpgpError, match="T_part_gripper"):
        run_trial(box_body, FRANKA.to_dict(), 0, resting, dict(grasp, T_part_gripper=[[1]]),
                  SETTINGS, 0)
    with pytest.raises(PpgpError, match="solver_iterations"):
        TrialSettings(solver_iterations=0)
    missing = PartBody("/no/such/part.urdf", "x", 1.0, 1)
    with pytest.raises(PpgpError, match="prepare the part body again"):
        run_trial(missing, FRANKA.to_dict(), 0, resting, grasp, SETTINGS, 0)


# ------------------------------------------------------------------------------- settling


def test_a_box_in_a_stable_pose_stays_put(box_body, resting):
    settled = settle_pose(box_body, resting, SETTINGS)
    assert settled["rested"] and not settled["unstable"]
    assert settled["moved"] < 0.001 and settled["turned"] < 0.01
    assert settled["steps"] <= 30
    T = np.array(settled["T_table_part"])
    np.testing.assert_allclose(T[:3, :3], resting[:3, :3], atol=0.01)
    assert abs(T[2, 3] - 0.02) < 0.002  # the centre of mass 20 mm up (plus the 1 mm margin)


def _standing_tilted(degrees: float) -> np.ndarray:
    """The box standing on its 40 x 40 end, tilted by ``degrees``: long axis near vertical."""
    a = math.radians(90.0 - degrees)
    T = np.eye(4)
    T[:3, :3] = [[math.cos(a), 0, math.sin(a)], [0, 1, 0], [-math.sin(a), 0, math.cos(a)]]
    T[2, 3] = 0.06
    return T


def test_a_pose_that_cannot_hold_is_flagged_unstable_and_the_grasp_runs_from_where_it_fell(
        box_body, resting):
    # standing on its end tilted 35 degrees (past the 26.6 degree tipping angle): it falls over
    T = _standing_tilted(35.0)
    settled = settle_pose(box_body, T, SETTINGS)
    assert settled["rested"] and settled["unstable"]
    assert settled["turned"] > math.radians(45)
    fallen = np.array(settled["T_table_part"])
    assert fallen[2, 3] == pytest.approx(0.02, abs=0.002)  # lying on a long face now
    # the grasp is carried by the settled pose: across the fallen box, from above
    grasp = _grasp([0, 0, 0], np.cross(_down(fallen), [1.0, 0, 0]), 0.04, fallen)
    row = _trial(box_body, T, grasp)
    assert row["unstable"] and row["settle_turned"] == settled["turned"]
    assert row["outcome"] == "success", row


def test_a_part_that_never_comes_to_rest_is_an_unstable_pose(box_body):
    # the same fall, with too short a settling limit to see it end
    row = _trial(box_body, _standing_tilted(35.0),
                 _grasp([0, 0, 0], [0, 1.0, 0], 0.04, _standing_tilted(35.0)),
                 settings=TrialSettings(settle_time=0.2))
    assert row["outcome"] == "unstable_pose" and row["unstable"]
    assert row["steps"] == TrialSettings(settle_time=0.2).steps(0.2)


# ------------------------------------------------------------------------ the part body


def test_the_coacd_cache_is_reused_and_keyed_by_parameters(box, cache, monkeypatch):
    first = prepare_part_body(box, cache_dir=cache)
    entry = os.path.dirname(first.urdf_path)
    stamps = {f: os.stat(os.path.join(entry, f)).st_mtime_ns for f in os.listdir(entry)}

    def no_coacd(*args, **kwargs):
        raise AssertionError("coacd ran again")

    monkeypatch.setattr(sim.body, "_decompose", no_coacd)
    again = prepare_part_body(box, cache_dir=cache)
    assert again == first
    assert {f: os.stat(os.path.join(entry, f)).st_mtime_ns for f in os.listdir(entry)} == stamps
    manifest = read_manifest(first)
    assert manifest["part_sha256"] == box.sha256 and manifest["pieces"] == first.pieces
    assert manifest["format"] == "ppgp.part_body/1" and manifest["seed"] == 0
    monkeypatch.undo()
    coarse = prepare_part_body(box, cache_dir=cache, threshold=0.1)
    assert os.path.dirname(coarse.urdf_path) != entry
    assert read_manifest(coarse)["threshold"] == 0.1
    # the default folder comes from $PPGP_CACHE
    monkeypatch.setenv("PPGP_CACHE", str(cache))
    assert prepare_part_body(box) == first
    parent = os.path.dirname(entry)
    assert not [f for f in os.listdir(parent)  # no temporary folder (the entries' locks stay)
                if f.startswith(".") and os.path.isdir(os.path.join(parent, f))]


@pytest.mark.shared_parts
def test_a_closed_part_coacd_calls_self_intersecting_is_decomposed_as_it_is():
    """coacd's manifold check fails tm_octagonal_pocket_bracket (a closed volume) and its
    "auto" preprocess rebuilt it from a 50-cell voxel grid, whose pieces bulged 3.2 mm past
    its surface at threshold 0.02 (the planned grasps' fingers then hit them). Decomposed as it
    is (here at threshold 0.3: one piece, the convex hull, 0.57 mm out after the rebuild), the
    piece's vertices lie on the true surface; an open mesh still gets coacd's rebuild."""
    part = load_part(shared_path("tm_octagonal_pocket_bracket"), units="m")
    assert sim.body.preprocess_mode(part.mesh) == "off"
    outside = {}
    for mode in ("off", "auto"):
        pieces = sim.body._run_coacd(part.mesh.vertices, part.mesh.faces, 0.3, 0, mode)
        vertices = np.vstack([v for v, _ in pieces])
        outside[mode] = -trimesh.proximity.signed_distance(part.mesh, vertices).max()
    assert outside["off"] < 5e-5 and outside["auto"] > 3e-4, outside
    open_box = trimesh.creation.box((0.02, 0.02, 0.02))
    open_box.update_faces(np.arange(len(open_box.faces)) > 1)  # one side removed
    assert sim.body.preprocess_mode(open_box) == "auto"


@pytest.fixture(scope="module")
def cubes(folder, cache):
    """20 separate 10 mm cubes on a 5 x 4 grid (one part): 20 convex pieces."""
    boxes = []
    for i in range(5):
        for j in range(4):
            b = trimesh.creation.box([0.01, 0.01, 0.01])
            b.apply_translation([i * 0.02, j * 0.02 + 0.003 * i, 0.002 * j])
            boxes.append(b)
    part = _export(trimesh.util.concatenate(boxes), folder, "cubes")
    return part, prepare_part_body(part, cache_dir=cache)


def _loaded(body: PartBody, T=None):
    client = p.connect(p.DIRECT)
    uid = load_part_body(body, client, np.eye(4) if T is None else T)
    return client, uid


def test_more_than_16_pieces_are_all_loaded(cubes):
    part, body = cubes
    assert body.pieces >= 20
    client, uid = _loaded(body)
    try:
        probe = p.createMultiBody(0, p.createCollisionShape(p.GEOM_SPHERE, radius=0.001,
                                                            physicsClientId=client),
                                  physicsClientId=client)
        inside = []
        for cube in part.mesh.split(only_watertight=False):  # centres in the part frame
            p.resetBasePositionAndOrientation(probe, cube.bounds.mean(axis=0).tolist(),
                                              [0, 0, 0, 1], physicsClientId=client)
            points = p.getClosestPoints(probe, uid, 0.0, physicsClientId=client)
            inside.append(min((q[8] for q in points), default=1.0) < -0.001)  # centre inside
        assert len(inside) == 20 and all(inside)  # every cube is solid in PyBullet
    finally:
        p.disconnect(client)


@pytest.mark.parametrize("which", ["box", "cubes"])
def test_mass_and_inertia_in_pybullet_are_density_times_the_parts(which, box, box_body, cubes):
    part, body = (box, box_body) if which == "box" else cubes
    client, uid = _loaded(body)
    try:
        info = p.getDynamicsInfo(uid, -1, physicsClientId=client)
    finally:
        p.disconnect(client)
    density = 1200.0
    assert body.mass == pytest.approx(density * part.volume, rel=1e-12)
    assert info[0] == pytest.approx(density * part.volume, rel=1e-9)
    np.testing.assert_allclose(info[2], density * np.diag(part.inertia), rtol=1e-6)
    np.testing.assert_allclose(info[3], [0, 0, 0], atol=1e-12)  # inertial frame at the COM
    # principal axes: the URDF's inertial frame is the body frame (the rigid body reports its
    # inertial orientation as unset zeros, so the file is what can be checked)
    inertial = Path(body.urdf_path).read_text().split("<inertial>")[1].split("</inertial>")[0]
    assert '<origin xyz="0 0 0" rpy="0 0 0"/>' in inertial
    assert info[1] == SETTINGS.mu  # the part's friction is the effective one
    if which == "box":  # solid box: m (b^2 + c^2) / 12
        m = body.mass
        np.testing.assert_allclose(info[2], [m * 0.0032 / 12, m * 0.008 / 12, m * 0.008 / 12],
                                   rtol=1e-6)


# ------------------------------------------------------------- noise on a real part


PLAN_NOISE = {"samples": 25, "mu": 0.5, "sigma_object_translation": 0.005,
              "sigma_object_rotation": 0.1, "sigma_gripper_translation": 0.005,
              "sigma_gripper_rotation": 0.1, "sigma_mu": 0.1}
"""A plan's ``parameters.robustness`` at the planner's defaults (RobustnessParams)."""


def test_a_grasp_at_the_end_of_a_steel_bar_fails_more_often_under_noise_than_one_at_its_middle(
        box, cache, resting):
    """The 40 x 40 x 80 mm box in steel (1.02 kg) grasped across, at its middle and with the
    contacts 4 mm from its end, 12 trials each under a quarter of the plan's noise (tugs of
    2 m g on): the end grasp's small contact patches cannot hold the bar's weight turning about
    the jaw axis, and P_F, whose noisy closings miss the end face, ranks it low too."""
    from planner.service.rays import RayScene
    from planner.service.robustness import RobustnessParams, probability_force_closure
    from sim.perturbation import noise_settings
    from sim.simulate import trial_seed
    from sim.stats import wilson_interval

    steel = prepare_part_body(box, cache_dir=cache, density=8000.0)
    settings = TrialSettings(**{**SETTINGS.to_dict(),
                                **noise_settings("plan", PLAN_NOISE, SETTINGS.mu, 0.25)})
    assert settings.tug_k == 2.0
    settled = settle_pose(steel, resting.tolist(), settings)
    axis = _across(resting)
    centers = np.array([[0.0, 0.0, 0.0], [0.036, 0.0, 0.0]])
    p_f = probability_force_closure(RayScene(box.mesh.vertices, box.mesh.faces),
                                    np.zeros(len(box.mesh.faces), np.uint8), centers,
                                    np.repeat(axis[None], 2, axis=0), FRANKA.max_opening,
                                    RobustnessParams(), np.random.default_rng(0))
    assert p_f[0] >= 0.9 and p_f[1] <= 0.6, p_f  # measured 0.96 and 0.48

    def successes(grasp_id):
        grasp = _grasp(centers[grasp_id], axis, 0.04, resting, grasp_id)
        rows = [run_trial(steel, FRANKA.to_dict(), 0, resting.tolist(), grasp, settings,
                          trial_seed(0, 0, grasp_id, r), settled) for r in range(12)]
        return sum(row["outcome"] == "success" for row in rows)

    k_middle, k_end = successes(0), successes(1)
    middle, end = wilson_interval(k_middle, 12), wilson_interval(k_end, 12)
    # measured 11/12 [0.65, 0.99] against 3/12 [0.09, 0.53] (the end's failures: slipped, one
    # dropped in the tug): each rate lies outside the other's 95 % interval
    assert k_end / 12 < middle[0] and k_middle / 12 > end[1], (k_middle, k_end)


# --------------------------------------------------------- the finger drive and light parts


def test_the_drive_mass_never_outweighs_a_light_part_by_more_than_the_ratio():
    """The simulated finger: 70 N * (1/240 s) / (5 m/s) = 58 g on a heavy part, twice the
    part's mass on a light one, and never lighter than the 12 g finger itself."""
    from grippers import box_masses
    from sim.gripper_body import FINGER_SPEED_LIMIT, MAX_MASS_RATIO, drive_mass, finger_drive

    own = float(np.min(box_masses(FRANKA)[1:]))
    full = FRANKA.max_grip_force * SETTINGS.time_step / SETTINGS.flight_speed
    assert drive_mass(FRANKA, SETTINGS.time_step) == pytest.approx(full)
    assert drive_mass(FRANKA, SETTINGS.time_step, part_mass=1.0) == pytest.approx(full)
    assert drive_mass(FRANKA, SETTINGS.time_step, part_mass=0.02) == pytest.approx(
        MAX_MASS_RATIO * 0.02)
    assert drive_mass(FRANKA, SETTINGS.time_step, part_mass=0.001) == pytest.approx(own)
    # a capped drive gets the speed clamp, a full one PyBullet's own limit
    assert finger_drive(FRANKA, SETTINGS.time_step, SETTINGS.flight_speed, 1.0) == (
        pytest.approx(full), None)
    assert finger_drive(FRANKA, SETTINGS.time_step, SETTINGS.flight_speed, 0.02) == (
        pytest.approx(MAX_MASS_RATIO * 0.02), FINGER_SPEED_LIMIT)


@pytest.mark.shared_parts
def test_a_steel_dowel_pin_lying_flat_is_lifted_not_closed_through(tmp_path):
    """tm_dowel_pin (5.08 mm across, 2.2 g in steel) in its most probable pose, lying flat:
    the planner's grasps slide along the pads towards the fingertips, and the fingers squeeze
    the pin instead of closing through it (under the 58 g drive of a heavy part none of 24
    lifted, the fingers ending crossed; with the drive capped at twice the part's mass 23)."""
    from planner.owner.masking import mask_part
    from planner.owner.stable_poses import part_stable_poses
    from planner.owner.upload import build_package
    from planner.service.plan import PlanParams, plan_grasps
    part = load_part(shared_path("tm_dowel_pin"), units="mm")
    poses = part_stable_poses(part)
    package = build_package(part, mask_part(part, np.zeros(len(part.mesh.faces), bool),
                                            "delete"), poses)
    document = plan_grasps(package, FRANKA, PlanParams(n=6, min_prob=0.02))
    pose = max(document["poses"], key=lambda q: q["probability"])
    assert pose["grasps"] and all(g["slide"] > 0.0 for g in pose["grasps"])
    steel = prepare_part_body(part, cache_dir=tmp_path, density=7850.0)
    settled = settle_pose(steel, pose["T_table_part"], SETTINGS)
    rows = [run_trial(steel, FRANKA.to_dict(), pose["pose_id"], pose["T_table_part"], g,
                      SETTINGS, 0, settled) for g in pose["grasps"]]
    assert sum(r["outcome"] == "success" for r in rows) >= len(rows) - 1, \
        [r["outcome"] for r in rows]
    # the fingers stop on the pin (its coacd body), not through it
    assert min(r["closed_opening"] for r in rows) > 0.004
