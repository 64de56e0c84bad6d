"""Masking phi_Z: roles, provenance, coverage, privacy and closure, property-checked.

Cases: every built-in part with each of its named features as the label, and every shared part
with a slab label (faces whose centroid lies in the first third of the longest axis), each with
the three methods. The checks recompute what they can without the masking module's own
bookkeeping: components with trimesh, replacement solids from their definition, surface
membership with trimesh.proximity, containment with trimesh's ray test (and winding numbers
where the ray test is in doubt).
"""

from __future__ import annotations

import functools

import numpy as np
import pytest
import trimesh
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy.spatial import ConvexHull, cKDTree

from benchmarks.bench_masking import first_third
from planner.errors import PpgpError
from planner.owner.builtin import BUILTIN_NAMES, build_part
from planner.owner.masking import METHODS, MaskedPart, mask_part
from planner.owner.mesh_export import masked_mesh_bytes
from planner.owner.part import load_part
from planner.owner.replacements import MARGIN, replacement
from planner.owner.zipper import MERGE_DISTANCE
from planner.roles import ROLE_MASK, ROLE_PUBLIC
from tests.conftest import SHARED_NAMES, shared_param, shared_path, shared_row

ON_SURFACE = 1e-7  # metres: a public output face lies on its source triangle within this
LEAK = 1e-6  # metres: no private-only vertex may have an output vertex this close
CASES = [f"builtin:{name}:{feature}" for name in BUILTIN_NAMES
         for feature in sorted(build_part(name).features)] + [shared_param(f"shared:{n}") for n in SHARED_NAMES]
OPEN_SHARED = [n for n in SHARED_NAMES if shared_row(n)["watertight"] == "False"]
REPLACING = ("bbox", "hull")
CUBE = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * MARGIN


@functools.lru_cache(maxsize=None)
def _part(spec: str):
    return load_part(spec)


def _case(case: str):
    """(part, private) of a case id."""
    kind, name, *feature = case.split(":")
    if kind == "builtin":
        part = _part(f"builtin:{name}")
        private = np.zeros(len(part.mesh.faces), dtype=bool)
        private[part.features[feature[0]]] = True
        return part, private
    part = _part(str(shared_path(name)))
    return part, first_third(part)


@functools.lru_cache(maxsize=None)
def _masked(case: str, method: str) -> MaskedPart:
    part, private = _case(case)
    return mask_part(part, private, method)


def _mesh(masked: MaskedPart, faces=None) -> trimesh.Trimesh:
    faces = masked.faces if faces is None else faces
    return trimesh.Trimesh(masked.vertices, faces, process=False)


def _components(part, private) -> list[np.ndarray]:
    """Private faces grouped by shared edges, computed with trimesh."""
    adjacency = part.mesh.face_adjacency
    both = adjacency[private[adjacency].all(axis=1)]
    return trimesh.graph.connected_components(both, nodes=np.flatnonzero(private), min_len=1)


def _inside_replacements(points, part, private, method) -> np.ndarray:
    """(n,) bool: points strictly inside one of the grown replacement solids, by definition."""
    inside = np.zeros(len(points), dtype=bool)
    for component in _components(part, private):
        corners = part.mesh.vertices[np.unique(part.mesh.faces[component])]
        if method == "bbox":
            lower, upper = corners.min(axis=0) - MARGIN, corners.max(axis=0) + MARGIN
            inside |= np.all((points > lower) & (points < upper), axis=1)
        else:
            hull = ConvexHull((corners[:, None, :] + CUBE[None]).reshape(-1, 3))
            inside |= np.all(points @ hull.equations[:, :3].T + hull.equations[:, 3] < 0, axis=1)
    return inside


def _private_only(part, private) -> np.ndarray:
    """(n, 3) vertices used only by private faces and not within LEAK of a public vertex."""
    public = np.unique(part.mesh.faces[~private])
    only = np.setdiff1d(np.unique(part.mesh.faces[private]), public)
    distance, _ = cKDTree(part.mesh.vertices[public]).query(part.mesh.vertices[only])
    return part.mesh.vertices[only[distance > LEAK]]


