"""The reliability diagram of a :func:`sim.evaluation.calibration.calibration_report`, with
Wilson intervals on every bin and the perfect-predictor ceiling beside each statistic.

Drawn like the other evaluation figures (:mod:`sim.evaluation.figures`): matplotlib's Agg
backend, ``FIGSIZE`` at ``dpi``, a PNG without stamps written atomically, so the same report
gives the same bytes.
"""

from __future__ import annotations

import os

import matplotlib.pyplot as plt

from sim.evaluation.figures import DPI, FIGSIZE, _save

POINT_COLOUR = "tab:red"
INTERVAL_COLOUR = "tab:purple"
STATISTICS = (("auc", "AUC"), ("auc_within_part", "AUC within part"),
              ("spearman", "Spearman (grasp rates)"), ("brier_trials", "Brier (trials)"))


def _number(x: float | None) -> str:
    return "n/a" if x is None else f"{x:.2f}"


def summary_lines(report: dict) -> list[str]:
    """One line per statistic: ``"AUC 0.62 [0.55, 0.69]; ceiling 0.77 [0.70, 0.83]"``.

    report : a :func:`~sim.evaluation.calibration.calibration_report` (a probability score:
        with ceilings); undefined values read n/a.
    """
    lines = []
    for key, name in STATISTICS:
        s = report[key]
        line = f"{name} {_number(s['value'])} [{_number(s['lo'])}, {_number(s['hi'])}]"
        if "ceiling" in s:
            c = s["ceiling"]
            line += f"; ceiling {_number(c['mean'])} [{_number(c['lo'])}, {_number(c['hi'])}]"
        lines.append(line)
    return lines


def reliability_report_png(report: dict, path: str | os.PathLike, *, score: str = "P_F",
                           dpi: int = DPI) -> None:
    """The reliability diagram: per bin, mean score against success rate with its Wilson
    interval (error bar), the bin's trial count beside it; the statistics and their ceilings
    (:func:`summary_lines`) under the axes.

    report : a :func:`~sim.evaluation.calibration.calibration_report` with ``reliability``
        (bins ``{"lo", "hi", "count", "mean_p_f", "success_rate", "success_lo",
        "success_hi"}``); empty bins draw nothing
    score : the score's name, for the axis and title
    """
    fig = plt.figure(figsize=FIGSIZE)
    ax = fig.add_axes((0.11, 0.31, 0.85, 0.57))
    ax.plot([0.0, 1.0], [0.0, 1.0], linestyle="--", color="0.5", linewidth=1,
            label="perfect calibration")
    filled = [b for b in report["reliability"] if b["count"] > 0]
    if filled:
        x = [b["mean_p_f"] for b in filled]
        y = [b["success_rate"] for b in filled]
        below = [b["success_rate"] - b["success_lo"] for b in filled]
        above = [b["success_hi"] - b["success_rate"] for b in filled]
        ax.errorbar(x, y, yerr=[below, above], fmt="o", color=POINT_COLOUR,
                    ecolor=INTERVAL_COLOUR, elinewidth=2, capsize=4,
                    label="trials (Wilson 95 % interval)")
        for b in filled:
            ax.annotate(f"{b['count']}", (b["mean_p_f"], b["success_rate"]),
                        textcoords="offset points", xytext=(6, -10), fontsize="x-small")
    else:
        ax.text(0.5, 0.5, "no trials", ha="center", va="center", transform=ax.transAxes)
    fig.text(0.11, 0.02, "\n".join(summary_lines(report)), ha="left", va="bottom",
             fontsize="small", family="monospace")
    ax.set_xlim(0.0, 1.0)
    ax.set_ylim(-0.02, 1.02)
    ax.set_xlabel(f"{score} (mean of the bin)")
    ax.set_ylabel("success rate")
    ax.legend(loc="upper left", fontsize="small")
    ax.grid(True, alpha=0.3)
    ax.set_title(f"{score} against trial success: {report['trials']} trials of "
                 f"{report['grasps']} grasps, {report['successes']} succeeded\n"
                 f"ceiling: a perfect predictor (outcomes Bernoulli({score})) on the same set",
                 fontsize="medium")
    _save(fig, path, dpi)
