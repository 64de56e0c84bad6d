"""The privacy audit on real geometry: leaks caught, revealed surface and distortion measured
against hand-worked answers, exact distances, deterministic reports."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pytest
import trimesh
from scipy.spatial import cKDTree

from planner.errors import PpgpError
from planner.jsonio import dumps
from planner.owner.audit import audit_package
from planner.owner.masking import mask_part
from planner.owner.part import load_part
from planner.owner.stable_poses import compute_stable_poses
from planner.owner.surface_distance import SurfaceDistance, point_triangle_distance
from planner.owner.upload import build_package
from planner.owner.views import image_similarity, view_directions
from planner.roles import ROLE_MASK, ROLE_PUBLIC
from tests.conftest import shared_path

REPORT_KEYS = [
    "format", "part_sha256", "package_sha256", "method", "seed", "samples", "gamma",
    "private_faces", "private_only_vertices", "replacement_corner_vertices",
    "leaked_private_vertices", "revealed_fraction", "private_hausdorff_mm", "chamfer_mm",
    "hausdorff_mm", "volume_ratio", "similarity", "views",
]


class Masked(NamedTuple):
    """A hand-built stand-in for planner.owner.masking.MaskedPart (what build_package reads)."""

    vertices: np.ndarray
    faces: np.ndarray
    roles: np.ndarray
    method: str


def package_for(part, masked):
    poses = compute_stable_poses(part.mesh, center_mass=[0.0, 0.0, 0.0])
    return build_package(part, masked, poses, min_prob=0.0)


def hand_delete(part, private, extra_faces=()) -> Masked:
    """The public faces (plus ``extra_faces`` of the true part, as public) with only the
    vertices they use."""
    keep = ~private
    keep[list(extra_faces)] = True
    used, faces = np.unique(part.mesh.faces[keep], return_inverse=True)
    return Masked(part.mesh.vertices[used], faces.reshape(-1, 3),
                  np.full(int(keep.sum()), ROLE_PUBLIC, np.uint8), "delete")


def feature_zone(part, name: str) -> np.ndarray:
    private = np.zeros(len(part.mesh.faces), dtype=bool)
    private[part.features[name]] = True
    return private


def hidden_vertex_count(part, private) -> int:
    """Vertices used by private faces and by no public face, counted from the faces alone:
    no two vertices of the part are within the audit's 1 um, so proximity adds none."""
    nearest, _ = cKDTree(part.mesh.vertices).query(part.mesh.vertices, k=2)
    assert nearest[:, 1].min() > 1e-6
    return len(set(part.mesh.faces[private].ravel()) - set(part.mesh.faces[~private].ravel()))


@pytest.fixture(scope="module")
def connector():
    """The connector with its pin cavity (most of its faces, hundreds of private-only
    vertices; the counts depend on manifold3d's triangulation)."""
    part = load_part("builtin:connector")
    return part, feature_zone(part, "pin_cavity")


@pytest.fixture(scope="module")
def unmasked(connector):
    part, _ = connector
    nothing = np.zeros(len(part.mesh.faces), dtype=bool)
    return package_for(part, mask_part(part, nothing, "delete"))


def test_an_unmasked_package_is_the_true_part(connector, unmasked):
    part, _ = connector
    report = audit_package(unmasked, part, np.zeros(len(part.mesh.faces), dtype=bool))
    assert report["similarity"] == pytest.approx(1.0, abs=1e-9)
    assert report["chamfer_mm"] == pytest.approx(0.0, abs=1e-9)
    assert report["hausdorff_mm"] == pytest.approx(0.0, abs=1e-9)
    assert report["volume_ratio"] == pytest.approx(1.0, abs=1e-9)
    assert report["gamma"] == 0.0 and report["private_only_vertices"] == 0
    assert report["revealed_fraction"] == 0.0 and report["private_hausdorff_mm"] == 0.0


def test_a_private_zone_left_in_place_is_revealed_and_leaked(connector, unmasked):
    part, private = connector
    report = audit_package(unmasked, part, private)
    assert report["revealed_fraction"] == 1.0 and report["private_hausdorff_mm"] == 0.0
    hidden = hidden_vertex_count(part, private)
    assert hidden > 100
    assert report["private_only_vertices"] == report["leaked_private_vertices"] == hidden
    assert report["replacement_corner_vertices"] == 0


