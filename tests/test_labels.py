"""Private-zone labels: selectors on real geometry, gamma, the view camera, labels.json, CLI.

Expected selections are computed independently of planner.owner.labels: from the raw file
read by trimesh (file frame, file units), mapped to the loaded part by ``part.source_faces``.
"""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
import trimesh

from planner.errors import PpgpError
from planner.jsonio import to_jsonable
from planner.owner.builtin import build_part
from planner.owner.camera import Camera
from planner.owner.labels import (
    FORMAT,
    Labels,
    check_nested,
    labels_document,
    make_labels,
    read_labels,
    select_box,
    select_faces,
    select_feature,
    select_rect,
    select_sphere,
    select_view,
    view_camera,
)
from planner.owner.part import load_part
from tests.conftest import shared_path
from tests.helpers import assert_user_error, run_cli

SHARED = "gello_franka_l6"  # 2648 faces, millimetres, not axis-symmetric


@pytest.fixture(scope="module")
def flange():
    return load_part("builtin:flange")


@pytest.fixture(scope="module")
def shared():
    return load_part(shared_path(SHARED))


@pytest.fixture(scope="module")
def shared_raw():
    return trimesh.load(str(shared_path(SHARED)), force="mesh", process=False)


@pytest.fixture(scope="module")
def cube(tmp_path_factory):
    path = tmp_path_factory.mktemp("cube") / "cube.stl"
    trimesh.creation.box(extents=[40.0, 40.0, 40.0]).export(path)
    return load_part(path, units="mm")


def _areas(part, faces):
    """Independent triangle areas of part.mesh's faces (k,) int."""
    a, b, c = (part.mesh.vertices[part.mesh.faces[faces, i]] for i in range(3))
    return 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)


def _gamma(part, mask):
    return _areas(part, np.flatnonzero(mask)).sum() / _areas(part, np.arange(len(mask))).sum()


def _in_gap(values, near):
    """A coordinate near ``near`` halfway between two distinct values (no centroid on it)."""
    distinct = np.unique(values)
    mids = (distinct[1:] + distinct[:-1]) / 2.0
    return float(mids[np.argmin(np.abs(mids - near))])


def _gap_box(centroids, lower_frac, upper_frac):
    """(min, max) of a box spanning fractions of the centroids' range, planes in gaps."""
    lo, hi = centroids.min(axis=0), centroids.max(axis=0)
    lower = [_in_gap(centroids[:, k], lo[k] + lower_frac[k] * (hi[k] - lo[k])) for k in range(3)]
    upper = [_in_gap(centroids[:, k], lo[k] + upper_frac[k] * (hi[k] - lo[k])) for k in range(3)]
    return lower, upper


def _expected(part, raw_selected):
    """(F,) bool over part.mesh: loaded faces whose raw source face is in raw_selected."""
    return np.isin(part.source_faces, np.flatnonzero(raw_selected))


def _sources(part, mask):
    """Sorted raw-file face indices of the loaded faces in (F,) bool ``mask``."""
    return np.sort(part.source_faces[mask])


# ---- box, sphere, units ---------------------------------------------------------------------


def test_box_on_a_builtin_part_picks_the_faces_with_centroids_inside(flange):
    raw = build_part("flange").mesh
    centroids = raw.triangles_center
    lower, upper = _gap_box(centroids, (0.1, 0.0, 0.3), (0.6, 0.8, 1.0))
    inside = np.all((centroids >= lower) & (centroids <= upper), axis=1)
    mask = select_box(flange, lower, upper)
    assert 0 < mask.sum() < len(mask)
    assert np.array_equal(mask, _expected(flange, inside))


@pytest.mark.shared_parts
def test_box_on_a_shared_part_uses_the_file_frame_and_units(shared, shared_raw):
    assert shared.units == "mm"
    centroids = shared_raw.triangles_center
    lower, upper = _gap_box(centroids, (0.0, 0.2, 0.0), (0.5, 1.0, 0.7))
    inside = np.all((centroids >= lower) & (centroids <= upper), axis=1)
    mask = select_box(shared, lower, upper)
    assert 50 < mask.sum() < len(mask) - 50
    assert np.array_equal(mask, _expected(shared, inside))
    labels = make_labels(shared, [{"kind": "box", "min": lower, "max": upper}])
    assert labels.gamma == pytest.approx(_gamma(shared, mask), rel=1e-12)
    assert 0.0 < labels.gamma < 1.0