def _winding(mesh: trimesh.Trimesh, points: np.ndarray) -> np.ndarray:
    """(n,) generalised winding numbers of ``points`` (solid angles, Van Oosterom-Strackee)."""
    out = np.empty(len(points))
    for k, point in enumerate(points):
        a, b, c = (mesh.triangles - point).transpose(1, 0, 2)
        la, lb, lc = (np.linalg.norm(x, axis=1) for x in (a, b, c))
        numerator = np.einsum("ij,ij->i", a, np.cross(b, c))
        denominator = (la * lb * lc + np.einsum("ij,ij->i", a, b) * lc
                       + np.einsum("ij,ij->i", a, c) * lb + np.einsum("ij,ij->i", b, c) * la)
        out[k] = np.arctan2(numerator, denominator).sum() / (2 * np.pi)
    return out


def _area(vertices, faces) -> float:
    return float(trimesh.triangles.area(vertices[faces]).sum())


# ---------------------------------------------------------------- properties of every case


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("case", CASES)
def test_roles_partition_the_faces(case, method):
    masked = _masked(case, method)
    faces = len(masked.faces)
    assert masked.vertices.shape == (len(masked.vertices), 3)
    assert masked.vertices.dtype == np.float64 and masked.faces.dtype == np.int64
    assert masked.roles.shape == (faces,) and masked.roles.dtype == np.uint8
    assert masked.public_source.shape == (faces,) and masked.public_source.dtype == np.int64
    assert np.isin(masked.roles, [ROLE_PUBLIC, ROLE_MASK]).all()
    public = masked.roles == ROLE_PUBLIC
    assert public.any()
    assert (masked.public_source[public] >= 0).all()
    assert (masked.public_source[~public] == -1).all()
    assert masked.method == method
    assert np.array_equal(np.unique(masked.faces), np.arange(len(masked.vertices)))


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("case", CASES)
def test_public_faces_lie_on_public_triangles(case, method):
    part, private = _case(case)
    masked = _masked(case, method)
    seams = any("merged" in note for note in masked.notes)  # merged vertices moved a little
    tolerance = MERGE_DISTANCE if seams else ON_SURFACE
    public = np.flatnonzero(masked.roles == ROLE_PUBLIC)
    source = masked.public_source[public]
    assert not private[source].any()
    triangles = part.mesh.triangles[source]
    for corner in range(3):  # bookkeeping: each corner lies in and inside its source triangle
        points = masked.vertices[masked.faces[public, corner]]
        gap = np.linalg.norm(trimesh.triangles.closest_point(triangles, points) - points, axis=1)
        assert gap.max() < tolerance, (corner, gap.max())
    # independently: sampled face centres lie on the public surface of the true part
    chosen = np.random.default_rng(0).choice(public, size=min(100, len(public)), replace=False)
    centres = masked.vertices[masked.faces[chosen]].mean(axis=1)
    public_surface = trimesh.Trimesh(part.mesh.vertices, part.mesh.faces[~private], process=False)
    _, distance, _ = trimesh.proximity.closest_point(public_surface, centres)
    assert distance.max() < tolerance


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("case", CASES)
def test_public_faces_cover_what_no_replacement_swallows(case, method):
    part, private = _case(case)
    masked = _masked(case, method)
    true_public = _area(part.mesh.vertices, part.mesh.faces[~private])
    kept = _area(masked.vertices, masked.faces[masked.roles == ROLE_PUBLIC]) / true_public
    if method == "delete":
        assert kept == pytest.approx(1.0, abs=1e-12)
        return
    public_surface = trimesh.Trimesh(part.mesh.vertices, part.mesh.faces[~private], process=False)
    samples, _ = trimesh.sample.sample_surface(public_surface, 20000, seed=0)
    swallowed = _inside_replacements(samples, part, private, method).mean()
    noise = 4 * np.sqrt(max(swallowed * (1 - swallowed), 1e-4) / len(samples))
    assert kept + swallowed == pytest.approx(1.0, abs=noise + 0.002), (kept, swallowed)


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("case", CASES)
def test_no_private_only_vertex_in_the_output(case, method):
    part, private = _case(case)
    hidden = _private_only(part, private)
    distance, _ = cKDTree(_masked(case, method).vertices).query(hidden)
    assert len(hidden) == 0 or distance.min() > LEAK


