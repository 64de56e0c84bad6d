"""Stable poses: analytic answers, rest transforms, agreement with trimesh, ordering, errors."""

from __future__ import annotations

import dataclasses
from functools import lru_cache

import numpy as np
import pytest
import trimesh

from planner.errors import PpgpError
from planner.owner import stable_poses as sp
from planner.owner.pose_file import PoseEstimate
from planner.owner.stable_poses import StablePose, compute_stable_poses
from planner.owner.builtin import BUILTIN_NAMES
from planner.owner.part import load_part
from tests.conftest import SHARED_NAMES, shared_param, shared_path, shared_row


# ---------------------------------------------------------------- independent reference formulas


def rect_on_axis(a: float, b: float, d: float) -> float:
    """Solid angle of an a x b rectangle seen from distance d on its axis."""
    return 4.0 * np.arcsin(a * b / np.sqrt((a * a + 4 * d * d) * (b * b + 4 * d * d)))


def rect_off_axis(x0: float, x1: float, y0: float, y1: float, d: float) -> float:
    """Solid angle of the rectangle [x0, x1] x [y0, y1] in z = 0 seen from (0, 0, d).

    Inclusion-exclusion over corners of F(x, y), the solid angle of [0, x] x [0, y] seen from
    above its corner (odd in x and in y).
    """

    def corner(x, y):
        return np.arctan(x * y / (d * np.sqrt(x * x + y * y + d * d)))

    return corner(x1, y1) - corner(x0, y1) - corner(x1, y0) + corner(x0, y0)


def lhuilier(triangle: np.ndarray, point: np.ndarray) -> float:
    """Solid angle of a triangle (3, 3) seen from point (3,), by L'Huilier's theorem."""
    u = [(v - point) / np.linalg.norm(v - point) for v in triangle]
    a, b, c = (np.arccos(np.clip(u[i] @ u[j], -1, 1)) for i, j in ((1, 2), (2, 0), (0, 1)))
    s = (a + b + c) / 2
    return 4 * np.arctan(np.sqrt(np.tan(s / 2) * np.tan((s - a) / 2) * np.tan((s - b) / 2)
                                 * np.tan((s - c) / 2)))


def by_normal(poses: list[StablePose]) -> dict[tuple, StablePose]:
    """Poses keyed by their normal rounded to 6 decimals (-0.0 folded into 0.0)."""
    return {tuple(np.round(p.normal, 6) + 0.0): p for p in poses}


def hull_of(points) -> trimesh.Trimesh:
    return trimesh.convex.convex_hull(np.asarray(points, dtype=float))


@lru_cache(maxsize=None)
def _shared_mesh(name: str):
    mesh = trimesh.load(shared_path(name), force="mesh")
    mesh.apply_scale(float(shared_row(name)["scale_to_m"]))
    com = mesh.center_mass if mesh.is_watertight else mesh.convex_hull.center_mass
    return mesh, np.asarray(com, dtype=float)


# ---------------------------------------------------------------- known answers


def test_unit_cube_has_six_poses_of_one_sixth():
    poses = compute_stable_poses(trimesh.creation.box((1.0, 1.0, 1.0)))
    assert len(poses) == 6
    for pose in poses:
        assert pose.probability == pytest.approx(1 / 6, abs=1e-12)
        assert pose.margin == pytest.approx(0.5, abs=1e-12)
        assert pose.area == pytest.approx(1.0, abs=1e-12)
    assert sorted(by_normal(poses)) == sorted(
        tuple(s * row) for s in (1.0, -1.0) for row in np.eye(3)
    )


