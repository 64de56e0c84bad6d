"""The evaluation figures: PNGs that decode at the expected size, same bytes on every call, and
pixels that show what was drawn (blue private zone, grasps coloured by P_F, calibration points)."""

from __future__ import annotations

import matplotlib.image
import matplotlib.pyplot as plt
import numpy as np
import pytest

from planner.owner.builtin import build_part
from sim.evaluation.figures import (
    FIGSIZE, FIGURE7_SIZE, P_F_CMAP, GraspView, grasp_views_png, privacy_coverage_png,
    reliability_png, robustness_coverage_png,
)

LOW_DPI = 60


def _image(path) -> np.ndarray:
    """(h, w, 3) float RGB of a PNG file."""
    return matplotlib.image.imread(path)[:, :, :3]


def _expected_shape(size: tuple[float, float], dpi: int) -> tuple[int, int]:
    return int(size[1] * dpi), int(size[0] * dpi)


def _near(image: np.ndarray, rgb, tol: float = 0.08) -> int:
    """Number of pixels within ``tol`` (each channel) of ``rgb``."""
    return int(np.all(np.abs(image - np.asarray(rgb)[:3]) <= tol, axis=-1).sum())


def _blue(image: np.ndarray) -> int:
    """Number of clearly blue pixels (blue channel well above red and green)."""
    return int((image[..., 2] - image[..., :2].max(axis=-1) > 0.15).sum())


def _assert_deterministic(draw, tmp_path, name: str) -> bytes:
    first, second = tmp_path / f"{name}_1.png", tmp_path / f"{name}_2.png"
    draw(first)
    draw(second)
    assert first.read_bytes() == second.read_bytes()
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]
    return first.read_bytes()


PRIVACY = [{"part": "gearbox", "method": "hull",
            "points": [{"gamma": 0.0, "coverage": 1.0}, {"gamma": 0.1, "coverage": 0.8},
                       {"gamma": 0.3, "coverage": None}, {"gamma": 0.4, "coverage": 0.5}]}]
ROBUSTNESS = [{"part": "gearbox", "method": "hull",
               "points": [{"tau": round(0.05 * i, 2), "coverage": 1.0 - 0.03 * i} for i in range(21)]}]


@pytest.mark.parametrize("draw, series", [(privacy_coverage_png, PRIVACY),
                                          (robustness_coverage_png, ROBUSTNESS)])
def test_coverage_figures(draw, series, tmp_path):
    data = _assert_deterministic(lambda p: draw(series, p, dpi=LOW_DPI), tmp_path, "fig6")
    image = _image(tmp_path / "fig6_1.png")
    assert image.shape[:2] == _expected_shape(FIGSIZE, LOW_DPI)
    line = plt.get_cmap("tab10")(0)  # the first line's colour
    assert _near(image, line) > 20
    draw([], tmp_path / "empty.png", dpi=LOW_DPI)
    assert _near(_image(tmp_path / "empty.png"), line) == 0
    assert (tmp_path / "empty.png").read_bytes() != data


def _bins(counts, rates):
    return [{"lo": i / 10, "hi": (i + 1) / 10, "count": c,
             "mean_p_f": None if c == 0 else i / 10 + 0.05,
             "success_rate": None if c == 0 else r} for i, (c, r) in enumerate(zip(counts, rates))]


def test_reliability_one_class_and_empty_bins(tmp_path):
    """Every trial lifted (ROC AUC undefined), most bins empty: the points are still drawn."""
    calibration = {"trials": 30, "positives": 30, "brier": 0.02, "roc_auc": None,
                   "bins": _bins([0] * 7 + [5, 10, 15], [None] * 7 + [1.0, 1.0, 1.0])}
    _assert_deterministic(lambda p: reliability_png(calibration, p, dpi=LOW_DPI), tmp_path, "rel")
    image = _image(tmp_path / "rel_1.png")
    assert image.shape[:2] == _expected_shape(FIGSIZE, LOW_DPI)
    points = plt.get_cmap("tab10")(3)  # tab:red, the points' colour
    assert _near(image, points) > 10

    nothing = {"trials": 0, "positives": 0, "brier": None, "roc_auc": None,
               "bins": _bins([0] * 10, [None] * 10)}
    reliability_png(nothing, tmp_path / "none.png", dpi=LOW_DPI)
    assert _near(_image(tmp_path / "none.png"), points) == 0


@pytest.fixture(scope="module")
def flange():
    part = build_part("flange")
    blue = np.zeros(len(part.mesh.faces), dtype=bool)
    blue[part.features[part.default_feature]] = True
    return part.mesh, blue


