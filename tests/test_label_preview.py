"""``ppgp label --preview``: the PNG shows the private faces red where they are and only there.

Where is checked on a cube whose top face alone is private (its 2 triangles): the two iso
panels from above show red, the two from below none; in a view rendered directly, every red
pixel lies on the top face's projected square. Small private faces are checked on a real part.
"""

from __future__ import annotations

import io
import json

import numpy as np
import pytest
import trimesh
import shapely
from PIL import Image

from planner.owner.label_preview import PRIVATE_RGB, preview_size, render_view
from planner.owner.labels import make_labels, view_camera, visible_faces
from planner.owner.part import load_part
from tests.conftest import shared_path
from tests.helpers import assert_user_error, run_cli

TOP_FACE = ["--box", -20, -20, 20, 20, 20, 20]  # the cube's +z face, a flat closed box


def _red(image: np.ndarray) -> np.ndarray:
    """(h, w) bool: pixels of the private colour (any shade), for (h, w, 3) floats in [0, 1]."""
    r, g, b = image[..., 0], image[..., 1], image[..., 2]
    return (r > 0.2) & (r > 3.0 * g) & (r > 3.0 * b)


def _blue(image: np.ndarray) -> np.ndarray:
    r, b = image[..., 0], image[..., 2]
    return (b > 0.6) & (b > 2.0 * r)


def _grey(image: np.ndarray) -> np.ndarray:
    spread = image.max(axis=-1) - image.min(axis=-1)
    return (spread < 0.02) & (image[..., 0] < 0.9) & (image[..., 0] > 0.1)


def _png(path) -> np.ndarray:
    """(h, w, 3) float RGB of a PNG file."""
    with Image.open(path) as picture:
        return np.asarray(picture.convert("RGB"), dtype=float) / 255.0


def _quadrants(image: np.ndarray) -> list[np.ndarray]:
    """The 2 x 2 panel areas of a preview image: upper left, upper right, lower left, lower
    right (the title band above them)."""
    height, width = image.shape[:2]
    top = height - width  # the title band
    rows, cols = top + (height - top) // 2, width // 2
    return [image[top:rows, :cols], image[top:rows, cols:], image[rows:, :cols],
            image[rows:, cols:]]


@pytest.fixture(scope="module")
def cube_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("cube") / "cube.stl"
    trimesh.creation.box(extents=[40.0, 40.0, 40.0]).export(path)
    return path


def test_only_the_panels_that_see_the_private_face_show_red(tmp_path, cube_file):
    png, ply, out = tmp_path / "p.png", tmp_path / "p.ply", tmp_path / "l.json"
    result = run_cli("label", cube_file, "--units", "mm", *TOP_FACE, "--preview", png,
                     "--preview-mesh", ply, "-o", out)
    assert result.exit_code == 0, result.stderr
    assert json.loads(out.read_text())["private_count"] == 2
    with Image.open(png) as picture:
        assert picture.format == "PNG" and picture.size == preview_size()
    upper_left, upper_right, lower_left, lower_right = _quadrants(_png(png))
    for panel in (upper_left, upper_right):  # az 45 and 225 from above: the top face is seen
        assert _red(panel).sum() > 1000 and _grey(panel).sum() > 1000
    for panel in (lower_left, lower_right):  # from below: it is hidden
        assert _red(panel).sum() == 0 and _grey(panel).sum() > 1000
    assert not any(_blue(p).any() for p in (upper_left, upper_right, lower_left, lower_right))


def test_an_empty_label_has_no_red_and_a_view_panel_shows_its_rect(tmp_path, cube_file):
    empty = tmp_path / "empty.png"
    result = run_cli("label", cube_file, "--units", "mm", "--preview", empty,
                     "-o", tmp_path / "e.json")
    assert result.exit_code == 0, result.stderr
    image = _png(empty)
    assert _red(image).sum() == 0 and _grey(image).sum() > 10000
    viewed = tmp_path / "view.png"
    result = run_cli("label", cube_file, "--units", "mm", "--view", 30, 20,
                     "--rect", 0.3, 0.3, 0.7, 0.7, "--preview", viewed, "-o", tmp_path / "v.json")
    assert result.exit_code == 0, result.stderr
    panels = _quadrants(_png(viewed))
    assert _blue(panels[0]).sum() > 100  # the --view panel outlines its rectangle
    assert not any(_blue(p).any() for p in panels[1:])
    assert all(_red(p).any() for p in panels)  # the view selects on all sides (not visible-only)


