"""Gripper poses and collision checks on real geometry (boxes, built-in parts, gripper presets)."""

from __future__ import annotations

from functools import lru_cache

import fcl
import numpy as np
import pytest
import trimesh

from grippers import box_corners, collision_boxes, fcl_collision_objects, load_gripper
from planner.errors import PpgpError
from planner.owner.part import load_part
from planner.owner.stable_poses import compute_stable_poses
from planner.service.collision import FLAG_NAMES, CollisionChecker, points_inside
from planner.service.gripper_pose import (
    approach_for_pose,
    approach_from_theta,
    down_in_part,
    gripper_frames,
    theta_of_approach,
)

GRIPPERS = ("franka_hand", "robotiq_2f85")
BOX = (0.04, 0.06, 0.08)
# the box standing on its 40 x 60 mm face: part z up, bottom face on the table
STANDING = np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, BOX[2] / 2], [0, 0, 0, 1]], float)
DOWN = np.array([0.0, 0.0, -1.0])


def box_mesh(extents=BOX, center=(0.0, 0.0, 0.0)) -> trimesh.Trimesh:
    mesh = trimesh.creation.box(extents=extents)
    mesh.apply_translation(center)
    return mesh


def top_grasp(center=(0.0, 0.0, 0.0)) -> np.ndarray:
    """(1, 4, 4): grasp axis along part x, approach straight down (part -z) at ``center``."""
    return gripper_frames(np.array([center]), np.array([[1.0, 0, 0]]), np.array([DOWN]))


def check(mesh, gripper, T, widths, T_table_part, **kwargs):
    checker = CollisionChecker(mesh.vertices, mesh.faces, load_gripper(gripper), **kwargs)
    return checker.check(T, np.atleast_1d(widths), T_table_part)


def only_flag(result, name):
    """The single grasp of ``result`` failed exactly the test ``name`` ("free" for none)."""
    counts = result.counts()
    assert counts[name] == 1 and sum(counts.values()) == 1, counts


# ---------------------------------------------------------------- gripper poses


def test_flat_box_horizontal_axis_approaches_straight_down():
    pose = compute_stable_poses(box_mesh())[0]  # the most probable: lying on a 60 x 80 face
    d = down_in_part(pose.T_table_part)
    assert np.allclose(np.abs(d), [1, 0, 0], atol=1e-9)  # the 40 mm axis is vertical
    axes = np.array([[0, 1, 0], [0, 0, 1], [0, 0.6, -0.8]], float)  # horizontal
    w, theta = approach_for_pose(axes, pose.T_table_part)
    assert np.allclose(w, d, atol=1e-12)
    assert np.allclose(approach_from_theta(axes, theta), w, atol=1e-12)
    table_w = w @ pose.T_table_part[:3, :3].T
    assert np.allclose(table_w, DOWN, atol=1e-12)