def _view(mesh, blue, p_f: float, k: int = 12) -> GraspView:
    """k grasps across the top of the flange, along x, 4 cm wide."""
    top = mesh.bounds[1, 2]
    centers = np.column_stack([np.zeros(k), np.linspace(-0.04, 0.04, k), np.full(k, top)])
    axes = np.tile([1.0, 0.0, 0.0], (k, 1))
    return GraspView(mesh.vertices, mesh.faces, blue, centers, axes, np.full(k, 0.04),
                     np.full(k, p_f), "view")


def _left_panel(image: np.ndarray) -> np.ndarray:
    return image[:, : int(0.45 * image.shape[1])]


def test_figure7_private_zone_is_blue(flange, tmp_path):
    mesh, blue = flange
    dpi = 50
    masked = _view(mesh, np.zeros_like(blue), 1.0)
    _assert_deterministic(lambda p: grasp_views_png(_view(mesh, blue, 1.0), masked, p, "flange",
                                                    dpi=dpi), tmp_path, "fig7")
    image = _image(tmp_path / "fig7_1.png")
    assert image.shape[:2] == _expected_shape(FIGURE7_SIZE, dpi)
    assert _blue(_left_panel(image)) > 30
    grasp_views_png(masked, masked, tmp_path / "public.png", dpi=dpi)
    assert _blue(_left_panel(_image(tmp_path / "public.png"))) == 0


def test_figure7_grasps_coloured_by_p_f(flange, tmp_path):
    mesh, blue = flange
    dpi = 72
    high, low = plt.get_cmap(P_F_CMAP)(1.0), plt.get_cmap(P_F_CMAP)(0.0)
    robust = _view(mesh, blue, 1.0)
    grasp_views_png(robust, robust, tmp_path / "robust.png", dpi=dpi)
    left = _left_panel(_image(tmp_path / "robust.png"))
    assert _near(left, high) > 50 and _near(left, low) == 0
    fragile = _view(mesh, blue, 0.0)
    grasp_views_png(fragile, fragile, tmp_path / "fragile.png", dpi=dpi)
    left = _left_panel(_image(tmp_path / "fragile.png"))
    assert _near(left, low) > 50 and _near(left, high) == 0


def test_figure7_of_a_plan_without_grasps_shows_the_mesh_alone(flange, tmp_path):
    """A masked plan with no grasps (e.g. every candidate within the clearance margin of the
    table): the right panel is the mesh, no segment in any P_F colour."""
    mesh, blue = flange
    high = plt.get_cmap(P_F_CMAP)(1.0)
    none = _view(mesh, blue, 1.0, k=0)
    grasp_views_png(_view(mesh, blue, 1.0), none, tmp_path / "none.png", dpi=72)
    image = _image(tmp_path / "none.png")
    right = image[:, int(0.45 * image.shape[1]): int(0.9 * image.shape[1])]
    assert _near(_left_panel(image), high) > 50 and _near(right, high) == 0
    assert _blue(right) > 30


def test_grasp_view_from_grasps_and_transformed(flange):
    mesh, blue = flange
    grasps = [{"center": [0.0, 0.01, 0.02], "axis": [0.0, 0.0, 1.0], "width": 0.03, "p_f": 0.9}]
    view = GraspView.from_grasps(mesh.vertices, mesh.faces, blue, grasps, "original")
    np.testing.assert_allclose(view.segments(), [[[0.0, 0.01, 0.005], [0.0, 0.01, 0.035]]])
    T = np.eye(4)
    T[:3, :3] = [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]  # 90 degrees about z
    T[:3, 3] = [0.0, 0.0, 0.5]
    moved = view.transformed(T)
    np.testing.assert_allclose(moved.segments(), [[[-0.01, 0.0, 0.505], [-0.01, 0.0, 0.535]]])
    np.testing.assert_allclose(moved.vertices[0], T[:3, :3] @ mesh.vertices[0] + T[:3, 3])
    assert GraspView.from_grasps(mesh.vertices, mesh.faces, blue, [], "none").segments().shape == (0, 2, 3)


def test_grasp_view_refuses_mismatched_arrays(flange):
    mesh, blue = flange
    with pytest.raises(ValueError, match="blue"):
        GraspView(mesh.vertices, mesh.faces, blue[:-1], np.zeros((0, 3)), np.zeros((0, 3)),
                  np.zeros(0), np.zeros(0), "bad")
    with pytest.raises(ValueError, match="same length"):
        GraspView(mesh.vertices, mesh.faces, blue, np.zeros((2, 3)), np.zeros((2, 3)),
                  np.zeros(2), np.zeros(1), "bad")
