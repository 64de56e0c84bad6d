"""The reliability diagram of a calibration report: same bytes on every call, error bars that
grow with the Wilson interval, and the ceilings written beside the statistics."""

from __future__ import annotations

import matplotlib.colors
import numpy as np

from sim.evaluation.calibration import calibration_report
from sim.evaluation.calibration_figure import (
    INTERVAL_COLOUR, POINT_COLOUR, reliability_report_png, summary_lines,
)
from sim.evaluation.figures import FIGSIZE
from tests.test_figures import LOW_DPI, _assert_deterministic, _expected_shape, _image, _near


def _purple(image: np.ndarray) -> int:
    """Pixels of the error bars' hue (tab:purple, antialiased too): red and blue both clearly
    above green, which neither the grey axes and text nor the red points are."""
    r, g, b = image[..., 0], image[..., 1], image[..., 2]
    return int(((b - g > 0.15) & (r - g > 0.05)).sum())


def _report(repeats: int, seed: int = 0) -> dict:
    """Grasps in every P_F bin, ``repeats`` trials each: more trials, narrower intervals."""
    p_f = np.repeat(np.arange(10) / 10 + 0.05, 2)
    score = np.repeat(p_f, repeats)
    outcome = np.random.default_rng(seed).random(len(score)) < score
    return calibration_report(score, outcome, np.zeros(len(score)),
                              np.repeat(np.arange(len(p_f)), repeats),
                              np.random.default_rng(1), resamples=50, draws=50)


def test_summary_lines_give_each_value_its_interval_and_ceiling():
    report = _report(3)
    lines = summary_lines(report)
    assert len(lines) == 4 and lines[0].startswith("AUC ")
    auc, ceiling = report["auc"], report["auc"]["ceiling"]
    assert lines[0] == (f"AUC {auc['value']:.2f} [{auc['lo']:.2f}, {auc['hi']:.2f}]; ceiling "
                        f"{ceiling['mean']:.2f} [{ceiling['lo']:.2f}, {ceiling['hi']:.2f}]")
    one_class = calibration_report([0.5, 0.6], [1, 1], ["p", "p"], [0, 1],
                                   np.random.default_rng(0), resamples=5, draws=5)
    assert summary_lines(one_class)[0].startswith("AUC n/a [n/a, n/a]; ceiling ")


def test_reliability_figure_draws_wilson_error_bars(tmp_path):
    wide, narrow = _report(3), _report(60)
    _assert_deterministic(lambda p: reliability_report_png(wide, p, dpi=LOW_DPI), tmp_path, "w")
    reliability_report_png(narrow, tmp_path / "narrow.png", dpi=LOW_DPI)
    image_wide, image_narrow = _image(tmp_path / "w_1.png"), _image(tmp_path / "narrow.png")
    assert image_wide.shape[:2] == _expected_shape(FIGSIZE, LOW_DPI)
    assert _purple(np.array([[matplotlib.colors.to_rgb(INTERVAL_COLOUR)]])) == 1
    wide_bars, narrow_bars = _purple(image_wide), _purple(image_narrow)
    assert narrow_bars > 0
    assert wide_bars > 1.5 * narrow_bars  # 6 trials a bin against 120: wider intervals
    assert _near(image_wide, matplotlib.colors.to_rgb(POINT_COLOUR)) > 10

    empty = calibration_report([], [], [], [], np.random.default_rng(0), resamples=5, draws=5)
    reliability_report_png(empty, tmp_path / "empty.png", dpi=LOW_DPI)
    assert _purple(_image(tmp_path / "empty.png")) == 0