def test_delete_leaks_no_vertex_and_hides_a_large_feature(connector):
    part, private = connector
    for masked in (hand_delete(part, private), mask_part(part, private, "delete")):
        report = audit_package(package_for(part, masked), part, private)
        assert report["leaked_private_vertices"] == 0
        assert report["private_only_vertices"] == hidden_vertex_count(part, private)
        # only private samples within 0.5 mm of the cavity's rim are near public surface
        assert report["revealed_fraction"] < 0.1
        assert report["private_hausdorff_mm"] > 2.0
        assert report["volume_ratio"] is None  # the cavity is a hole now
        assert report["gamma"] == pytest.approx(0.1672, abs=1e-3)
        assert 0.9 < report["similarity"] < 1.0


def test_a_private_vertex_smuggled_into_the_package_is_caught(connector):
    part, private = connector
    hidden = np.zeros(len(part.mesh.vertices), dtype=bool)
    hidden[part.mesh.faces[private]] = True
    hidden[part.mesh.faces[~private]] = False
    face = np.flatnonzero(private & hidden[part.mesh.faces].all(axis=1))[0]
    report = audit_package(package_for(part, hand_delete(part, private, [face])), part, private)
    assert report["leaked_private_vertices"] == 3


def test_hull_corners_are_counted_apart_from_leaks(connector):
    """A hull replacement built without the masking margin shows the zone's extreme vertices:
    they count as replacement corners, not leaks."""
    part, private = connector
    public = hand_delete(part, private)
    hull = trimesh.convex.convex_hull(part.mesh.vertices[np.unique(part.mesh.faces[private])])
    masked = Masked(np.vstack([public.vertices, hull.vertices]),
                    np.vstack([public.faces, hull.faces + len(public.vertices)]),
                    np.r_[public.roles, np.full(len(hull.faces), ROLE_MASK, np.uint8)], "hull")
    report = audit_package(package_for(part, masked), part, private)
    assert report["replacement_corner_vertices"] >= 4
    assert report["leaked_private_vertices"] == 0
    assert report["volume_ratio"] is None  # shells side by side, not zippered: not closed


@pytest.mark.shared_parts
def test_similarity_falls_as_more_of_the_part_is_removed():
    part = load_part(shared_path("gello_xarm7_l1"))
    x = part.mesh.triangles_center[:, 0]
    reports = [audit_package(package_for(part, mask_part(part, zone, "delete")), part, zone)
               for zone in (x > np.quantile(x, 0.9), x > np.quantile(x, 0.5))]
    small, large = reports
    assert 1.0 > small["similarity"] > large["similarity"]
    assert small["chamfer_mm"] < large["chamfer_mm"]
    assert small["gamma"] < large["gamma"]
    assert small["leaked_private_vertices"] == large["leaked_private_vertices"] == 0


@pytest.fixture(scope="module")
def box(tmp_path_factory):
    """A 100 x 80 x 60 mm box with its 100 x 80 face (+z in the part frame) private."""
    path = tmp_path_factory.mktemp("box") / "box.stl"
    path.write_bytes(trimesh.creation.box(extents=[0.1, 0.08, 0.06]).export(file_type="stl"))
    part = load_part(path, units="m")
    private = part.mesh.face_normals[:, 2] > 0.99
    assert private.sum() == 2 and np.isclose(part.mesh.area_faces[private].sum(), 0.008)
    return part, private