def test_red_pixels_lie_on_the_private_face_and_cover_it(cube_file):
    cube = load_part(cube_file, units="mm")
    labels = make_labels(cube, [{"kind": "box", "min": [-20, -20, 20], "max": [20, 20, 20]}])
    camera = view_camera(cube, 45.0, 35.0)
    size = 200
    image = render_view(cube, labels.private, camera, size, size)
    red = _red(image)
    corners = np.array([[x, y, 20.0] for x, y in ((-20, -20), (20, -20), (20, 20), (-20, 20))])
    uv, _ = camera.project(corners)
    square = shapely.Polygon(uv * size)  # pixel coordinates: x = column, y = row
    x, y = np.meshgrid(np.arange(size) + 0.5, np.arange(size) + 0.5)
    near = shapely.contains_xy(square.buffer(1.5), x, y)
    inside = shapely.contains_xy(square.buffer(-1.5), x, y)
    assert inside.sum() > 0.05 * size * size
    assert not red[~near].any()  # red only on the top face
    assert red[inside].all()  # and all of it red
    hidden = render_view(cube, labels.private, view_camera(cube, 45.0, -35.0), size, size)
    assert not _red(hidden).any() and _grey(hidden).any()


@pytest.mark.shared_parts
def test_every_private_face_seen_shows_even_below_a_pixel():
    part = load_part(shared_path("gello_franka_l6"), units="mm")
    faces = np.arange(0, len(part.mesh.faces), 37)  # scattered single triangles
    labels = make_labels(part, [{"kind": "faces", "file": None, "indices": faces.tolist()}])
    camera = view_camera(part, 120.0, 25.0)
    size = 120  # coarse: most of these triangles are smaller than a pixel
    image = render_view(part, labels.private, camera, size, size)
    uv, _ = camera.project(part.to_file_frame(part.mesh.triangles_center[faces]))
    seen = visible_faces(part, camera, faces)
    assert seen.sum() > 10
    pixels = (uv[seen] * size).astype(int)
    assert _red(image[pixels[:, 1], pixels[:, 0]]).all()
    public = render_view(part, np.zeros(len(part.mesh.faces), dtype=bool), camera, size, size)
    assert not _red(public).any()


def test_preview_bytes_are_deterministic_and_the_mesh_carries_the_label(tmp_path):
    runs = []
    for k in range(2):
        png, ply = tmp_path / f"{k}.png", tmp_path / f"{k}.ply"
        result = run_cli("label", "builtin:flange", "--feature", "bolt_circle", "--preview", png,
                         "--preview-mesh", ply, "-o", tmp_path / f"{k}.json")
        assert result.exit_code == 0, result.stderr
        runs.append((png.read_bytes(), ply.read_bytes()))
    assert runs[0] == runs[1]
    part = load_part("builtin:flange")
    private = np.zeros(len(part.mesh.faces), dtype=bool)
    private[part.features["bolt_circle"]] = True
    mesh = trimesh.load(tmp_path / "0.ply", process=False)
    assert len(mesh.faces) == len(part.mesh.faces)
    colours = mesh.visual.face_colors[:, :3]
    expected = np.where(private[:, None], np.round(np.multiply(PRIVATE_RGB, 255)), 199)
    assert np.array_equal(colours, expected)
    file_vertices = part.to_file_frame(part.mesh.vertices)
    assert np.allclose(mesh.vertices, file_vertices, atol=1e-7)  # file frame (float32 PLY)
    assert b"Software" not in runs[0][0]


@pytest.mark.parametrize("option, name, fragment", [
    ("--preview", "p.jpg", "ending in .png"),
    ("--preview-mesh", "p.stl", "ending in .ply or .glb"),
])
def test_bad_preview_names_write_nothing(tmp_path, option, name, fragment):
    out = tmp_path / "l.json"
    result = run_cli("label", "builtin:flange", "--feature", "bolt_circle", option,
                     tmp_path / name, "-o", out)
    assert_user_error(result, fragment)
    assert not out.exists() and not (tmp_path / name).exists()


def test_the_png_decodes_from_bytes_at_its_size(tmp_path):
    png = tmp_path / "p.png"
    assert run_cli("label", "builtin:shaft", "--feature", "keyway", "--preview", png,
                   "-o", tmp_path / "l.json").exit_code == 0
    with Image.open(io.BytesIO(png.read_bytes())) as picture:
        picture.load()
        assert picture.size == preview_size()
    assert _red(_png(png)).any()
