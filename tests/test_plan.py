"""Algorithm 1 end to end on upload packages: what ``ppgp plan`` returns, checked by other means."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
import trimesh

from grippers import collision_boxes, load_gripper
from planner.coverage import coverage, mesh_diameter
from planner.owner.labels import make_labels
from planner.owner.masking import mask_part
from planner.owner.part import load_part
from planner.owner.stable_poses import compute_stable_poses
from planner.owner.surface_distance import SurfaceDistance
from planner.owner.upload import build_package
from planner.jsonio import dumps
from planner.package import UploadPackage, write_package
from planner.roles import ROLE_MASK, ROLE_PUBLIC
from planner.service.plan import PlanParams, plan_grasps
from planner.service.robustness import RobustnessParams
from tests.conftest import shared_param, shared_path
from tests.helpers import assert_user_error, run_cli

GRIPPER = load_gripper("franka_hand")
PARAMS = PlanParams(n=150)


def _package(spec, feature_or_mask, method):
    part = load_part(spec)
    if isinstance(feature_or_mask, str):
        private = make_labels(part, [{"kind": "feature", "name": feature_or_mask}]).private
    else:
        private = feature_or_mask(part)
    masked = mask_part(part, private, method)
    poses = compute_stable_poses(part.mesh, center_mass=[0.0, 0.0, 0.0])
    return part, build_package(part, masked, poses)


def _far_end(part):
    """(F,) bool: faces in the last quarter of the part's longest axis."""
    axis = int(np.argmax(part.mesh.extents))
    lo, hi = part.mesh.bounds[:, axis]
    return part.mesh.triangles_center[:, axis] > hi - (hi - lo) / 4


CASES = {
    "flange-delete": ("builtin:flange", "bolt_circle", "delete"),
    "flange-hull": ("builtin:flange", "bolt_circle", "hull"),
    "bracket-bbox": ("builtin:slotted_bracket", "slots", "bbox"),
    "l6-hull": (str(shared_path("gello_franka_l6")), _far_end, "hull"),
}


@pytest.fixture(scope="module",
                params=[shared_param(k) if k == "l6-hull" else k for k in sorted(CASES)])
def planned(request):
    _, package = _package(*CASES[request.param])
    return package, plan_grasps(package, GRIPPER, PARAMS)


def _all_grasps(document):
    for pose in document["poses"]:
        for grasp in pose["grasps"]:
            yield pose, grasp


def test_every_pose_returns_ranked_robust_grasps(planned):
    package, document = planned
    assert [p["pose_id"] for p in document["poses"]] == [p.id for p in package.poses]
    assert sum(len(p["grasps"]) for p in document["poses"]) > 0
    for pose in document["poses"]:
        p_f = [g["p_f"] for g in pose["grasps"]]
        assert len(p_f) <= PARAMS.n and len(p_f) == pose["counts"]["accepted"]
        assert all(p > PARAMS.tau for p in p_f) and p_f == sorted(p_f, reverse=True)
        assert [g["id"] for g in pose["grasps"]] == list(range(len(p_f)))
        centers = {tuple(g["center"]) + tuple(g["axis"]) for g in pose["grasps"]}
        assert len(centers) == len(p_f)  # distinct grasps


def test_grasp_frames_follow_the_documented_convention(planned):
    _, document = planned
    for pose, g in _all_grasps(document):
        T = np.array(g["T_part_gripper"])
        R = T[:3, :3]
        assert np.allclose(R.T @ R, np.eye(3), atol=1e-9) and np.linalg.det(R) > 0
        assert np.allclose(R[:, 1], g["axis"], atol=1e-9)
        assert np.allclose(R[:, 2], g["approach"], atol=1e-9)
        # the origin is the grasp centre, or behind it by the slide along the pads
        assert 0.0 <= g["slide"] <= GRIPPER.tip_slide
        assert np.allclose(T[:3, 3] + g["slide"] * R[:, 2], g["center"], atol=1e-12)
        assert 0 < g["width"] <= GRIPPER.max_opening
        down = np.array(pose["T_table_part"])[:3, :3].T @ [0, 0, -1]
        assert np.dot(g["approach"], down) >= -1e-9  # never from below the table