@pytest.mark.shared_parts
def test_box_is_closed_on_its_boundary(shared, shared_raw):
    centroids = shared_raw.triangles_center
    on_plane = centroids[:, 2] == centroids[:, 2].min()  # the lowest face's triangles
    assert on_plane.any()
    lo, hi = centroids.min(axis=0), centroids.max(axis=0)
    z = float(centroids[:, 2].min())
    mask = select_box(shared, [lo[0], lo[1], z], [hi[0], hi[1], z])  # a flat box
    assert np.array_equal(mask, _expected(shared, on_plane))


@pytest.mark.shared_parts
def test_sphere_on_a_shared_part(shared, shared_raw):
    centroids = shared_raw.triangles_center
    center = centroids.mean(axis=0)
    distance = np.linalg.norm(centroids - center, axis=1)
    radius = _in_gap(distance, np.median(distance))
    mask = select_sphere(shared, center, radius)
    assert np.array_equal(mask, _expected(shared, distance <= radius))
    assert 0 < mask.sum() < len(mask)


def test_the_same_box_in_mm_on_a_mm_file_and_in_m_on_the_built_in_part(tmp_path, flange):
    path = tmp_path / "flange_mm.stl"
    assert run_cli("parts", "export", "flange", "-o", path, "--units", "mm").exit_code == 0
    in_mm = load_part(path, units="mm")
    centroids_m = build_part("flange").mesh.triangles_center
    lower, upper = _gap_box(centroids_m, (0.0, 0.3, 0.5), (0.7, 1.0, 1.0))
    mask_m = select_box(flange, lower, upper)
    mask_mm = select_box(in_mm, np.multiply(lower, 1000), np.multiply(upper, 1000))
    assert mask_m.sum() > 0
    assert np.array_equal(_sources(flange, mask_m), _sources(in_mm, mask_mm))
    center = np.array([0.03, 0.0, 0.01])
    radius = _in_gap(np.linalg.norm(centroids_m - center, axis=1), 0.02)
    sphere_m = select_sphere(flange, center, radius)
    sphere_mm = select_sphere(in_mm, center * 1000, radius * 1000)
    assert sphere_m.sum() > 0
    assert np.array_equal(_sources(flange, sphere_m), _sources(in_mm, sphere_mm))


# ---- features, faces, union, gamma ----------------------------------------------------------


@pytest.mark.parametrize("name", ["bolt_circle", "centre_bore"])
def test_feature_gives_exactly_its_faces_and_their_area_share(flange, name):
    mask = select_feature(flange, name)
    assert np.array_equal(np.flatnonzero(mask), np.sort(flange.features[name]))
    labels = make_labels(flange, [{"kind": "feature", "name": name}])
    area = _areas(flange, flange.features[name]).sum()
    total = _areas(flange, np.arange(len(mask))).sum()
    assert labels.gamma == pytest.approx(area / total, rel=1e-12)


@pytest.mark.shared_parts
def test_feature_errors_name_the_choices(flange, shared):
    with pytest.raises(PpgpError, match="bolt_circle, centre_bore"):
        select_feature(flange, "keyway")
    with pytest.raises(PpgpError, match="no named features"):
        select_feature(shared, "keyway")


def test_union_of_selectors_and_empty_labels(flange):
    box = {"kind": "box", "min": [0.0, -0.06, -0.01], "max": [0.06, 0.06, 0.03]}
    feature = {"kind": "feature", "name": "centre_bore"}
    faces = {"kind": "faces", "indices": [0, 5, 7]}
    union = make_labels(flange, [box, feature, faces])
    parts = [make_labels(flange, [s]).private for s in (box, feature, faces)]
    assert np.array_equal(union.private, parts[0] | parts[1] | parts[2])
    assert union.count > max(p.sum() for p in parts)
    assert union.gamma == pytest.approx(_gamma(flange, union.private), rel=1e-12)
    empty = make_labels(flange, [])
    assert empty.count == 0 and empty.gamma == 0.0
    assert empty.private.shape == (len(flange.mesh.faces),)
    with pytest.raises(ValueError):
        union.private[0] = not union.private[0]  # read-only