def test_tilted_axis_approach_is_best_aligned_perpendicular():
    rng = np.random.default_rng(3)
    pose = compute_stable_poses(box_mesh())[0]
    d = down_in_part(pose.T_table_part)
    axes = rng.normal(size=(200, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    w, theta = approach_for_pose(axes, pose.T_table_part)
    assert np.allclose(np.sum(w * axes, axis=1), 0, atol=1e-12)
    assert np.allclose(np.linalg.norm(w, axis=1), 1)
    # no angle about the axis does better than the closed form
    grid = np.linspace(-np.pi, np.pi, 721)
    best = np.max([approach_from_theta(axes, np.full(200, g)) @ d for g in grid], axis=0)
    assert np.all(w @ d >= best - 1e-12)
    assert np.allclose(w @ d, np.sqrt(1 - (axes @ d) ** 2))


def test_vertical_axis_gives_horizontal_reference_approach():
    pose = compute_stable_poses(box_mesh())[0]
    d = down_in_part(pose.T_table_part)
    axes = np.array([d, -d, d + [0, 1e-11, 0]])
    w, theta = approach_for_pose(axes, pose.T_table_part)
    assert np.allclose(w @ d, 0, atol=1e-9)  # horizontal
    assert np.allclose(theta, 0)  # the documented deterministic choice: the reference a
    assert np.allclose(np.sum(w * axes, axis=1), 0, atol=1e-9)


def test_theta_round_trip_and_dexnet_convention():
    rng = np.random.default_rng(0)
    axes = rng.normal(size=(500, 3))
    axes[:3] = [[0, 0, 1], [0, 0, -1], [1, 0, 0]]  # poles and an axis in the reference plane
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    theta = rng.uniform(-np.pi, np.pi, 500)
    w = approach_from_theta(axes, theta)
    assert np.allclose(np.sum(w * axes, axis=1), 0, atol=1e-12)
    assert np.allclose(np.linalg.norm(w, axis=1), 1)
    assert np.allclose(theta_of_approach(axes, w), theta, atol=1e-9)
    # Dex-Net 1.0: unrotated_full_axis (x0, u, x0 x u) times R_y(theta); approach = column 0
    for u, t, wi in zip(axes, theta, w):
        x0 = np.array([u[1], -u[0], 0.0]) if np.hypot(u[0], u[1]) > 0 else np.array([1.0, 0, 0])
        x0 /= np.linalg.norm(x0)
        R = np.c_[x0, u, np.cross(x0, u)]
        R_y = np.array([[np.cos(t), 0, np.sin(t)], [0, 1, 0], [-np.sin(t), 0, np.cos(t)]])
        assert np.allclose((R @ R_y)[:, 0], wi, atol=1e-12)


def test_gripper_frames_are_rigid_with_y_axis_z_approach():
    rng = np.random.default_rng(1)
    axes = rng.normal(size=(300, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    centers = rng.uniform(-0.1, 0.1, (300, 3))
    w, _ = approach_for_pose(axes, compute_stable_poses(box_mesh())[1].T_table_part)
    T = gripper_frames(centers, axes, w)
    R = T[:, :3, :3]
    assert np.allclose(np.einsum("nji,njk->nik", R, R), np.eye(3), atol=1e-12)
    assert np.allclose(np.linalg.det(R), 1)
    assert np.allclose(R[:, :, 1], axes) and np.allclose(R[:, :, 2], w, atol=1e-12)
    assert np.allclose(R[:, :, 0], np.cross(axes, w))
    assert np.allclose(T[:, :3, 3], centers) and np.allclose(T[:, 3], [0, 0, 0, 1])


# ---------------------------------------------------------------- collision, built cases


def clear_top_centre(gripper: str) -> tuple[float, float, float]:
    """Mid-height, or as little above it as lets the palm clear the box's top by 2 mm."""
    g = load_gripper(gripper)
    return (0.0, 0.0, max(0.0, BOX[2] / 2 - (g.finger_length - g.grasp_depth) + 0.002))


@pytest.mark.parametrize("gripper", GRIPPERS)
def test_top_grasp_across_40mm_faces_is_free(gripper):
    # width 40 mm + clearance 10 mm = 50 mm opening; the fingers stand 5 mm off the faces
    centre = clear_top_centre(gripper)
    assert gripper != "franka_hand" or centre[2] == 0.0  # the Franka hand grasps at mid-height
    only_flag(check(box_mesh(), gripper, top_grasp(centre), 0.04, STANDING), "free")
    # without the clearance a jaw 0.1 mm narrower than the box cuts 50 micrometres into it
    tight = check(box_mesh(), gripper, top_grasp(centre), 0.0399, STANDING, clearance=0.0)
    only_flag(tight, "mesh_collision")


def test_palm_hitting_the_top_is_mesh_collision():
    # the Robotiq's palm is 36 mm above the grasp centre: at mid-height it cuts the box's top
    only_flag(check(box_mesh(), "robotiq_2f85", top_grasp(), 0.04, STANDING), "mesh_collision")


@pytest.mark.parametrize("gripper", GRIPPERS)
def test_box_wider_than_the_opening_collides_with_mesh(gripper):
    wide = box_mesh((0.06, 0.06, 0.08))
    result = check(wide, gripper, top_grasp(clear_top_centre(gripper)), 0.04, STANDING)
    only_flag(result, "mesh_collision")


@pytest.mark.parametrize("gripper", GRIPPERS)
def test_fingers_below_table_is_table_collision(gripper):
    low_box = box_mesh((0.04, 0.06, 0.03))  # 30 mm high: the palm stays above its top
    T_table_part = STANDING.copy()
    T_table_part[2, 3] = 0.015
    centre = (0.0, 0.0, 0.005 - 0.015)  # 5 mm above the table; the tips 4-14 mm below it
    assert load_gripper(gripper).grasp_depth > 0.005
    only_flag(check(low_box, gripper, top_grasp(centre), 0.04, T_table_part), "table_collision")
    T_table_part[2, 3] += 0.02  # the same grasp with the part 2 cm higher clears the table
    only_flag(check(low_box, gripper, top_grasp(centre), 0.04, T_table_part), "free")


@pytest.mark.parametrize("gripper", GRIPPERS)
def test_gripper_inside_a_solid_is_caught_by_the_inside_test(gripper):
    cube = box_mesh((0.3, 0.3, 0.3))
    T_table_part = STANDING.copy()
    T_table_part[2, 3] = 0.15
    result = check(cube, gripper, top_grasp(), 0.02, T_table_part, backoff=0.0)
    only_flag(result, "inside")
    assert result.fcl_queries == 0
    # fcl alone sees nothing: no box crosses the cube's surface
    bvh = fcl.BVHModel()
    bvh.beginModel(len(cube.vertices), len(cube.faces))
    bvh.addSubModel(np.asarray(cube.vertices), np.asarray(cube.faces))
    bvh.endModel()
    mesh_obj = fcl.CollisionObject(bvh, fcl.Transform())
    g = load_gripper(gripper)
    boxes = fcl_collision_objects(*collision_boxes(g, 0.03), top_grasp()[0])
    assert not any(fcl.collide(b, mesh_obj, fcl.CollisionRequest()) for b in boxes)


@pytest.mark.parametrize("gripper", GRIPPERS)
def test_swept_approach_hits_plate_above_the_grasp(gripper):
    g = load_gripper(gripper)
    centre = clear_top_centre(gripper)
    # the palm's back face at the grasp pose, above the part origin (the grasp approaches down)
    palm_top = centre[2] + g.finger_length - g.grasp_depth + g.palm_size[2]
    plate = box_mesh((0.1, 0.1, 0.005), (0.0, 0.0, palm_top + 0.025 + 0.0025))  # 25-30 mm up
    scene = trimesh.util.concatenate([box_mesh(), plate])
    for backoff, flag in ((0.10, "mesh_collision"), (0.03, "mesh_collision"), (0.02, "free"),
                          (0.0, "free")):
        result = check(scene, gripper, top_grasp(centre), 0.04, STANDING, backoff=backoff)
        only_flag(result, flag)


def test_too_wide_and_from_below():
    g = load_gripper("franka_hand")
    T = np.repeat(top_grasp(), 3, axis=0)
    T[2, :3, 1:3] *= -1  # rotated half a turn about x: approaching from below
    widths = np.array([g.max_opening + 1e-4, g.max_opening - 1e-3, 0.04])
    result = check(box_mesh((0.02, 0.06, 0.08)), "franka_hand", T, widths, STANDING)
    assert result.too_wide.tolist() == [True, False, False]
    assert result.from_below.tolist() == [False, False, True]
    assert result.free.tolist() == [False, True, False]  # opening clipped to max_opening


def test_open_mesh_inside_rule_majority_of_three_rays():
    mesh = box_mesh()
    top = mesh.face_normals[:, 2] > 0.5
    open_box = trimesh.Trimesh(mesh.vertices, mesh.faces[~top], process=False)
    points = np.array([[0, 0, 0], [0, 0, 0.035], [0.03, 0, 0], [0, 0, 0.05]], float)
    assert points_inside(mesh, points).tolist() == [True, True, False, False]
    # the open top lets one ray of three escape from near it: still a majority
    assert points_inside(open_box, points[:2]).tolist() == [True, True]


# ---------------------------------------------------------------- against a discrete approach


def surface_grasps(mesh: trimesh.Trimesh, n: int, max_width: float, seed: int):
    """Grasps across the part: a surface point and the far side along its inward normal."""
    points, face = trimesh.sample.sample_surface(mesh, 4 * n, seed=seed)
    inward = -mesh.face_normals[face]
    far, ray, _ = mesh.ray.intersects_location(points + 1e-6 * inward, inward,
                                               multiple_hits=False)
    width = np.linalg.norm(far - points[ray], axis=1)
    keep = np.flatnonzero((width > 1e-3) & (width < max_width))[:n]
    return (far[keep] + points[ray[keep]]) / 2, inward[ray[keep]], width[keep]


def discrete_check(mesh, gripper, T, widths, T_table_part, clearance=0.01):
    """21 poses backed off 0 to 10 cm in 5 mm steps; unswept boxes, fcl + trimesh contains."""
    bvh = fcl.BVHModel()
    bvh.beginModel(len(mesh.vertices), len(mesh.faces))
    bvh.addSubModel(np.asarray(mesh.vertices), np.asarray(mesh.faces))
    bvh.endModel()
    mesh_obj = fcl.CollisionObject(bvh, fcl.Transform())
    request = fcl.CollisionRequest()
    table = np.zeros(len(T), dtype=bool)
    hits = np.zeros(len(T), dtype=bool)
    for i, (Ti, width) in enumerate(zip(T, widths)):
        extents, transforms = collision_boxes(gripper, min(width + clearance, gripper.max_opening))
        for step in np.arange(21) * 0.005:
            back = Ti.copy()
            back[:3, 3] -= step * Ti[:3, 2]
            corners = box_corners(extents, back @ transforms)
            table[i] |= (corners @ T_table_part[2, :3] + T_table_part[2, 3]).min() < -1e-6
            boxes = fcl_collision_objects(extents, transforms, back)
            hits[i] |= any(fcl.collide(b, mesh_obj, request) for b in boxes)
            hits[i] |= mesh.contains((back @ transforms)[:, :3, 3]).any()
    return table, hits


@lru_cache(maxsize=None)
def _part(name):
    return load_part(f"builtin:{name}")


@pytest.mark.parametrize("name, gripper", [("hydraulic_block", "franka_hand"),
                                           ("flange", "robotiq_2f85")])
def test_swept_boxes_agree_with_discrete_backoff(name, gripper):
    mesh = _part(name).mesh
    g = load_gripper(gripper)
    pose = compute_stable_poses(mesh)[0]
    centers, axes, widths = surface_grasps(mesh, 250, g.max_opening, seed=7)
    rng = np.random.default_rng(7)  # and some poses anywhere near the part
    centers = np.r_[centers, rng.uniform(mesh.bounds[0] - 0.02, mesh.bounds[1] + 0.02, (50, 3))]
    random_axes = rng.normal(size=(50, 3))
    axes = np.r_[axes, random_axes / np.linalg.norm(random_axes, axis=1, keepdims=True)]
    widths = np.r_[widths, rng.uniform(0, g.max_opening, 50)]
    T = gripper_frames(centers, axes, approach_for_pose(axes, pose.T_table_part)[0])

    table, hits = discrete_check(mesh, g, T, widths, pose.T_table_part)
    checker = CollisionChecker(mesh.vertices, mesh.faces, g)
    result = checker.check(T, widths, pose.T_table_part)
    assert np.array_equal(result.table_collision, table)
    lifted = pose.T_table_part.copy()
    lifted[2, 3] += 1.0  # no table in reach: every grasp goes on to the mesh tests
    swept = checker.check(T, widths, lifted)
    assert np.array_equal(swept.inside | swept.mesh_collision, hits)
    for flags in (hits, table):  # both outcomes well exercised
        assert min(np.count_nonzero(flags), np.count_nonzero(~flags)) >= 20
    assert np.array_equal(result.free, ~table & ~hits)


def test_rejection_counts_add_up():
    mesh = _part("hydraulic_block").mesh
    g = load_gripper("franka_hand")
    pose = compute_stable_poses(mesh)[0]
    rng = np.random.default_rng(11)
    n = 2000
    axes = rng.normal(size=(n, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    w, _ = approach_for_pose(axes, pose.T_table_part)
    w[:100] *= -1  # upward approaches
    T = gripper_frames(rng.uniform(mesh.bounds[0], mesh.bounds[1], (n, 3)), axes, w)
    widths = rng.uniform(0, 1.1 * g.max_opening, n)
    result = CollisionChecker(mesh.vertices, mesh.faces, g).check(T, widths, pose.T_table_part)
    flags = np.array([getattr(result, name) for name in FLAG_NAMES])
    assert flags.sum(axis=0).max() <= 1  # exclusive
    counts = result.counts()
    assert sum(counts.values()) == n
    assert np.array_equal(result.free, ~flags.any(axis=0))
    assert counts["from_below"] == np.count_nonzero(~result.too_wide[:100])
    assert counts["too_wide"] == np.count_nonzero(widths > g.max_opening)
    assert all(counts[k] > 0 for k in ("too_wide", "table_collision", "mesh_collision", "free"))


@pytest.mark.parametrize("depth, margin, collides", [
    (5e-5, 0.0, True),     # an exact test sees a 50 um graze
    (5e-5, 1e-4, False),   # a 0.1 mm margin lets it pass
    (5e-4, 1e-4, True),    # 0.5 mm into a finger is a collision either way
    (-5e-5, 0.0, False),   # 50 um clear
])
def test_box_margin_is_how_deep_the_mesh_may_reach_into_a_box(depth, margin, collides):
    """A slab in front of the fingertips (gripper frame = part frame, approach +z) whose near
    face lies ``depth`` inside the finger boxes: only the fingers can touch it."""
    hand = load_gripper("franka_hand")
    extents, transforms = collision_boxes(hand, hand.max_opening, sweep=0.0)
    tip = (transforms[1:, 2, 3] + extents[1:, 2] / 2).max()  # fingertips: largest z
    slab = box_mesh((0.3, 0.3, 0.01), (0.0, 0.0, tip - depth + 0.005))
    checker = CollisionChecker(slab.vertices, slab.faces, hand, backoff=0.0, clearance=0.0,
                               box_margin=margin)
    result = checker.check(np.eye(4)[None], np.array([hand.max_opening]), None)
    assert not result.inside[0]
    assert bool(result.mesh_collision[0]) == collides


@pytest.mark.parametrize("margin, collides", [(0.0, False), (0.0004, False), (0.001, True),
                                              (0.002, True)])
def test_the_margin_grows_the_whole_box_not_only_its_edges(margin, collides):
    """A 1 mm cube 0.5 mm off the middle of finger 2's outer face (gripper frame = part frame):
    a margin above 0.5 mm reaches it through the grown face, far from any of the box's edges,
    so only the grown box itself (not the edge rays) can find it."""
    hand = load_gripper("franka_hand")
    extents, transforms = collision_boxes(hand, hand.max_opening, sweep=0.0)
    centre, size = transforms[2, :3, 3], extents[2]
    outer = centre[1] + size[1] / 2
    assert outer > 0 and size.min() > 0.005  # finger 2 is the +y one; the cube is far from edges
    cube = box_mesh((0.001, 0.001, 0.001), (centre[0], outer + 0.001, centre[2]))
    checker = CollisionChecker(cube.vertices, cube.faces, hand, backoff=0.0, clearance=0.0,
                               margin=margin)
    result = checker.check(np.eye(4)[None], np.array([hand.max_opening]), None)
    assert not result.inside[0]
    assert bool(result.mesh_collision[0]) == collides


def test_a_box_margin_wider_than_a_box_is_refused():
    hand = load_gripper("franka_hand")
    with pytest.raises(PpgpError, match="box_margin"):
        CollisionChecker(*_unit_cube(), hand, box_margin=0.05)


def _unit_cube():
    cube = box_mesh((0.05, 0.05, 0.05))
    return cube.vertices, cube.faces