def test_contacts_lie_on_public_faces(planned):
    package, document = planned
    public = package.roles == ROLE_PUBLIC
    to_public = SurfaceDistance(package.vertices, package.faces[public])
    contacts = np.array([g["contacts"] for _, g in _all_grasps(document)]).reshape(-1, 3)
    assert to_public(contacts).max() < 1e-6
    # and the jaws meet front faces: outward normals against each jaw's motion along the axis
    for _, g in _all_grasps(document):
        n1, n2 = np.array(g["normals"])
        assert np.isclose(np.linalg.norm(n1), 1.0) and np.isclose(np.linalg.norm(n2), 1.0)
        assert n1 @ g["axis"] < 0 < n2 @ g["axis"]


def _gripper_meshes(grasp, opening, step):
    extents, transforms = collision_boxes(GRIPPER, opening)
    T = np.array(grasp["T_part_gripper"])
    back = np.eye(4)
    back[2, 3] = -step
    for size, box in zip(extents, transforms):
        yield trimesh.creation.box(extents=size, transform=T @ back @ box)


def test_no_returned_grasp_collides_checked_independently(planned):
    """Discrete back-off steps of 5 mm over 10 cm with trimesh's own collision manager, the
    table by box corners, and a box centre inside the solid, instead of the planner's swept
    boxes, fcl objects and ray parity."""
    package, document = planned
    mesh = trimesh.Trimesh(package.vertices, package.faces, process=False)
    manager = trimesh.collision.CollisionManager()
    manager.add_object("part", mesh)
    checked = 0
    for pose, g in list(_all_grasps(document))[::7][:40]:
        opening = min(g["width"] + PARAMS.clearance, GRIPPER.max_opening)
        T_table_part = np.array(pose["T_table_part"])
        for step in np.arange(0.0, PARAMS.backoff + 1e-9, 0.005):
            for box in _gripper_meshes(g, opening, step):
                assert not manager.in_collision_single(box), (pose["pose_id"], g["id"], step)
                on_table = trimesh.transform_points(box.vertices, T_table_part)
                assert on_table[:, 2].min() >= -1e-6
                if mesh.is_watertight:
                    assert not mesh.contains([box.centroid])[0]
        checked += 1
    assert checked > 0


def test_same_seed_same_bytes_and_workers_do_not_matter(tmp_path):
    _, package = _package("builtin:flange", "bolt_circle", "bbox")
    path = tmp_path / "p.ppgp"
    write_package(path, package)
    for name, extra in (("a", []), ("b", []), ("c", ["--workers", "2"]), ("d", ["--seed", "1"])):
        result = run_cli("plan", path, "--n", "100", *extra, "-o", tmp_path / f"{name}.json")
        assert result.exit_code == 0, result.stderr
    a, b, c, d = ((tmp_path / f"{k}.json").read_bytes() for k in "abcd")
    assert a == b == c
    assert a != d
    document = json.loads(a)
    assert document["format"] == "ppgp.grasps/1" and document["method"] == "bbox"
    assert document["poses"][0]["seconds"] is None


def _plan_top_pose(part, gripper, margin, n=10000):
    """The plan of the unmasked part's most probable pose."""
    poses = compute_stable_poses(part.mesh, center_mass=[0.0, 0.0, 0.0])
    package = build_package(part, mask_part(part, np.zeros(len(part.mesh.faces), bool),
                                            "delete"), poses)
    params = PlanParams(n=n, clearance_margin=margin, min_prob=poses[0].probability,
                        robustness=RobustnessParams(samples=5))
    return plan_grasps(package, gripper, params)["poses"][0]