def test_faces_selector_checks_its_indices(flange):
    count = len(flange.mesh.faces)
    picked = select_faces(flange, [3, 1, 3, count - 1])
    assert np.array_equal(np.flatnonzero(picked), [1, 3, count - 1])
    with pytest.raises(PpgpError, match="out of range"):
        select_faces(flange, [0, count])
    with pytest.raises(PpgpError, match="negative"):
        select_faces(flange, [-1])
    with pytest.raises(PpgpError, match="integer"):
        select_faces(flange, [1.5])


# ---- the camera -----------------------------------------------------------------------------


def test_camera_projection_conventions():
    camera = Camera(position=[5.0, 0.0, 0.0], look_at=[0.0, 0.0, 0.0], up=[0.0, 0.0, 1.0])
    # right of the view from +x looking at the origin with z up is +y
    uv, depth = camera.project(np.array([[0.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0], [10.0, 0, 0]]))
    assert np.allclose(uv[0], [0.5, 0.5]) and depth[0] == pytest.approx(5.0)
    assert uv[1, 0] > 0.5 and uv[1, 1] == pytest.approx(0.5)  # right: u grows
    assert uv[2, 1] < 0.5 and uv[2, 0] == pytest.approx(0.5)  # above: v shrinks (v runs down)
    assert depth[3] < 0 and np.all(np.isnan(uv[3]))  # behind the camera
    # a point at the top edge of a 90 degree vertical field of view projects to v = 0
    wide = Camera([5.0, 0, 0], [0, 0, 0], [0, 0, 1.0], fov_y=np.pi / 2, aspect=2.0)
    edge, _ = wide.project(np.array([[0.0, 10.0, 5.0]]))
    assert np.allclose(edge, [[0.5 + 10 / (2 * 5 * 2), 0.0]])


def test_orbit_camera_frames_the_part_from_azimuth_and_elevation(flange):
    camera = view_camera(flange, 90.0, 0.0)
    direction = camera.position - camera.look_at
    assert np.allclose(direction / np.linalg.norm(direction), [0, 1, 0], atol=1e-12)
    top = view_camera(flange, 30.0, 90.0)
    assert np.allclose(top.up, [0, 1, 0])  # the pole rule
    uv, _ = top.project(np.array([[0.04, 0.0, 0.011], [0.0, 0.04, 0.011]]))
    assert uv[0, 0] > 0.5 and uv[1, 1] < 0.5  # from above: +x right, +y up on the screen


@pytest.mark.parametrize("azimuth, elevation", [(0, 0), (135, 35), (-60, -80), (10, 90), (0, -90)])
def test_a_full_screen_rect_selects_every_face(flange, azimuth, elevation):
    assert select_view(flange, azimuth, elevation, [0, 0, 1, 1]).all()


def test_a_rect_that_misses_the_part_selects_nothing(cube):
    assert not select_view(cube, 20, 30, [0.0, 0.0, 0.1, 0.1]).any()


def test_visible_only_sees_the_near_face_of_a_cube(cube):
    centroids_x = cube.to_file_frame(cube.mesh.triangles_center)[:, 0]
    near = np.isclose(centroids_x, 20.0)
    assert near.sum() == 2
    assert select_view(cube, 0, 0, [0, 0, 1, 1]).all()
    seen = select_view(cube, 0, 0, [0, 0, 1, 1], visible_only=True)
    assert np.array_equal(seen, near)


