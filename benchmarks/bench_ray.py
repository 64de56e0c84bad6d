"""Benchmark: a campaign on the local executor and on a local Ray, and Ray's cost per task.

Run by hand: ``python benchmarks/bench_ray.py [CAMPAIGN.toml] [--workers 1 2]
[--local-workers N ...] [--cache DIR] [--out DIR] [--tasks 200] [--overhead-only]``.

1. Overhead: ``--tasks`` empty work items through :meth:`sim.executor.RayExecutor.map`, one
   per Ray task (``batch`` 1) and in batches of :data:`sim.executor.BATCH`, on a local Ray of
   the largest ``--workers``; prints milliseconds per item (Ray's start-up timed apart).
2. Unless ``--overhead-only``: the campaign (default ``campaigns/ci.toml``) with the local
   executor at each ``--local-workers`` (default: the ``--workers``) and with ``--executor
   ray`` at each ``--workers`` (a local
   Ray of that many CPUs, start-up included), each into its own folder of ``--out``, one
   after the other through the ``ppgp evaluate`` command; prints the wall-clock seconds and
   whether metrics.json is byte for byte the first run's. The coacd cache (``--cache``,
   default a fresh temporary one) is filled by a first run (on Ray with the most
   ``--workers``, so that parts are decomposed side by side), so every timed run reads it.

A catalogue estimate from these figures: a part's work (its ``timings.json`` seconds, about
one CPU-minute per ci.toml part here) times the parts, divided by the cluster's CPUs, plus
the per-task overhead times the tasks (one per part, one per 4 trials).
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def nothing(index: int) -> int:
    """An empty work item (its own index back)."""
    return index


def overhead(tasks: int, cpus: int) -> None:
    import ray

    from sim.executor import BATCH, RayExecutor

    start = time.perf_counter()
    ray.init(num_cpus=cpus, include_dashboard=False, log_to_driver=False)
    print(f"Ray start-up ({cpus} CPUs): {time.perf_counter() - start:.1f} s")
    try:
        items = [(i,) for i in range(tasks)]
        for batch in (1, BATCH):
            list(RayExecutor(batch=batch).map(nothing, (), items[:cpus]))  # workers warm
            start = time.perf_counter()
            results = [r for _, r in RayExecutor(batch=batch).map(nothing, (), items)]
            seconds = time.perf_counter() - start
            assert results == list(range(tasks))
            print(f"{tasks} empty items, {batch} per task: {1000 * seconds / tasks:.2f} ms "
                  "per item")
    finally:
        ray.shutdown()


def evaluate(campaign: Path, out: Path, cache: Path, *options: str) -> float:
    start = time.perf_counter()
    subprocess.run([sys.executable, "-c", "from ppgp.cli import main; main()", "evaluate",
                    str(campaign), "--cache", str(cache), "-o", str(out), *options],
                   check=True, cwd=REPO, stderr=subprocess.DEVNULL)
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("campaign", nargs="?", default=str(REPO / "campaigns" / "ci.toml"))
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--local-workers", type=int, nargs="+", default=None)
    parser.add_argument("--cache", default=None)
    parser.add_argument("--out", default=None)
    parser.add_argument("--tasks", type=int, default=200)
    parser.add_argument("--overhead-only", action="store_true")
    args = parser.parse_args()
    overhead(args.tasks, max(args.workers))
    if args.overhead_only:
        return
    scratch = Path(tempfile.mkdtemp(prefix="bench_ray."))
    cache = Path(args.cache) if args.cache else scratch / "cache"
    out = Path(args.out) if args.out else scratch
    try:
        # the warm-up fills the coacd cache, several parts at once (Ray runs parts side by side)
        seconds = evaluate(Path(args.campaign), out / "warm", cache, "--executor", "ray",
                           "--workers", str(max(args.workers)))
        reference = (out / "warm" / "metrics.json").read_bytes()
        print(f"warm-up (Ray, coacd cache filled): {seconds:7.1f} s", flush=True)
        for executor, counts in (("local", args.local_workers or args.workers),
                                 ("ray", args.workers)):
            for workers in counts:
                folder = out / f"{executor}-{workers}"
                seconds = evaluate(Path(args.campaign), folder, cache, "--executor", executor,
                                   "--workers", str(workers))
                same = (folder / "metrics.json").read_bytes() == reference
                print(f"{executor:5s} --workers {workers}: {seconds:7.1f} s, metrics.json "
                      f"{'identical' if same else 'DIFFERENT'}", flush=True)
    finally:
        if not args.out:
            shutil.rmtree(scratch, ignore_errors=True)


if __name__ == "__main__":
    main()