def test_long_box_matches_the_solid_angles_of_its_faces():
    a, b, c = 0.02, 0.05, 0.2
    poses = by_normal(compute_stable_poses(trimesh.creation.box((a, b, c))))
    assert len(poses) == 6
    faces = {0: (b, c, a / 2), 1: (a, c, b / 2), 2: (a, b, c / 2)}  # axis: sides, distance
    for axis, (s, t, d) in faces.items():
        for sign in (1.0, -1.0):
            pose = poses[tuple(sign * np.eye(3)[axis] + 0.0)]
            assert pose.probability == pytest.approx(rect_on_axis(s, t, d) / (4 * np.pi), abs=1e-9)
            assert pose.margin == pytest.approx(min(s, t) / 2, abs=1e-12)
            assert pose.area == pytest.approx(s * t, rel=1e-12)


def test_box_with_an_off_centre_com_favours_the_near_face():
    # A box cannot topple: any inside point projects inside every face. Moving the COM
    # towards +z makes the +z face likelier, -z less likely, and shrinks the side margins.
    com = np.array([0.0, 0.0, 0.3])
    poses = by_normal(compute_stable_poses(trimesh.creation.box((1.0, 1.0, 1.0)), com))
    assert len(poses) == 6
    top = rect_off_axis(-0.5, 0.5, -0.5, 0.5, 0.2)
    bottom = rect_off_axis(-0.5, 0.5, -0.5, 0.5, 0.8)
    side = rect_off_axis(-0.5, 0.5, -0.5 - 0.3, 0.5 - 0.3, 0.5)  # in-face coords: (y, z - 0.3)
    assert poses[(0.0, 0.0, 1.0)].probability == pytest.approx(top / (4 * np.pi), abs=1e-9)
    assert poses[(0.0, 0.0, -1.0)].probability == pytest.approx(bottom / (4 * np.pi), abs=1e-9)
    assert top > side > bottom
    for normal in [(1.0, 0.0, 0.0), (-1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, -1.0, 0.0)]:
        assert poses[normal].probability == pytest.approx(side / (4 * np.pi), abs=1e-9)
        assert poses[normal].margin == pytest.approx(0.2, abs=1e-12)
    assert poses[(0.0, 0.0, 1.0)].margin == pytest.approx(0.5, abs=1e-12)


def test_cylinder_caps_and_rim_match_the_analytic_solid_angles():
    r, h, n = 0.03, 0.1, 128
    poses = compute_stable_poses(trimesh.creation.cylinder(radius=r, height=h, sections=n))
    assert len(poses) == n + 2

    def cap(radius):  # a disc of this radius seen from the centre: 2 pi (1 - cos theta) / 4 pi
        return 0.5 * (1 - h / np.sqrt(h * h + 4 * radius * radius))

    # The tessellated cap is a regular n-gon inscribed in the radius-r circle: it contains the
    # disc of radius r cos(pi / n) (its apothem) and lies inside the disc of radius r, so its
    # probability lies between the two disc values (here they differ by about 1e-4 relative).
    apothem = r * np.cos(np.pi / n)
    caps = [p for p in poses if abs(p.normal[2]) > 0.5]
    rims = [p for p in poses if abs(p.normal[2]) <= 0.5]
    assert len(caps) == 2 and len(rims) == n
    for pose in caps:
        assert cap(apothem) < pose.probability < cap(r)
        assert pose.margin == pytest.approx(apothem, rel=1e-9)
    assert caps[0].probability == pytest.approx(caps[1].probability, abs=1e-12)
    # the n rim rectangles share the rest equally (the tessellation is symmetric)
    rim_share = (1 - 2 * caps[0].probability) / n
    half_side = r * np.sin(np.pi / n)
    for pose in rims:
        assert pose.probability == pytest.approx(rim_share, abs=1e-12)
        assert pose.margin == pytest.approx(min(h / 2, half_side), rel=1e-9)
        assert pose.area == pytest.approx(2 * half_side * h, rel=1e-9)
    assert {id(p) for p in poses[:2]} == {id(p) for p in caps}