@pytest.mark.parametrize("method", REPLACING)
@pytest.mark.parametrize("case", CASES)
def test_replacements_are_watertight_and_contain_the_private_zone(case, method):
    part, private = _case(case)
    masked = _masked(case, method)
    mesh = _mesh(masked)
    assert masked.watertight == mesh.is_watertight
    assert masked.watertight or not part.watertight
    if not masked.watertight:
        return  # an open input sent unzippered: test_an_open_input_that_cannot_be_closed...
    assert mesh.is_winding_consistent
    assert mesh.volume >= part.mesh.volume * (1 - 1e-9)
    private_surface = trimesh.Trimesh(part.mesh.vertices, part.mesh.faces[private], process=False)
    samples, _ = trimesh.sample.sample_surface(private_surface, 2000, seed=1)
    doubtful = samples[~mesh.contains(samples)]  # trimesh's ray test can miscount at an edge
    assert len(doubtful) < 10 and (_winding(mesh, doubtful) > 0.5).all()


@pytest.mark.parametrize("method", REPLACING)
@pytest.mark.parametrize("case", CASES)
def test_the_exported_mask_stays_closed_after_a_position_weld(tmp_path, case, method):
    """What another tool sees: the mask written as STL (float32 corners, no shared vertices) in
    the file's frame and units, read back by trimesh with its default vertex weld."""
    part, _ = _case(case)
    masked = _masked(case, method)
    path = tmp_path / "masked.stl"
    path.write_bytes(masked_mesh_bytes(part, masked, path))
    reloaded = trimesh.load(path)  # process=True: vertices merged by position
    assert reloaded.is_watertight and reloaded.is_winding_consistent and reloaded.is_volume
    volumes = np.array([body.volume for body in reloaded.split(only_watertight=False)])
    assert 1 <= np.count_nonzero(volumes > 0) <= part.bodies  # shells; voids a hull encloses < 0
    assert np.abs(volumes).min() * part.scale_to_m**3 > 1e-12  # no zero-volume flap
    assert reloaded.volume * part.scale_to_m**3 >= part.volume * (1 - 1e-5)


@pytest.mark.parametrize("case", CASES)
def test_hull_mask_lies_inside_the_bbox_mask(case):
    hull, bbox = _mesh(_masked(case, "hull")), _mesh(_masked(case, "bbox"))
    assert hull.is_watertight and bbox.is_watertight  # all cases close, open inputs too
    assert hull.volume <= bbox.volume * (1 + 1e-9)


@pytest.mark.parametrize("case", CASES)
def test_delete_keeps_exactly_the_public_faces(case):
    part, private = _case(case)
    masked = _masked(case, "delete")
    kept = np.flatnonzero(~private)
    assert np.array_equal(masked.public_source, kept)
    assert np.array_equal(masked.vertices[masked.faces], part.mesh.triangles[kept])
    assert (masked.roles == ROLE_PUBLIC).all()
    assert masked.components == len(_components(part, private))
    assert not masked.watertight


@pytest.mark.parametrize("case", CASES[:3] + [CASES[-1]])
def test_components_are_counted_by_shared_edges(case):
    part, private = _case(case)
    for method in METHODS:
        assert _masked(case, method).components == len(_components(part, private))


@settings(max_examples=60, deadline=None, database=None)
@given(name=st.sampled_from(BUILTIN_NAMES), axis=st.integers(0, 2),
       start=st.floats(0.0, 0.9), width=st.floats(0.02, 0.6))