def test_select_rect_takes_any_camera_and_never_selects_behind_it(cube):
    inside = Camera([0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0])  # at the cube's centre
    picked = select_rect(cube, inside, [0, 0, 1, 1])
    x = cube.to_file_frame(cube.mesh.triangles_center)[:, 0]
    assert np.array_equal(picked, np.isclose(x, 20.0))  # the +x face fills the 75 degree view


# ---- labels.json ----------------------------------------------------------------------------


def _write(tmp_path, part, labels, **changes):
    document = to_jsonable(labels_document(part, labels))
    document.update(changes)
    path = tmp_path / "labels.json"
    path.write_text(json.dumps(document))
    return path


def test_labels_document_round_trip(tmp_path, flange):
    labels = make_labels(flange, [{"kind": "feature", "name": "bolt_circle"},
                                  {"kind": "view", "azimuth": 10, "elevation": 50,
                                   "rect": [0.2, 0.2, 0.5, 0.6], "visible_only": True}])
    path = _write(tmp_path, flange, labels)
    document = json.loads(path.read_text())
    assert document["format"] == FORMAT and document["faces"] == len(flange.mesh.faces)
    assert document["private_count"] == labels.count == len(document["private_faces"])
    assert document["selectors"][1]["visible_only"] is True
    back = read_labels(path, flange)
    assert np.array_equal(back.private, labels.private) and back.gamma == labels.gamma
    assert back.selectors == labels.selectors and back.part_sha256 == flange.sha256


def test_labels_for_another_part_are_refused(tmp_path, flange):
    labels = make_labels(flange, [{"kind": "feature", "name": "centre_bore"}])
    path = _write(tmp_path, flange, labels)
    with pytest.raises(PpgpError, match="made for part 'flange'") as err:
        read_labels(path, load_part("builtin:connector"))
    assert "\n" not in str(err.value)
    other = make_labels(load_part("builtin:connector"), [])
    with pytest.raises(PpgpError, match="another part"):
        labels_document(flange, other)


@pytest.mark.parametrize("change, fragment", [
    ({"format": "ppgp.poses/1"}, "not ppgp.labels/1"),
    ({"private_faces": [0, 99999]}, "sorted, unique face indices"),
    ({"private_faces": [5, 3]}, "sorted, unique"),
    ({"private_faces": [1.5]}, "integer face indices"),
    ({"faces": 12}, "faces"),
    ({"gamma": 0.5}, "does not match"),
    ({"private_count": 3}, "private_count"),
    ({"selectors": [{"kind": "box", "min": [1, 1, 1], "max": [0, 0, 0]}]}, "greater than"),
    ({"selectors": [{"kind": "lasso"}]}, "unknown selector"),
])
def test_malformed_labels_files_give_one_line_errors(tmp_path, flange, change, fragment):
    labels = make_labels(flange, [{"kind": "feature", "name": "centre_bore"}])
    path = _write(tmp_path, flange, labels, **change)
    with pytest.raises(PpgpError, match=fragment) as err:
        read_labels(path, flange)
    assert "\n" not in str(err.value)


def test_a_labels_file_that_is_not_json_or_incomplete(tmp_path, flange):
    path = tmp_path / "broken.json"
    path.write_text('{"format": "ppgp.labels/1", ')
    with pytest.raises(PpgpError, match="invalid JSON"):
        read_labels(path, flange)
    path.write_text('{"format": "ppgp.labels/1"}')
    with pytest.raises(PpgpError, match="lacks"):
        read_labels(path, flange)


def test_check_nested(flange):
    small = make_labels(flange, [{"kind": "feature", "name": "centre_bore"}])
    large = make_labels(flange, [{"kind": "feature", "name": "centre_bore"},
                                 {"kind": "feature", "name": "bolt_circle"}])
    check_nested([small, small, large])
    with pytest.raises(PpgpError, match="B.json is not nested in A.json"):
        check_nested([large, small], ["B.json", "A.json"])
    with pytest.raises(PpgpError, match="labels 2 is not nested in labels 3"):
        check_nested([small, large, small])