def test_obtuse_wedge_topples_off_its_short_face():
    # Triangle A B C in the xz plane, extruded along y. The angle at A is obtuse, so the
    # centroid projects onto line AB at x = (L - k) / 3 < 0, outside AB: the wedge resting on
    # AB topples over the edge through A onto CA. CA, BC and both ends are stable.
    L, k, H, W = 1.0, 2.0, 1.0, 1.5
    A, B, C = np.array([0.0, 0.0]), np.array([L, 0.0]), np.array([-k, H])
    prism = [(x, y, z) for (x, z) in (A, B, C) for y in (-W / 2, W / 2)]
    g = (A + B + C) / 3
    com = np.array([g[0], 0.0, g[1]])
    poses = compute_stable_poses(hull_of(prism), com)

    def side(P, Q):
        """(solid angle, outward normal, margin) of the rectangle over segment P -> Q."""
        length = np.linalg.norm(Q - P)
        along = (Q - P) / length
        outward = np.array([along[1], -along[0]])  # A B C is counter-clockwise in (x, z)
        depth = -(g - P) @ outward
        s = (g - P) @ along
        omega = rect_off_axis(-s, length - s, -W / 2, W / 2, depth)
        return omega, np.array([outward[0], 0.0, outward[1]]), min(s, length - s, W / 2)

    ab, bc, ca = side(A, B), side(B, C), side(C, A)
    ends = (4 * np.pi - ab[0] - bc[0] - ca[0]) / 2
    expected = [(ca[0] + ab[0], ca[1], ca[2]), (bc[0], bc[1], bc[2])]
    tri_area = 0.5 * abs((B - A)[0] * (C - A)[1] - (B - A)[1] * (C - A)[0])
    end_margin = 2 * tri_area / (3 * max(np.linalg.norm(B - A), np.linalg.norm(C - B),
                                         np.linalg.norm(A - C)))
    expected += [(ends, np.array([0.0, s, 0.0]), end_margin) for s in (1.0, -1.0)]
    assert len(poses) == 4
    for omega, normal, margin in expected:
        (pose,) = [p for p in poses if np.allclose(p.normal, normal, atol=1e-12)]
        assert pose.probability == pytest.approx(omega / (4 * np.pi), abs=1e-9)
        assert pose.margin == pytest.approx(margin, abs=1e-12)
    assert not any(np.allclose(p.normal, ab[1], atol=1e-9) for p in poses)


def test_regular_tetrahedron_has_four_poses_of_one_quarter():
    edge = 0.1
    v = edge / np.sqrt(8) * np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]])
    poses = compute_stable_poses(hull_of(v), np.zeros(3))
    assert len(poses) == 4
    for pose in poses:
        assert pose.probability == pytest.approx(0.25, abs=1e-12)
        assert pose.margin == pytest.approx(edge / (2 * np.sqrt(3)), rel=1e-12)  # inradius
        assert pose.area == pytest.approx(np.sqrt(3) / 4 * edge**2, rel=1e-12)


def test_flat_tetrahedron_topples_off_its_base_onto_the_face_it_leans_towards():
    # The apex leans far past edge AB: the centroid projects outside the base OAB, beyond AB
    # (x + y = 1.5 > 1), and the segment from the base's centroid crosses AB, so the base's
    # prior goes to face ABD. The other three faces are stable (checked by barycentrics).
    O, A, B, D = map(np.array, ([0.0, 0, 0], [1.0, 0, 0], [0.0, 1, 0], [2.0, 2, 0.3]))
    com = (O + A + B + D) / 4
    poses = compute_stable_poses(hull_of([O, A, B, D]), com)
    faces = {"OAB": (O, A, B), "ABD": (A, B, D), "OAD": (O, A, D), "OBD": (O, B, D)}
    prior = {name: lhuilier(np.array(tri), com) / (4 * np.pi) for name, tri in faces.items()}
    assert sum(prior.values()) == pytest.approx(1.0, abs=1e-12)

    def outward(tri):
        n = np.cross(tri[1] - tri[0], tri[2] - tri[0])
        n /= np.linalg.norm(n)
        return n if n @ (tri[0] - com) > 0 else -n

    def projects_inside(tri):
        n = outward(tri)
        p = com - ((com - tri[0]) @ n) * n
        edges = np.array([tri[1] - tri[0], tri[2] - tri[0]]).T
        l1, l2 = np.linalg.lstsq(edges, p - tri[0], rcond=None)[0]
        return bool(min(1 - l1 - l2, l1, l2) > 0)

    assert not projects_inside(faces["OAB"])
    assert all(projects_inside(faces[name]) for name in ("ABD", "OAD", "OBD"))
    expected = {"ABD": prior["ABD"] + prior["OAB"], "OAD": prior["OAD"], "OBD": prior["OBD"]}
    assert len(poses) == 3
    for name, probability in expected.items():
        (pose,) = [p for p in poses if np.allclose(p.normal, outward(faces[name]), atol=1e-12)]
        assert pose.probability == pytest.approx(probability, abs=1e-9)


