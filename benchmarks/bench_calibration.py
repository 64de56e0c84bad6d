"""Benchmark: the calibration report's bootstrap and ceiling on a campaign-sized trial set.

Run by hand: ``OMP_NUM_THREADS=1 python benchmarks/bench_calibration.py [--grasps 1000]
[--repeats 5] [--parts 3]``. Grasps get P_F uniform on [0, 1], each repeated ``--repeats``
times with outcomes Bernoulli(P_F). Prints the CPU seconds (median of 3) of 1000 bootstrap
resamples alone, 1000 ceiling draws alone and the whole report; then of the whole report with
a score that varies per trial (every trial its own cell, the costly case).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from sim.evaluation.calibration import calibration_report


def cpu_seconds(run, times: int = 3) -> float:
    """Median CPU time of ``run()`` over ``times`` calls."""
    spent = []
    for _ in range(times):
        start = time.process_time()
        run()
        spent.append(time.process_time() - start)
    return sorted(spent)[len(spent) // 2]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--grasps", type=int, default=1000)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--parts", type=int, default=3)
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    p_f = rng.uniform(0.0, 1.0, args.grasps)
    score = np.repeat(p_f, args.repeats)
    outcome = rng.random(len(score)) < score
    part = np.repeat(np.arange(args.grasps) % args.parts, args.repeats)
    grasp = np.repeat(np.arange(args.grasps), args.repeats)
    print(f"{len(score)} trials of {args.grasps} grasps on {args.parts} parts")
    for label, options in (("1000 resamples", {"draws": 1}), ("1000 draws", {"resamples": 1}),
                           ("whole report", {})):
        seconds = cpu_seconds(lambda: calibration_report(
            score, outcome, part, grasp, np.random.default_rng(1), **options))
        print(f"  {label:<16} {seconds:6.2f} s CPU")
    per_trial = rng.random(len(score))
    seconds = cpu_seconds(lambda: calibration_report(
        per_trial, rng.random(len(score)) < per_trial, part, grasp, np.random.default_rng(1)),
        times=1)
    print(f"  {'per-trial score':<16} {seconds:6.2f} s CPU (whole report, a cell per trial)")


if __name__ == "__main__":
    main()