def test_random_slab_labels_keep_the_invariants(name, axis, start, width):
    part = _part(f"builtin:{name}")
    lower, upper = part.mesh.bounds[:, axis]
    centre = (part.mesh.triangles_center[:, axis] - lower) / (upper - lower)
    private = (centre >= start) & (centre < start + width)
    assume(private.any() and not private.all())
    hidden = _private_only(part, private)
    volumes, refused = {}, []
    for method in METHODS:
        try:
            masked = mask_part(part, private, method)
        except PpgpError as err:  # replacements may swallow every public face (big triangles)
            assert method != "delete" and "nothing left to grasp" in str(err)
            refused.append(method)
            continue
        public = masked.roles == ROLE_PUBLIC
        assert public.any() and not private[masked.public_source[public]].any()
        assert (masked.public_source[~public] == -1).all()
        if len(hidden):
            assert cKDTree(masked.vertices).query(hidden)[0].min() > LEAK
        if method != "delete":
            assert masked.watertight
            volumes[method] = _mesh(masked).volume
    assert refused in ([], ["bbox"], ["bbox", "hull"])  # a hull lies inside its box
    if len(volumes) == 2:
        assert volumes["hull"] <= volumes["bbox"] * (1 + 1e-9)


# ---------------------------------------------------------------- replacement solids


@pytest.mark.parametrize("seed", range(5))
def test_the_hull_replacement_is_the_full_minkowski_sum(seed):
    rng = np.random.default_rng(seed)
    points = rng.normal(size=(300, 3)) * [0.02, 0.01, 0.005]
    if seed % 2:  # a curved patch, like a part's surface: most points are hull vertices
        points /= np.linalg.norm(points / [0.02, 0.01, 0.005], axis=1)[:, None]
    vertices, faces = replacement(points, "hull")
    mesh = trimesh.Trimesh(vertices, faces, process=False)
    full = ConvexHull((points[:, None, :] + CUBE[None]).reshape(-1, 3))
    assert mesh.is_watertight and mesh.is_winding_consistent
    assert mesh.volume == pytest.approx(full.volume, rel=1e-12)


@pytest.mark.parametrize("method", REPLACING)
def test_a_flat_component_gets_a_slab_around_it(method):
    triangle = np.array([[0.0, 0.0, 0.0], [0.01, 0.0, 0.0], [0.0, 0.01, 0.0]])
    vertices, faces = replacement(triangle, method)
    mesh = trimesh.Trimesh(vertices, faces, process=False)
    assert mesh.is_watertight and mesh.volume > 0
    assert np.ptp(vertices[:, 2]) == pytest.approx(2 * MARGIN)
    inside = trimesh.sample.sample_surface(trimesh.Trimesh(triangle, [[0, 1, 2]]), 200, seed=0)[0]
    assert _winding(mesh, inside) == pytest.approx(np.ones(len(inside)))


# ---------------------------------------------------------------- edge cases and errors


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("spec", ["builtin:flange", shared_param(str(shared_path("ariac_piston_rod")))])
def test_an_empty_label_leaves_the_part_as_it_was(spec, method):
    part = _part(spec)
    masked = mask_part(part, np.zeros(len(part.mesh.faces), dtype=bool), method)
    assert np.array_equal(masked.vertices, part.mesh.vertices)
    assert np.array_equal(masked.faces, part.mesh.faces)
    assert (masked.roles == ROLE_PUBLIC).all()
    assert np.array_equal(masked.public_source, np.arange(len(part.mesh.faces)))
    assert masked.components == 0 and masked.watertight == part.watertight


@pytest.mark.parametrize("method", METHODS)
def test_a_label_covering_every_face_is_refused(method):
    part = _part("builtin:flange")
    with pytest.raises(PpgpError, match="nothing left to grasp"):
        mask_part(part, np.ones(len(part.mesh.faces), dtype=bool), method)


def test_a_box_that_swallows_every_public_face_is_refused():
    part = _part("builtin:connector")  # its first third holds triangles spanning the whole part
    with pytest.raises(PpgpError, match="nothing left to grasp.*hull"):
        mask_part(part, first_third(part), "bbox")
    assert (mask_part(part, first_third(part), "hull").roles == ROLE_PUBLIC).any()


def test_an_unknown_method_is_refused_with_the_list():
    part = _part("builtin:flange")
    with pytest.raises(PpgpError, match="delete, bbox, hull"):
        mask_part(part, first_third(part), "blur")