# ---------------------------------------------------------------- rest transforms


TRANSFORM_CASES = ["cube", "box off-centre com", "cylinder", "icosphere", "moved capsule",
                   *map(shared_param, ["tm_angle_block", "odri_stopper_bracket",
                                       "so101_leader_handle"])]


def _transform_case(name):
    """(mesh, com) for one rest-transform case."""
    if name == "cube":
        return trimesh.creation.box((1.0, 1.0, 1.0)), None
    if name == "box off-centre com":
        return trimesh.creation.box((0.02, 0.05, 0.2)), np.array([0.004, -0.01, 0.03])
    if name == "cylinder":
        return trimesh.creation.cylinder(radius=0.03, height=0.1, sections=64), None
    if name == "icosphere":
        return trimesh.creation.icosphere(subdivisions=2, radius=0.05), None
    if name == "moved capsule":
        capsule = trimesh.creation.capsule(height=0.1, radius=0.02, count=[16, 16])
        capsule.apply_transform(trimesh.transformations.random_rotation_matrix(seed=3))
        capsule.apply_translation([1.0, -2.0, 0.5])
        return capsule, None
    return _shared_mesh(name)


@pytest.mark.parametrize("name", TRANSFORM_CASES)
def test_rest_transforms_put_the_part_on_the_table(name):
    mesh, com = _transform_case(name)
    com = mesh.center_mass if com is None else np.asarray(com, dtype=float)
    poses = compute_stable_poses(mesh, com)
    hull = mesh.convex_hull.vertices
    size = np.ptp(hull, axis=0).max()
    total = 0.0
    for pose in poses:
        T = pose.T_table_part
        R = T[:3, :3]
        assert T.shape == (4, 4) and np.array_equal(T[3], [0.0, 0.0, 0.0, 1.0])
        assert np.allclose(R.T @ R, np.eye(3), atol=1e-12)
        assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-12)
        assert np.allclose(R @ pose.normal, [0.0, 0.0, -1.0], atol=1e-12)
        assert np.linalg.norm(pose.normal) == pytest.approx(1.0, abs=1e-12)
        on_table = hull @ R.T + T[:3, 3]
        assert on_table[:, 2].min() == pytest.approx(0.0, abs=1e-9 * size)
        assert np.allclose((R @ com + T[:3, 3])[:2], 0.0, atol=1e-12 * max(1.0, size))
        # the minimal rotation (after a half-turn about x for upward normals): horizontal axis
        M = R @ np.diag([1.0, -1.0, -1.0]) if pose.normal[2] > 0 else R
        axis = np.array([M[2, 1] - M[1, 2], M[0, 2] - M[2, 0], M[1, 0] - M[0, 1]])
        assert abs(axis[2]) <= 1e-12
        assert pose.margin > 0 and pose.area > 0
        total += pose.probability
    assert total == pytest.approx(1.0, abs=1e-9)