@pytest.mark.shared_parts
@pytest.mark.parametrize("name", ["gello_franka_l6", "odri_frame_connector", "tm_featuretype"])
def test_growing_spheres_give_nested_private_sets_and_non_decreasing_gamma(name):
    part = load_part(shared_path(name))
    lo, _ = part.mesh.bounds
    corner = part.to_file_frame(lo[None])[0]
    reach = np.linalg.norm(part.to_file_frame(part.mesh.triangles_center) - corner, axis=1)
    radii = np.quantile(reach, [0.05, 0.25, 0.5, 0.75, 1.0])  # each sphere selects some faces
    sequence = [make_labels(part, [{"kind": "sphere", "center": corner.tolist(),
                                    "radius": float(r)}]) for r in radii]
    check_nested(sequence)
    for smaller, larger in zip(sequence, sequence[1:]):
        assert not np.any(smaller.private & ~larger.private)
        assert smaller.gamma <= larger.gamma
    assert sequence[0].gamma < sequence[-1].gamma


# ---- the command line -----------------------------------------------------------------------


@pytest.mark.shared_parts
def test_cli_writes_the_labels_of_the_api(tmp_path, shared, shared_raw):
    lower, upper = _gap_box(shared_raw.triangles_center, (0.0, 0.0, 0.0), (0.4, 1.0, 1.0))
    faces_file = tmp_path / "faces.txt"
    faces_file.write_text("3, 4\n 10\n")
    out = tmp_path / "labels.json"
    center = shared_raw.triangles_center[len(shared_raw.faces) // 2].tolist()
    args = ["label", shared_path(SHARED), "--units", "mm", "--box", *lower, *upper,
            "--sphere", *center, 4, "--faces", faces_file, "--view", 45, 30,
            "--rect", 0.1, 0.1, 0.4, 0.5, "--visible-only", "-o", out]
    result = run_cli(*args)
    assert result.exit_code == 0, result.stderr
    assert "gamma" in result.stderr and "faces" in result.stderr
    document = json.loads(out.read_text())
    expected = make_labels(shared, [
        {"kind": "box", "min": lower, "max": upper},
        {"kind": "sphere", "center": center, "radius": 4},
        {"kind": "faces", "indices": [3, 4, 10]},
        {"kind": "view", "azimuth": 45, "elevation": 30, "rect": [0.1, 0.1, 0.4, 0.5],
         "visible_only": True},
    ])
    assert document["private_faces"] == expected.private_faces.tolist()
    assert document["gamma"] == pytest.approx(expected.gamma, rel=1e-12)
    assert document["selectors"][2] == {"kind": "faces", "file": str(faces_file), "count": 3,
                                        "indices": [3, 4, 10]}
    assert read_labels(out, shared).count == expected.count
    again = tmp_path / "again.json"
    run_cli(*args[:-1], again)
    assert again.read_bytes() == out.read_bytes()


def test_cli_faces_file_round_trip_and_nested(tmp_path):
    faces_json = tmp_path / "faces.json"
    faces_json.write_text(json.dumps([7, 1, 100]))
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    assert run_cli("label", "builtin:connector", "--faces", faces_json, "-o", a).exit_code == 0
    assert json.loads(a.read_text())["private_faces"] == [1, 7, 100]
    result = run_cli("label", "builtin:connector", "--faces", faces_json,
                     "--feature", "latch_window", "-o", b)
    assert result.exit_code == 0, result.stderr
    ok = run_cli("nested", "builtin:connector", a, b)
    assert ok.exit_code == 0 and "nested" in ok.stdout and "gamma" in ok.stdout
    assert_user_error(run_cli("nested", "builtin:connector", b, a), "not nested")
    assert_user_error(run_cli("nested", "builtin:flange", a), "made for part 'connector'")


def test_cli_no_selector_and_every_face(tmp_path):
    out = tmp_path / "labels.json"
    result = run_cli("label", "builtin:shaft", "-o", out)
    assert result.exit_code == 0 and "nothing is private" in result.stderr
    document = json.loads(out.read_text())
    assert document["private_faces"] == [] and document["gamma"] == 0.0
    result = run_cli("label", "builtin:shaft", "--view", 0, 0, "--rect", 0, 0, 1, 1, "-o", out)
    assert result.exit_code == 0 and "warning: every face is private" in result.stderr
    assert json.loads(out.read_text())["gamma"] == pytest.approx(1.0)


@pytest.mark.parametrize("selector, fragment", [
    (["--sphere", 0, 0, 0, 0], "radius must be > 0"),
    (["--sphere", 0, 0, 0, -1], "radius must be > 0"),
    (["--box", 1, 0, 0, 0, 1, 1], "xmin 1 is greater than xmax 0"),
    (["--box", 0, 0, "nan", 1, 1, 1], "finite"),
    (["--view", 0, 0, "--rect", 0, 0, 1.5, 1], "0 <= U0 < U1 <= 1"),
    (["--view", 0, 0, "--rect", 0.5, 0, 0.5, 1], "0 <= U0 < U1 <= 1"),
    (["--view", 0, 0, "--rect", -0.1, 0, 0.5, 1], "0 <= U0 < U1 <= 1"),
    (["--view", "nan", 0, "--rect", 0, 0, 1, 1], "finite"),
    (["--view", 0, 95, "--rect", 0, 0, 1, 1], "elevation"),
    (["--view", 0, 0, "--view", 1, 1, "--rect", 0, 0, 1, 1], "2 --view but 1 --rect"),
    (["--visible-only"], "--view"),
    (["--feature", "keyway"], "bolt_circle, centre_bore"),
    (["--fov", 0, "--view", 0, 0, "--rect", 0, 0, 1, 1], "fov"),
])
def test_cli_bad_selector_values_exit_2_with_one_line(tmp_path, selector, fragment):
    result = run_cli("label", "builtin:flange", *selector, "-o", tmp_path / "l.json")
    assert_user_error(result, fragment)
    assert not (tmp_path / "l.json").exists()


@pytest.mark.parametrize("content, fragment", [
    ("1 2 x", "'x' is not an integer"),
    ("1, 2.5", "'2.5' is not an integer"),
    ("[1, -2]", "negative"),
    ("[1, 2.0]", "integer face indices"),
    ("[1, 2", "not valid JSON"),
    ("0 1 99999", "out of range"),
])
def test_cli_bad_faces_files(tmp_path, content, fragment):
    faces = tmp_path / "faces.txt"
    faces.write_text(content)
    result = run_cli("label", "builtin:flange", "--faces", faces, "-o", tmp_path / "l.json")
    assert_user_error(result, fragment)


def test_cli_feature_on_a_file_part_and_a_missing_faces_file(tmp_path, cube):
    path = tmp_path / "cube.stl"
    trimesh.creation.box(extents=[40.0, 40.0, 40.0]).export(path)
    assert_user_error(run_cli("label", path, "--units", "mm", "--feature", "bore", "-o",
                              tmp_path / "l.json"), "no named features")
    assert_user_error(run_cli("label", "builtin:flange", "--faces", tmp_path / "none.txt", "-o",
                              tmp_path / "l.json"), "cannot read the faces file")


def test_labels_dataclass_is_a_frozen_snapshot(flange):
    mask = np.zeros(len(flange.mesh.faces), dtype=bool)
    labels = Labels(flange.sha256, mask, ({"kind": "faces", "indices": []},), 0.0)
    mask[0] = True
    assert not labels.private[0]


# ---- a selector that selects nothing is an error ----------------------------------------------


def _bbox_in(message):
    """The two corners ((3,) float each) of 'the bounding box ... is [a b c] to [d e f]'."""
    corners = re.findall(r"\[([^\]]+)\]", message.split("bounding box in the file frame is")[1])
    return [np.array(c.split(), dtype=float) for c in corners[:2]]


@pytest.mark.shared_parts
def test_a_box_in_millimetres_on_a_metre_file_is_refused_with_the_bounding_box(tmp_path):
    path = shared_path("ariac_sensor")
    out = tmp_path / "labels.json"
    result = run_cli("label", path, "--units", "m", "--box", 36, -26, 9, 76, 26, 61, "-o", out)
    assert_user_error(result, "--box 1 selects no triangle", "it lies outside the part",
                      "give the box in those units")
    message = result.stderr.strip().splitlines()[-1]
    assert "] m;" in message
    lower, upper = _bbox_in(message)
    bounds = trimesh.load(str(path), force="mesh").bounds  # the file's own frame and units
    assert np.allclose(lower, bounds[0], rtol=1e-5, atol=1e-9)
    assert np.allclose(upper, bounds[1], rtol=1e-5, atol=1e-9)
    assert not out.exists()
    # the same box in the file's units selects the sensor's peg
    ok = run_cli("label", path, "--units", "m", "--box", 0.036, -0.026, 0.009, 0.076, 0.026,
                 0.061, "-o", out)
    assert ok.exit_code == 0, ok.stderr
    assert json.loads(out.read_text())["private_count"] > 0


@pytest.mark.shared_parts
def test_a_box_in_metres_on_a_millimetre_file_names_millimetres(tmp_path, shared_raw):
    box = [0.044, -0.011, -0.018, 0.07, 0.028, 0.018]
    centroids = shared_raw.triangles_center
    assert not np.any(np.all((centroids >= box[:3]) & (centroids <= box[3:]), axis=1))
    result = run_cli("label", shared_path(SHARED), "--units", "mm", "--box", *box, "-o",
                     tmp_path / "l.json")
    assert_user_error(result, "--box 1 selects no triangle (no face centroid is inside it)",
                      "] mm;")
    lower, upper = _bbox_in(result.stderr)
    assert np.allclose(lower, shared_raw.bounds[0], rtol=1e-5)
    assert np.allclose(upper, shared_raw.bounds[1], rtol=1e-5)


@pytest.mark.shared_parts
def test_an_empty_sphere_among_good_selectors_is_named_and_nothing_is_written(tmp_path):
    path = shared_path("tm_featuretype")  # inches
    raw = trimesh.load(str(path), force="mesh")
    far = raw.bounds[1] + 1.0
    out, preview = tmp_path / "labels.json", tmp_path / "labels.png"
    result = run_cli("label", path, "--units", "in", "--box", -2.5, -0.8, 0.49, -1.7, 0.8, 0.99,
                     "--sphere", *far, 0.5, "--preview", preview, "-o", out)
    assert_user_error(result, "--sphere 1 selects no triangle (it lies outside the part)",
                      "] inches;")
    lower, upper = _bbox_in(result.stderr)
    assert np.allclose([lower, upper], raw.bounds, rtol=1e-5, atol=1e-9)
    assert not out.exists() and not preview.exists()


def test_a_rect_beside_the_part_and_an_empty_faces_file_are_refused(tmp_path, cube):
    path = tmp_path / "cube.stl"
    trimesh.creation.box(extents=[40.0, 40.0, 40.0]).export(path)
    out = tmp_path / "l.json"
    # the corner of the screen lies outside the framed bounding sphere's disc
    result = run_cli("label", path, "--units", "mm", "--view", 20, 30,
                     "--rect", 0, 0, 0.1, 0.1, "-o", out)
    assert_user_error(result, "--view 1 with --rect 1 selects no triangle",
                      "[-20 -20 -20] to [20 20 20] mm")
    empty = tmp_path / "none.txt"
    empty.write_text("\n")
    result = run_cli("label", path, "--units", "mm", "--faces", empty, "-o", out)
    assert_user_error(result, f"--faces {empty} selects no triangle (it lists no face index)")
    assert not out.exists()


def test_make_labels_refuses_a_selector_that_selects_nothing(flange):
    box = {"kind": "box", "min": [1.0, 1.0, 1.0], "max": [2.0, 2.0, 2.0]}
    with pytest.raises(PpgpError, match=r"selector 2 \(box\) selects no triangle") as err:
        make_labels(flange, [{"kind": "feature", "name": "centre_bore"}, box])
    assert "[-0.05 -0.05 0] to [0.05 0.05 0.022] m" in str(err.value)
    assert make_labels(flange, []).count == 0  # no selector: the unmasked baseline
