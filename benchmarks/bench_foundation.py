"""Benchmark: part loading and stable poses on every shared and built-in part.

Run by hand: ``python benchmarks/bench_foundation.py``. Prints one row per part (faces, load
seconds, stable-pose seconds, sinks) and the median and worst times; the README quotes them.
"""

from __future__ import annotations

import csv
import statistics
import time
from pathlib import Path

from planner.owner.builtin import BUILTIN_NAMES
from planner.owner.part import load_part
from planner.owner.stable_poses import part_stable_poses

SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "parts"


def specs() -> list[str]:
    with open(SHARED / "MANIFEST.tsv", newline="") as fh:
        files = [str(SHARED / row["file"]) for row in csv.DictReader(fh, delimiter="\t")]
    return files + [f"builtin:{name}" for name in BUILTIN_NAMES]


def main() -> None:
    load_times, pose_times = [], []
    print(f"{'part':34s} {'faces':>7s} {'load s':>8s} {'poses s':>8s} {'sinks':>6s}")
    for spec in specs():
        start = time.perf_counter()
        part = load_part(spec)
        loaded = time.perf_counter()
        poses = part_stable_poses(part)
        done = time.perf_counter()
        load_times.append(loaded - start)
        pose_times.append(done - loaded)
        print(f"{part.name:34s} {len(part.mesh.faces):7d} {loaded - start:8.3f} "
              f"{done - loaded:8.3f} {len(poses):6d}")
    for label, values in (("load", load_times), ("stable poses", pose_times)):
        print(f"{label}: median {statistics.median(values):.3f} s, worst {max(values):.3f} s "
              f"over {len(values)} parts")


if __name__ == "__main__":
    main()