def test_rotation_convention_for_facets_facing_down_and_up():
    poses = by_normal(compute_stable_poses(trimesh.creation.box((1.0, 2.0, 3.0))))
    assert np.array_equal(poses[(0.0, 0.0, -1.0)].T_table_part[:3, :3], np.eye(3))
    assert np.array_equal(poses[(0.0, 0.0, 1.0)].T_table_part[:3, :3], np.diag([1.0, -1, -1]))
    # +x down: a quarter turn about +y
    R = poses[(1.0, 0.0, 0.0)].T_table_part[:3, :3]
    assert np.allclose(R, [[0, 0, 1], [0, 1, 0], [-1, 0, 0]], atol=1e-15)
    assert poses[(0.0, 0.0, 1.0)].T_table_part[2, 3] == pytest.approx(1.5, abs=1e-15)


def test_rotation_is_stable_for_normals_within_rounding_of_up():
    """CAD noise around +z must not spin the pose about z (it did with the bare minimal rotation)."""
    box = trimesh.creation.box((0.03, 0.04, 0.01))
    tilt = trimesh.transformations.rotation_matrix(3e-13, [0.6, 0.8, 0.0])
    poses = by_normal(compute_stable_poses(box.copy().apply_transform(tilt)))
    up = next(p for key, p in poses.items() if key[2] > 0.99)
    assert np.allclose(up.T_table_part[:3, :3] @ tilt[:3, :3], np.diag([1.0, -1, -1]), atol=1e-9)


# ---------------------------------------------------------------- agreement with trimesh

# trimesh (threshold 0) works per hull triangle and merges poses whose normals round alike to 3
# decimals; we work per qhull facet (planes within 1e-6 of the part's size merged). Both sides
# are grouped by normal (angle < 1e-3 rad) before matching. Measured over the 30 shared parts
# (trimesh 5.2): worst |dp| of a matched group 2.98e-4 (odri_solo12_upper_leg; toppling walks
# polygons here and triangles there, and can cross a facet by a different edge), unmatched
# mass at most 9.9e-6 (odri_stopper_bracket: trimesh returns a 0.006 mm^2 hull triangle that
# the centre of mass projects 21 mm outside of, its known unstable-pose bug), the same most
# probable pose on all 30 (up to exact ties: tm_dowel_pin's rim). Primitives agree to 1e-14.
MATCH_ANGLE = 1e-3
DP_TOL = 4e-4
UNMATCHED_TOL = 2e-5


def group_by_normal(normals: np.ndarray, probabilities: np.ndarray):
    """Greedy groups of poses whose normals are within MATCH_ANGLE of the group's first:
    ((g, 3) normals, (g,) summed probabilities)."""
    heads, sums = [], []
    for normal, probability in zip(normals, probabilities):
        for i, head in enumerate(heads):
            if np.arccos(np.clip(head @ normal, -1.0, 1.0)) < MATCH_ANGLE:
                sums[i] += probability
                break
        else:
            heads.append(normal)
            sums.append(probability)
    return np.array(heads), np.array(sums)


def agreement(mesh, com):
    """(worst |dp| over matched groups, unmatched mass (ours, trimesh's), top pose agrees)."""
    ours = compute_stable_poses(mesh, com)
    our_n, our_p = group_by_normal(
        np.array([p.normal for p in ours]), np.array([p.probability for p in ours])
    )
    transforms, probs = trimesh.poses.compute_stable_poses(mesh, center_mass=com, threshold=0.0)
    their_n, their_p = group_by_normal(-transforms[:, 2, :3], probs)  # row 2 of R is -normal
    angle = np.arccos(np.clip(our_n @ their_n.T, -1.0, 1.0))
    match = angle < MATCH_ANGLE
    assert match.sum(axis=1).max() <= 1 and match.sum(axis=0).max() <= 1
    i, j = np.nonzero(match)
    dp = float(np.abs(our_p[i] - their_p[j]).max())
    unmatched = float(our_p[~match.any(axis=1)].sum()), float(their_p[~match.any(axis=0)].sum())
    top = int(np.argmax(our_p))
    same_top = bool(match[top].any()) and their_p[match[top]][0] >= their_p.max() - DP_TOL
    return dp, unmatched, same_top


