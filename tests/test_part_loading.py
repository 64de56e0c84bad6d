"""Part loading: units, repairs, mass properties, the part frame and one-line errors."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from scipy.spatial import cKDTree

from planner.errors import PpgpError
from planner.owner.mass import DEGENERATE_REL_TOL, cap_boundary, mass_properties
from planner.owner.part import load_part
from planner.owner.units import guess_units
from tests.conftest import MANIFEST, SHARED_NAMES, shared_param, shared_path, shared_row
from tests.helpers import assert_user_error, run_cli


def _box_file(tmp_path, extents, name="box.stl", transform=None):
    mesh = trimesh.creation.box(extents=extents)
    if transform is not None:
        mesh.apply_transform(transform)
    path = tmp_path / name
    mesh.export(path)
    return path


def _random_rigid(seed):
    rng = np.random.default_rng(seed)
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    if np.linalg.det(q) < 0:
        q[:, 0] *= -1
    T = np.eye(4)
    T[:3, :3] = q
    T[:3, 3] = rng.normal(scale=0.05, size=3)
    return T


@pytest.mark.shared_parts
def test_auto_units_match_the_manifest_for_at_least_27_of_30():
    right = []
    for row in MANIFEST:
        extent = float(np.max(trimesh.load(shared_path(row["name"]), force="mesh").extents))
        right.append(np.isclose(
            {"m": 1.0, "mm": 0.001, "in": 0.0254}[guess_units(extent)], float(row["scale_to_m"])
        ))
    assert sum(right) >= 27, [r["name"] for r, ok in zip(MANIFEST, right) if not ok]


@pytest.mark.shared_parts
@pytest.mark.parametrize("name", SHARED_NAMES)
def test_shared_part_loads_into_a_consistent_part_frame(name):
    part = load_part(shared_path(name))
    row = shared_row(name)
    assert np.isclose(part.scale_to_m, float(row["scale_to_m"]))
    assert part.watertight == (row["watertight"] == "True")
    assert part.mass_source == ("closed" if part.watertight else "capped")
    R = part.T_file_part[:3, :3]
    assert np.allclose(R.T @ R, np.eye(3), atol=1e-12) and np.isclose(np.linalg.det(R), 1.0)
    # the part frame maps back onto the file's own vertices
    raw = trimesh.load(shared_path(name), force="mesh", process=False)
    distance, _ = cKDTree(raw.vertices).query(part.to_file_frame(part.mesh.vertices))
    assert distance.max() < 1e-9 * max(1.0, float(np.max(raw.extents)))
    # origin at the centre of mass, axes along the principal axes, moments ascending
    props = mass_properties(part.mesh)
    scale = float(np.max(part.mesh.extents))
    assert np.linalg.norm(props.center_mass) < 1e-9 * scale + 1e-12
    # products of inertia vanish, up to the tolerance under which near-equal moments are
    # treated as equal (the frame inside such an eigenspace follows the file's axes)
    off = props.inertia - np.diag(np.diag(props.inertia))
    assert np.abs(off).max() <= DEGENERATE_REL_TOL * np.abs(props.inertia).max()
    assert np.all(np.diff(np.diag(part.inertia)) >= 0)
    assert np.allclose(np.diag(props.inertia), np.diag(part.inertia), rtol=1e-8)
    assert part.bodies == int(row["bodies"])


@pytest.mark.shared_parts
@pytest.mark.parametrize("name", ["tm_angle_block", "gello_franka_l6", "so101_upper_arm"])
def test_part_frame_does_not_depend_on_how_the_file_is_posed(tmp_path, name):
    original = load_part(shared_path(name))
    moved = trimesh.load(shared_path(name), force="mesh")
    moved.apply_transform(_random_rigid(7))
    path = tmp_path / f"{name}.ply"
    moved.export(path)
    reposed = load_part(path, units=original.units)
    distance, _ = cKDTree(original.mesh.vertices).query(reposed.mesh.vertices)
    assert distance.max() < 1e-7


def test_a_cube_keeps_the_file_axes_in_its_degenerate_eigenspace(tmp_path):
    part = load_part(_box_file(tmp_path, [0.05, 0.05, 0.05]), units="m")
    assert np.allclose(np.abs(part.T_file_part[:3, :3]), np.eye(3))
    again = load_part(_box_file(tmp_path, [0.05, 0.05, 0.05]), units="m")
    assert np.array_equal(part.T_file_part, again.T_file_part)


def test_long_box_axes_follow_its_dimensions_and_file_units(tmp_path):
    T = np.eye(4)
    T[:3, 3] = [10.0, -20.0, 5.0]
    part = load_part(_box_file(tmp_path, [20.0, 80.0, 40.0], transform=T), units="mm")
    assert np.allclose(part.mesh.extents, [0.08, 0.04, 0.02])
    assert np.allclose(part.T_file_part[:3, 3], [0.010, -0.020, 0.005])
    assert np.allclose(np.abs(part.T_file_part[:3, :3]), [[0, 0, 1], [1, 0, 0], [0, 1, 0]])
    assert np.isclose(part.volume, 0.08 * 0.04 * 0.02)


def test_all_formats_load_to_the_same_solid(tmp_path):
    mesh = trimesh.creation.annulus(r_min=0.01, r_max=0.03, height=0.02, sections=48)
    volumes = []
    for suffix in ("stl", "obj", "ply", "off", "glb"):
        path = tmp_path / f"ring.{suffix}"
        mesh.export(path)
        volumes.append(load_part(path, units="m").volume)
    assert np.allclose(volumes, mesh.volume, rtol=1e-6)


def test_repairs_drop_degenerate_and_duplicate_faces_and_fix_winding(tmp_path):
    box = trimesh.creation.box(extents=[0.04, 0.03, 0.02])
    faces = box.faces.copy()
    faces[3] = faces[3][::-1]  # one flipped triangle
    degenerate = [[0, 0, 1]]
    all_faces = np.vstack([faces, faces[:2], degenerate])
    path = tmp_path / "broken.obj"
    trimesh.Trimesh(box.vertices, all_faces, process=False).export(path)
    part = load_part(path, units="m")
    assert len(part.mesh.faces) == 12
    assert part.watertight and part.mesh.is_winding_consistent
    assert np.isclose(part.volume, 0.04 * 0.03 * 0.02)
    assert sorted(part.source_faces.tolist()) == list(range(12))
    assert any("degenerate" in n and "duplicate" in n and "winding" in n for n in part.notes)


def test_capping_a_planar_hole_recovers_the_closed_mass_properties():
    box = trimesh.creation.box(extents=[0.05, 0.03, 0.02])
    closed = mass_properties(box)
    side = np.all(np.isclose(box.face_normals, box.face_normals[0]), axis=1)
    assert side.sum() == 2  # the two triangles of one rectangular side
    open_box = trimesh.Trimesh(box.vertices, box.faces[~side], process=False)
    assert not open_box.is_watertight
    capped = mass_properties(open_box)
    assert capped.source == "capped"
    assert np.isclose(capped.volume, closed.volume, rtol=1e-12)
    assert np.allclose(capped.center_mass, closed.center_mass, atol=1e-12)
    assert np.allclose(capped.inertia, closed.inertia, rtol=1e-9, atol=1e-15)
    vertices, faces = cap_boundary(open_box.vertices, open_box.faces)
    assert trimesh.Trimesh(vertices, faces, process=False).is_watertight


def test_open_part_says_so(tmp_path):
    box = trimesh.creation.box(extents=[0.05, 0.03, 0.02])
    path = tmp_path / "open.stl"
    trimesh.Trimesh(box.vertices, box.faces[2:], process=False).export(path)
    part = load_part(path, units="m")
    assert not part.watertight and part.mass_source == "capped"
    assert any("not watertight" in note for note in part.notes)


def test_several_bodies_are_one_part_and_said(tmp_path):
    a = trimesh.creation.box(extents=[0.02, 0.02, 0.02])
    b = trimesh.creation.box(extents=[0.02, 0.02, 0.02])
    b.apply_translation([0.05, 0, 0])
    path = tmp_path / "two.stl"
    trimesh.util.concatenate([a, b]).export(path)
    part = load_part(path, units="m")
    assert part.bodies == 2
    assert np.isclose(part.volume, 2 * 0.02**3)
    assert any("2 separate bodies" in note for note in part.notes)


def test_the_hash_changes_with_geometry_and_units(tmp_path):
    path = _box_file(tmp_path, [20.0, 30.0, 40.0])
    same = load_part(path, units="mm").sha256 == load_part(path, units="mm").sha256
    assert same
    assert load_part(path, units="mm").sha256 != load_part(path, units="cm").sha256
    other = _box_file(tmp_path, [20.0, 30.0, 41.0], name="other.stl")
    assert load_part(other, units="mm").sha256 != load_part(path, units="mm").sha256


def _write(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text)
    return path


BAD_INPUTS = {
    "missing": (lambda t: t / "nope.stl", ["not found"]),
    "suffix": (lambda t: _write(t, "part.txt", "hello"), ["unsupported"]),
    "unreadable": (lambda t: _write(t, "junk.ply", "ply\nthis is not a ply file\n"),
                   ["not a readable PLY mesh"]),
    "empty": (lambda t: _write(t, "empty.obj", "v 0 0 0\nv 1 0 0\n"), ["no triangles"]),
    "nan": (lambda t: _write(t, "nan.obj", "v 0 0 0\nv nan 0 0\nv 0 1 0\nv 0 0 1\n"
                             "f 1 2 3\nf 1 3 4\nf 1 4 2\nf 2 4 3\n"), ["nan"]),
    "zero_area": (lambda t: _write(t, "line.obj", "v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n"),
                  ["degenerate"]),
    "flat": (lambda t: _write(t, "flat.obj", "v 0 0 0\nv 0.05 0 0\nv 0.05 0.05 0\nv 0 0.05 0\n"
                              "f 1 2 3\nf 1 3 4\n"), ["no volume"]),
    "too_large": (lambda t: _box_file(t, [2000.0, 100.0, 100.0], name="big.stl"), ["larger than 1 m", "--units"]),
    "too_small": (lambda t: _box_file(t, [0.001, 0.001, 0.001], name="tiny.stl"),
                  ["smaller than 5 mm", "--units"]),
}


@pytest.mark.parametrize("case", sorted(BAD_INPUTS))
def test_bad_inputs_give_one_line_and_exit_2(tmp_path, case):
    make, fragments = BAD_INPUTS[case]
    path = make(tmp_path)
    units = [] if case in ("too_large", "too_small") else ["--units", "m"]
    result = run_cli("poses", path, *units, "-o", tmp_path / "poses.json")
    assert_user_error(result, *fragments)
    assert not (tmp_path / "poses.json").exists()
    with pytest.raises(PpgpError):
        load_part(path, units="m" if units else "auto")


def _ring_file(tmp_path, suffix: str) -> bytes:
    """The bytes of a closed ring exported as ``suffix`` by trimesh."""
    mesh = trimesh.creation.annulus(r_min=0.01, r_max=0.03, height=0.02, sections=48)
    if suffix == "ascii.stl":
        return mesh.export(file_type="stl_ascii").encode()
    return mesh.export(file_type=suffix)


BROKEN_FILES = {  # name -> (file name, bytes from tmp_path)
    "real_stl_cut_short": ("angle_block.stl",
                           lambda t: shared_path("tm_angle_block").read_bytes()[:5000]),
    "stl_cut_mid_triangle": ("ring.stl", lambda t: _ring_file(t, "stl")[:-7]),
    "stl_header_only": ("ring.stl", lambda t: _ring_file(t, "stl")[:60]),
    "ascii_stl_cut_short": ("ring.stl", lambda t: _ring_file(t, "ascii.stl")[:3000]),
    "ply_cut_short": ("ring.ply", lambda t: _ring_file(t, "ply")[:2000]),
    "glb_cut_short": ("ring.glb", lambda t: _ring_file(t, "glb")[:2000]),
    **{f"random_{suffix}": (f"random.{suffix}",
                            lambda t: np.random.default_rng(0).bytes(3000))
       for suffix in ("stl", "obj", "ply", "off", "glb")},
}


@pytest.mark.parametrize("case", [shared_param(c) if c.startswith("real_") else c
                                  for c in sorted(BROKEN_FILES)])
def test_a_broken_file_is_not_a_readable_mesh_of_its_format(tmp_path, case):
    name, make = BROKEN_FILES[case]
    path = tmp_path / name
    path.write_bytes(make(tmp_path))
    kind = path.suffix[1:].upper()
    result = run_cli("poses", path, "--units", "m", "-o", tmp_path / "poses.json")
    assert_user_error(result, f"{name} is not a readable {kind} mesh", "export the part again")
    assert "charset" not in result.stderr
    assert not (tmp_path / "poses.json").exists()


def test_the_whole_files_of_the_broken_cases_load(tmp_path):
    """The cut-short cases above fail for being cut short, not for their format."""
    for suffix in ("stl", "ascii.stl", "ply", "glb"):
        path = tmp_path / f"ring_{suffix.replace('.', '_')}.{suffix.rsplit('.', 1)[-1]}"
        path.write_bytes(_ring_file(tmp_path, suffix))
        assert load_part(path, units="m").watertight


def test_a_latin1_comment_in_an_obj_file_is_read(tmp_path):
    mesh = trimesh.creation.annulus(r_min=0.01, r_max=0.03, height=0.02, sections=48)
    text = mesh.export(file_type="obj").encode()
    (tmp_path / "utf8.obj").write_bytes(text)
    (tmp_path / "latin1.obj").write_bytes("# Größe in mm, 90°\n".encode("latin-1") + text)
    latin1 = load_part(tmp_path / "latin1.obj", units="m")
    assert latin1.sha256 == load_part(tmp_path / "utf8.obj", units="m").sha256


def test_face_limit_is_enforced(tmp_path):
    path = _box_file(tmp_path, [0.05, 0.05, 0.05])
    assert_user_error(run_cli("poses", path, "--max-faces", "10", "-o", tmp_path / "p.json"),
                      "more than the limit of 10", "--max-faces")


def test_builtin_parts_refuse_other_units():
    with pytest.raises(PpgpError, match="metres"):
        load_part("builtin:flange", units="mm")