@pytest.mark.parametrize("label", [np.zeros(3, dtype=bool), None])
def test_a_label_of_the_wrong_shape_or_type_is_refused(label):
    part = _part("builtin:flange")
    if label is None:
        label = first_third(part).astype(int)
    with pytest.raises(PpgpError, match="label"):
        mask_part(part, label, "hull")


@pytest.mark.shared_parts
@pytest.mark.parametrize("method", METHODS)
def test_masking_is_deterministic(method):
    part, private = _case("shared:so101_upper_arm")
    first, second = mask_part(part, private, method), mask_part(part, private, method)
    for field in ("vertices", "faces", "roles", "public_source"):
        assert getattr(first, field).tobytes() == getattr(second, field).tobytes()
    assert first.notes == second.notes


@pytest.mark.shared_parts
@pytest.mark.parametrize("method", REPLACING)
@pytest.mark.parametrize("name", OPEN_SHARED)
def test_open_inputs_say_which_fallback_they_used(name, method):
    masked = _masked(f"shared:{name}", method)
    assert "not watertight" in masked.notes[0]
    fallback = masked.notes[1]
    assert "refused the mesh as it is" in fallback
    assert "boundary vertices" in fallback or "hole(s) closed with made-up mask faces" in fallback
    assert masked.watertight  # merging seams, then filling holes, closed all four


def _split_seam_box(tmp_path, gap):
    """A box file whose top face has its own vertices, moved ``gap`` metres along x."""
    box = trimesh.creation.box(extents=(0.04, 0.03, 0.02))
    top = np.flatnonzero(box.triangles_center[:, 2] > 0.009)
    corners = np.unique(box.faces[top])
    vertices = np.vstack([box.vertices, box.vertices[corners] + [gap, 0.0, 0.0]])
    faces = box.faces.copy()
    faces[top] = len(box.vertices) + np.searchsorted(corners, faces[top])
    trimesh.Trimesh(vertices, faces, process=False).export(tmp_path / "seam.stl")
    return load_part(tmp_path / "seam.stl", units="m")


@pytest.mark.parametrize("method", REPLACING)
def test_a_seam_that_almost_meets_is_merged(tmp_path, method):
    part = _split_seam_box(tmp_path, 3e-6)
    assert not part.watertight
    private = part.mesh.triangles_center[:, 0] < -0.019  # the -x end
    masked = mask_part(part, private, method)
    assert masked.watertight
    assert any("4 boundary vertices" in note for note in masked.notes)
    public = masked.roles == ROLE_PUBLIC
    assert _mesh(masked, masked.faces[public]).area == pytest.approx(
        part.mesh.area - part.mesh.area_faces[private].sum(), rel=1e-3)


def test_an_open_input_that_cannot_be_closed_is_sent_unzippered(tmp_path):
    box = trimesh.creation.box(extents=(0.04, 0.03, 0.02))
    edge = np.flatnonzero(np.all(np.isclose(box.vertices[:, [0, 2]], [0.02, 0.01]), axis=1))
    fin = trimesh.Trimesh(np.vstack([box.vertices, [0.03, 0.0, 0.02]]),
                          np.vstack([box.faces, [*edge, len(box.vertices)]]), process=False)
    fin.export(tmp_path / "fin.stl")  # three faces on one edge: no step can make it manifold
    part = load_part(tmp_path / "fin.stl", units="m")
    x = part.mesh.triangles_center[:, 0] - part.mesh.bounds[0, 0]
    private = (x < 0.001) | (x > 0.04)  # one end of the box, and the fin (its tip is private)
    assert len(_private_only(part, private)) == 1
    for method in REPLACING:
        masked = mask_part(part, private, method)
        assert not masked.watertight
        assert any("side by side" in note for note in masked.notes)
        public = masked.roles == ROLE_PUBLIC
        assert np.array_equal(masked.public_source[public], np.flatnonzero(~private))
        distance, _ = cKDTree(masked.vertices).query(_private_only(part, private))
        assert distance.min() > LEAK