PRIMITIVES = {
    "box": lambda: trimesh.creation.box((0.03, 0.05, 0.11)),
    "cylinder": lambda: trimesh.creation.cylinder(radius=0.02, height=0.07, sections=48),
    "icosphere": lambda: trimesh.creation.icosphere(subdivisions=1, radius=0.05),
    "cone": lambda: trimesh.creation.cone(radius=0.03, height=0.05, sections=32),
    "annulus": lambda: trimesh.creation.annulus(r_min=0.01, r_max=0.03, height=0.02, sections=32),
    "capsule": lambda: trimesh.creation.capsule(height=0.06, radius=0.02, count=[12, 12]),
}


@pytest.mark.parametrize("name", PRIMITIVES)
def test_agrees_with_trimesh_on_primitives(name):
    mesh = PRIMITIVES[name]()
    dp, unmatched, same_top = agreement(mesh, mesh.center_mass)
    assert dp <= 1e-12 and max(unmatched) == 0.0 and same_top


@pytest.mark.shared_parts
@pytest.mark.parametrize("name", SHARED_NAMES)
def test_agrees_with_trimesh_on_the_shared_parts(name):
    dp, unmatched, same_top = agreement(*_shared_mesh(name))
    assert dp <= DP_TOL
    assert max(unmatched) <= UNMATCHED_TOL
    assert same_top


@pytest.mark.parametrize("name", BUILTIN_NAMES)
def test_agrees_with_trimesh_on_the_builtin_parts(name):
    """Through the loader, in the part frame, as ``ppgp poses`` computes them."""
    part = load_part(f"builtin:{name}")
    dp, unmatched, same_top = agreement(part.mesh, np.zeros(3))
    assert dp <= DP_TOL
    assert max(unmatched) <= UNMATCHED_TOL
    assert same_top


# ---------------------------------------------------------------- ordering, determinism, frames


@pytest.mark.shared_parts
def test_order_is_by_probability_then_normal():
    cube = compute_stable_poses(trimesh.creation.box((1.0, 1.0, 1.0)))
    assert [tuple(np.round(p.normal, 9) + 0.0) for p in cube] == [
        (-1.0, 0.0, 0.0), (0.0, -1.0, 0.0), (0.0, 0.0, -1.0),
        (0.0, 0.0, 1.0), (0.0, 1.0, 0.0), (1.0, 0.0, 0.0),
    ]
    mesh, com = _shared_mesh("odri_stand_attachment")
    probabilities = [p.probability for p in compute_stable_poses(mesh, com)]
    assert probabilities == sorted(probabilities, reverse=True)


@pytest.mark.shared_parts
def test_identical_inputs_give_identical_outputs():
    mesh, com = _shared_mesh("so101_motor_holder")
    first = compute_stable_poses(mesh.copy(), com.copy())
    second = compute_stable_poses(mesh.copy(), com.copy())
    assert len(first) == len(second)
    for a, b in zip(first, second):
        assert a.probability == b.probability and a.margin == b.margin and a.area == b.area
        assert np.array_equal(a.T_table_part, b.T_table_part)
        assert np.array_equal(a.normal, b.normal)


@pytest.mark.shared_parts
def test_moving_the_mesh_moves_the_normals_and_keeps_the_probabilities():
    mesh, com = _shared_mesh("gello_xarm7_l4")
    T = trimesh.transformations.random_rotation_matrix(seed=11)
    T[:3, 3] = [0.3, -0.1, 2.0]
    moved = mesh.copy()
    moved.apply_transform(T)
    before = compute_stable_poses(mesh, com)
    after = compute_stable_poses(moved, T[:3, :3] @ com + T[:3, 3])
    assert len(before) == len(after)
    for a in before:
        (b,) = [b for b in after if np.allclose(b.normal, T[:3, :3] @ a.normal, atol=1e-9)]
        assert b.probability == pytest.approx(a.probability, abs=1e-9)
        assert b.margin == pytest.approx(a.margin, abs=1e-9)