def _lowest_points(pose, gripper, clearance, grow=0.0):
    """(k, 3) height (m) in the table frame of the lowest point of each grasp's palm, finger 1
    and finger 2 boxes, each grown by ``grow`` on every side; and (k, 2) each contact's
    distance behind the fingertips (m)."""
    T_table_part = np.array(pose["T_table_part"])
    heights, depths = [], []
    for g in pose["grasps"]:
        T = np.array(g["T_part_gripper"])
        extents, boxes = collision_boxes(gripper, min(g["width"] + clearance, gripper.max_opening))
        heights.append([trimesh.creation.box(extents=e + 2 * grow, transform=T_table_part @ T @ b)
                        .vertices[:, 2].min() for e, b in zip(extents, boxes)])
        local = (np.array(g["contacts"]) - T[:3, 3]) @ T[:3, :3]  # contacts in the gripper frame
        assert np.all(np.abs(local[:, 0]) <= gripper.finger_width / 2)
        depths.append(gripper.grasp_depth - local[:, 2])
    return np.array(heights), np.array(depths)


def test_a_thin_plate_lying_flat_is_grasped_near_the_fingertips_above_the_table(tmp_path):
    """A 60 x 40 x 5 mm plate: its edge contacts are at most 5 mm up, below franka's 9 mm grasp
    depth, so the contacts slide along the pads towards the fingertips, which come down onto
    the table plane and no lower (the clearance margin is kept from the part, not from the
    exact table). Without pads to slide along (pad_length 0) it has no grasp at all."""
    path = tmp_path / "plate.stl"
    trimesh.creation.box((0.060, 0.040, 0.005)).export(path)
    part = load_part(path, units="m")
    margin = 0.002
    pose = _plan_top_pose(part, GRIPPER, margin)
    assert np.allclose(np.array(pose["T_table_part"])[2, :3], [0, 0, 1])  # lying flat
    assert len(pose["grasps"]) >= 10
    heights, depths = _lowest_points(pose, GRIPPER, PARAMS.clearance)
    # slid no farther than needed: the fingertips on the table plane, not in it
    np.testing.assert_allclose(heights.min(axis=1), 0.0, atol=1e-9)
    # the contacts are on the pads (fingertip to pad_length behind it), below the plate's top
    assert depths.min() >= 0.0 and depths.max() <= min(GRIPPER.pad_length, 0.005)
    slides = np.array([g["slide"] for g in pose["grasps"]])
    np.testing.assert_allclose(slides, GRIPPER.grasp_depth - depths.mean(axis=1), atol=1e-9)
    fixed = replace(GRIPPER, pad_length=0.0)
    assert _plan_top_pose(part, fixed, margin)["grasps"] == []
    assert _plan_top_pose(part, fixed, 0.0)["grasps"] == []


def test_grasps_clear_of_the_table_do_not_move(tmp_path):
    """On a 30 mm tall block every grasp planned with the contacts held at the grasp depth is
    planned again, the same to the byte; the pads only add grasps low on the block, each slid
    just enough to clear the table."""
    path = tmp_path / "block.stl"
    trimesh.creation.box((0.060, 0.040, 0.030)).export(path)
    part = load_part(path, units="m")
    fixed = _plan_top_pose(part, replace(GRIPPER, pad_length=0.0), 0.0)
    slid = _plan_top_pose(part, GRIPPER, 0.0)
    assert np.allclose(np.array(slid["T_table_part"])[2, :3], [0, 0, 1])  # 30 mm tall
    assert len(slid["grasps"]) < 10000  # n cut neither plan short
    assert fixed["grasps"] and all(g["slide"] == 0.0 for g in fixed["grasps"])
    unmoved = [g for g in slid["grasps"] if g["slide"] == 0.0]
    assert (dumps([{k: v for k, v in g.items() if k != "id"} for g in unmoved])
            == dumps([{k: v for k, v in g.items() if k != "id"} for g in fixed["grasps"]]))
    moved = [g for g in slid["grasps"] if g["slide"] > 0.0]
    assert moved and len(slid["grasps"]) == len(fixed["grasps"]) + len(moved)
    grown, _ = _lowest_points({**slid, "grasps": moved}, GRIPPER, PARAMS.clearance)
    np.testing.assert_allclose(grown.min(axis=1), 0.0, atol=1e-9)  # onto the table, no higher