def test_deleting_a_box_face_gives_the_hand_worked_distances(box):
    part, private = box
    report = audit_package(package_for(part, mask_part(part, private, "delete")), part, private)
    # Points on the deleted a x b face (a = 80, b = 100 mm) are as far from the rest as from the
    # face's edges: d = min(x, a - x, y, b - y), whose mean over the rectangle is
    # a / 4 - a^2 / (12 b) = 14.67 mm. The face is 0.008 / 0.0376 of the area and the masked
    # part lies on the true one, so chamfer = (0.008 / 0.0376) * 14.67 / 2 = 1.560 mm.
    mean_to_edge = 80 / 4 - 80**2 / (12 * 100)
    assert report["chamfer_mm"] == pytest.approx(0.008 / 0.0376 * mean_to_edge / 2, rel=0.03)
    assert 39.0 < report["hausdorff_mm"] <= 40.0 + 1e-9  # the face's centre line, a / 2 away
    # within 0.5 mm of an edge: 1 - (a - 1)(b - 1) / (a b) = 2.24 % of the face
    assert report["revealed_fraction"] == pytest.approx(1 - 79 * 99 / 8000, abs=0.005)
    assert report["private_only_vertices"] == 0  # every corner is shared with a side face
    assert report["volume_ratio"] is None


def test_a_box_over_a_flat_face_reveals_the_face(box):
    part, private = box
    report = audit_package(package_for(part, mask_part(part, private, "bbox")), part, private)
    # The bounding box of a planar zone is the zone itself, grown by the masking margin
    # (10 micrometres): its top lies 10 micrometres above the private face, well within 0.5 mm,
    # so the replacement shows the whole face. Box masking hides only what departs from the box.
    assert report["revealed_fraction"] == 1.0
    assert report["private_hausdorff_mm"] < 0.02
    assert report["chamfer_mm"] < 0.02
    assert 1.0 < report["volume_ratio"] < 1.001
    assert report["similarity"] > 0.99


@pytest.mark.shared_parts
def test_the_audit_is_deterministic_and_json_ready():
    part = load_part(shared_path("gello_xarm7_l1"))
    zone = part.mesh.triangles_center[:, 2] > np.quantile(part.mesh.triangles_center[:, 2], 0.9)
    package = package_for(part, mask_part(part, zone, "hull"))
    first, second = audit_package(package, part, zone), audit_package(package, part, zone)
    assert dumps(first) == dumps(second)
    assert list(first) == REPORT_KEYS
    assert first["format"] == "ppgp.audit/1" and first["method"] == "hull"
    assert first["leaked_private_vertices"] == 0
    other = audit_package(package, part, zone, seed=1)
    assert other["chamfer_mm"] != first["chamfer_mm"]
    assert other["chamfer_mm"] == pytest.approx(first["chamfer_mm"], rel=0.1)


def test_the_audit_refuses_another_part_or_a_bad_label(connector, unmasked):
    part, private = connector
    other = load_part("builtin:flange")
    with pytest.raises(PpgpError, match="made for another part"):
        audit_package(unmasked, other, np.zeros(len(other.mesh.faces), dtype=bool))
    with pytest.raises(PpgpError, match="one flag per face"):
        audit_package(unmasked, part, private[:-1])
    with pytest.raises(PpgpError, match="bool array"):
        audit_package(unmasked, part, private.astype(int))


def test_surface_distances_are_exact():
    part = load_part("builtin:flange")
    mesh = part.mesh
    rng = np.random.default_rng(3)
    points = np.vstack([mesh.sample(100, seed=4) + rng.normal(size=(100, 3)) * s
                        for s in (0.0, 0.001, 0.01, 0.1)])
    brute = np.array([point_triangle_distance(np.repeat(p[None], len(mesh.faces), axis=0),
                                              mesh.triangles).min() for p in points])
    distance = SurfaceDistance(mesh.vertices, mesh.faces)(points)
    assert np.abs(distance - brute).max() < 1e-12
    assert distance[:100].max() < 1e-12


def test_view_similarity_scores_silhouettes_and_depths():
    directions = view_directions(24)
    assert np.allclose(np.linalg.norm(directions, axis=1), 1.0)
    assert np.abs(directions.mean(axis=0)).max() < 0.05
    depth = np.full((2, 4, 4), np.inf)
    depth[:, :2] = 1.0
    assert image_similarity(depth, depth, 1.0) == 1.0
    assert image_similarity(depth, depth[:, ::-1], 1.0) == 0.0  # disjoint silhouettes
    assert image_similarity(depth, depth + 0.06, 1.0) == 0.0  # over 5 % of the diameter off
    assert image_similarity(depth, depth + 0.025, 1.0) == pytest.approx(0.5, abs=1e-4)