def test_poses_are_frozen_and_read_only():
    pose = compute_stable_poses(trimesh.creation.box((1.0, 1.0, 1.0)))[0]
    with pytest.raises(dataclasses.FrozenInstanceError):
        pose.probability = 1.0
    with pytest.raises(ValueError):
        pose.T_table_part[0, 0] = 2.0
    with pytest.raises(ValueError):
        pose.normal[0] = 2.0


def test_default_com_is_the_mesh_centre_of_mass():
    mesh = trimesh.creation.box((0.02, 0.05, 0.2))
    mesh.apply_translation([0.5, 0.5, 0.5])
    default = compute_stable_poses(mesh)
    explicit = compute_stable_poses(mesh, mesh.center_mass)
    assert [p.probability for p in default] == [p.probability for p in explicit]


# ---------------------------------------------------------------- the threshold


def test_the_threshold_keeps_a_prefix_of_the_quasi_static_poses():
    poses = compute_stable_poses(trimesh.creation.box((0.02, 0.05, 0.2)))
    estimate = PoseEstimate.quasi_static(poses)
    assert estimate.listed(0.0).tolist() == list(range(len(poses)))
    assert estimate.listed(0.01).tolist() == [0, 1, 2, 3]  # the 0.02 x 0.05 ends: 0.0077 each
    cut = poses[2].probability
    kept = estimate.listed(cut).tolist()
    assert kept == [k for k, p in enumerate(poses) if p.probability >= cut] and len(kept) >= 3
    assert kept == list(range(len(kept)))
    assert estimate.listed(0.99).tolist() == []
    assert PoseEstimate.quasi_static([]).listed(0.5).tolist() == []


@pytest.mark.parametrize("bad", [-0.1, 1.0, 1.5, float("nan")])
def test_thresholds_outside_0_1_are_refused(bad):
    with pytest.raises(PpgpError, match=r"\[0, 1\)"):
        PoseEstimate.quasi_static([]).listed(bad)


# ---------------------------------------------------------------- errors


@pytest.mark.parametrize("com", [[2.0, 0.0, 0.0], [0.5, 0.0, 0.0], [0.5, 0.5, 0.5]])
def test_com_outside_or_on_the_hull_is_a_user_error(com):
    with pytest.raises(PpgpError, match="not inside the part's convex hull"):
        compute_stable_poses(trimesh.creation.box((1.0, 1.0, 1.0)), com)


@pytest.mark.parametrize("com", [[0.0, 0.0], [0.0, np.nan, 0.0]])
def test_malformed_com_is_a_user_error(com):
    with pytest.raises(PpgpError, match="3 finite numbers"):
        compute_stable_poses(trimesh.creation.box((1.0, 1.0, 1.0)), com)


def test_flat_mesh_is_a_user_error():
    flat = trimesh.Trimesh(
        vertices=[[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], faces=[[0, 1, 2], [0, 2, 3]]
    )
    with pytest.raises(PpgpError, match="no volume"):
        compute_stable_poses(flat, [0.5, 0.5, 0.0])
    with pytest.raises(PpgpError, match="at least 4"):
        compute_stable_poses(trimesh.Trimesh(vertices=[[0, 0, 0], [1, 0, 0], [0, 1, 0]],
                                             faces=[[0, 1, 2]]), [0.1, 0.1, 0.0])


def test_toppling_cycles_raise_and_chains_settle():
    assert sp._follow_topples(np.array([1, 2, 2, 2, 3])).tolist() == [2, 2, 2, 2, 2]
    with pytest.raises(PpgpError, match="does not settle"):
        sp._follow_topples(np.array([1, 0, 2]))