def _roles_package(part, private, poses):
    """A package of the true mesh whose private faces are mask faces (same geometry for every
    label, so nested labels give nested public surfaces)."""
    roles = np.where(private, ROLE_MASK, ROLE_PUBLIC).astype(np.uint8)
    base = build_package(part, mask_part(part, np.zeros(len(private), bool), "delete"), poses)
    return UploadPackage(vertices=base.vertices, faces=base.faces, roles=roles, poses=base.poses,
                         T_file_part=base.T_file_part, scale_to_m=base.scale_to_m,
                         units=base.units, method="delete", part_sha256=base.part_sha256)


def test_nested_masks_give_nested_grasp_sets_and_non_increasing_coverage():
    """Paper IV-B: with n above the candidate count every candidate is evaluated, so nested
    private zones give nested planned sets and coverage of a fixed set cannot grow. Noise-free
    P_F makes each candidate's verdict independent of its place in the shuffle."""
    part = load_part("builtin:slotted_bracket")
    poses = compute_stable_poses(part.mesh, center_mass=[0.0, 0.0, 0.0])
    axis = int(np.argmax(part.mesh.extents))
    x = part.mesh.triangles_center[:, axis]
    lo, hi = part.mesh.bounds[:, axis]
    zones = [x < lo + f * (hi - lo) for f in (0.0, 0.2, 0.45, 0.7)]
    exact = RobustnessParams(samples=1, sigma_object_translation=0.0, sigma_object_rotation=0.0,
                             sigma_gripper_translation=0.0, sigma_gripper_rotation=0.0,
                             sigma_mu=0.0)
    params = PlanParams(n=10**7, tau=0.5, min_prob=0.2, robustness=exact)
    sets, documents = [], []
    for zone in zones:
        document = plan_grasps(_roles_package(part, zone, poses), GRIPPER, params)
        pose = document["poses"][0]
        assert pose["counts"]["evaluated"] == document["candidates"]["antipodal"]
        sets.append({tuple(np.round(g["center"] + g["axis"], 9)) for g in pose["grasps"]})
        documents.append(pose["grasps"])
    for larger, smaller in zip(sets, sets[1:]):
        assert smaller <= larger
    assert len(sets[-1]) < len(sets[0])
    reference = documents[0]
    ex, eu = (np.array([g[k] for g in reference]) for k in ("center", "axis"))
    lam = 1.0 / mesh_diameter(part.mesh.vertices)
    alphas = []
    for grasps in documents:
        gx = np.array([g["center"] for g in grasps]).reshape(-1, 3)
        gu = np.array([g["axis"] for g in grasps]).reshape(-1, 3)
        alphas.append(coverage(gx, gu, ex, eu, lam))
    assert alphas[0] == pytest.approx(1.0)
    assert all(b <= a + 1e-12 for a, b in zip(alphas, alphas[1:]))


@pytest.mark.parametrize("args, fragment", [
    (["--tau", "1.5"], "--tau"),
    (["--tau", "-0.1"], "--tau"),
    (["--eps", "0"], "--eps"),
    (["--eps", "-1"], "--eps"),
    (["--n", "0"], "--n"),
    (["--gripper", "nonesuch"], "nonesuch"),
    (["--samples", "0"], "samples"),
    (["--workers", "0"], "--workers"),
])
def test_bad_parameters_give_one_line(tmp_path, args, fragment):
    _, package = _package("builtin:flange", "bolt_circle", "delete")
    path = tmp_path / "p.ppgp"
    write_package(path, package)
    assert_user_error(run_cli("plan", path, *args, "-o", tmp_path / "g.json"), fragment)
    assert not (tmp_path / "g.json").exists()


def test_an_invalid_package_is_refused_with_one_line(tmp_path):
    bad = tmp_path / "bad.ppgp"
    bad.write_bytes(b"PK\x03\x04 not really a zip")
    assert_user_error(run_cli("plan", bad, "-o", tmp_path / "g.json"), "bad.ppgp")
    assert_user_error(run_cli("plan", tmp_path / "missing.ppgp", "-o", tmp_path / "g.json"),
                      "missing.ppgp")
