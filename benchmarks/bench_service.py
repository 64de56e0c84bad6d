"""Benchmark: the planning service under load (16 concurrent clients x 4 jobs), on loopback.

Run by hand (it starts its own server on a free loopback port, in a temporary data folder):

    OMP_NUM_THREADS=1 python benchmarks/bench_service.py                  # 2 worker slots
    OMP_NUM_THREADS=1 python benchmarks/bench_service.py --workers 1 --clients 8 --jobs 2

Each client has its own token and plans ``--jobs`` jobs one after the other, as ``ppgp plan
--service`` would: upload (builtin:flange with a hull over its bolt circle, the top pose, 3
grasps from 800 contacts, 5 samples, seed = the job's number), poll every 0.2 s, download.
Every result is compared byte for byte with local planning of the same package and seed,
and the server's job table must hold exactly clients x jobs jobs, each done once. Printed and
written to ``--output`` (default docs/bench_service.json): percentiles of the end-to-end
latency (upload to grasps downloaded), of the upload request and of one status request; the
server's queued and planning seconds; jobs per minute over the whole run.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import sqlite3
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from planner.jsonio import write_json_atomic
from planner.owner.client import ServiceClient
from planner.owner.labels import make_labels
from planner.owner.masking import mask_part
from planner.owner.part import load_part
from planner.owner.stable_poses import part_stable_poses
from planner.owner.upload import build_package
from planner.service.http.tokens import add_token
from planner.service.params import PlanParams, RobustnessParams
from planner.service.plan import plan_package
from planner.validate import available_cpus

REPO = Path(__file__).resolve().parents[1]


def small_params(seed: int) -> PlanParams:
    return PlanParams(n=3, min_prob=0.45, contact_cap=800, seed=seed,
                      robustness=RobustnessParams(samples=5))


def start_server(data: Path, workers: int, per_token: int) -> tuple[subprocess.Popen, str]:
    log = data.parent / "server.log"
    with open(log, "wb") as out:
        process = subprocess.Popen(
            [sys.executable, "-m", "ppgp", "serve", "--data", str(data), "--port", "0",
             "--workers", str(workers), "--max-jobs-per-token", str(per_token)],
            cwd=REPO, stdout=out, stderr=subprocess.STDOUT)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        found = re.search(r"serving on (http://\S+)", log.read_text())
        if found:
            return process, found.group(1)
        if process.poll() is not None:
            break
        time.sleep(0.05)
    raise SystemExit(f"the server did not start:\n{log.read_text()}")


def percentiles(values: list[float]) -> dict:
    a = np.asarray(values, dtype=float)
    return {"p50": round(float(np.percentile(a, 50)), 3),
            "p90": round(float(np.percentile(a, 90)), 3),
            "p99": round(float(np.percentile(a, 99)), 3),
            "max": round(float(a.max()), 3)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--clients", type=int, default=16)
    parser.add_argument("--jobs", type=int, default=4, help="jobs per client, one at a time")
    parser.add_argument("--workers", type=int, default=2, help="the server's worker slots")
    parser.add_argument("--output", type=Path, default=REPO / "docs" / "bench_service.json")
    args = parser.parse_args()

    part = load_part("builtin:flange")
    labels = make_labels(part, [{"kind": "feature", "name": "bolt_circle"}])
    package = build_package(part, mask_part(part, labels.private, "hull"),
                            part_stable_poses(part))
    expected = {seed: plan_package(package, "franka_hand", small_params(seed)).to_json().encode()
                for seed in range(args.jobs)}

    with tempfile.TemporaryDirectory() as folder:
        data = Path(folder) / "data"
        tokens = [add_token(data / "tokens.json", f"client{k}") for k in range(args.clients)]
        process, url = start_server(data, args.workers, args.jobs)
        records, errors, lock = [], [], threading.Lock()

        def client(k: int) -> None:
            service = ServiceClient(url, tokens[k], poll=0.2)
            polls = []
            original = service.status

            def timed_status(job_id):
                start = time.perf_counter()
                status = original(job_id)
                polls.append(time.perf_counter() - start)
                return status

            service.status = timed_status
            for seed in range(args.jobs):
                try:
                    start = time.perf_counter()
                    job = service.submit(package, "franka_hand", small_params(seed))
                    submitted = time.perf_counter()
                    done = service.wait(job["id"])
                    grasps = service.grasps(job["id"], done)
                    end = time.perf_counter()
                except Exception as err:  # a lost or failed job is a result here
                    with lock:
                        errors.append(f"client {k} job {seed}: {err}")
                    continue
                with lock:
                    records.append({"client": k, "seed": seed, "id": job["id"],
                                    "correct": grasps == expected[seed],
                                    "submit": submitted - start, "latency": end - start,
                                    "queued": done["seconds"]["queued"],
                                    "running": done["seconds"]["running"]})
            with lock:
                records.append({"polls": polls})

        start = time.perf_counter()
        threads = [threading.Thread(target=client, args=(k,)) for k in range(args.clients)]
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join()
        wall = time.perf_counter() - start
        process.terminate()
        process.wait(timeout=60)
        with sqlite3.connect(data / "jobs.sqlite") as db:
            table = db.execute("SELECT COUNT(*), SUM(state = 'done') FROM jobs").fetchone()
            done_events = dict(db.execute(
                "SELECT job, COUNT(*) FROM events WHERE event = 'done' GROUP BY job"))

    jobs = [r for r in records if "id" in r]
    polls = [t for r in records if "polls" in r for t in r["polls"]]
    total = args.clients * args.jobs
    result = {
        "format": "ppgp.bench_service/1",
        "date": time.strftime("%Y-%m-%d", time.gmtime()),
        "machine": {"cpus": available_cpus(), "python": sys.version.split()[0]},
        "clients": args.clients, "jobs_per_client": args.jobs, "workers": args.workers,
        "job": "builtin:flange hull package (7418 faces, 187 kB), top pose, n = 3, "
               "contact_cap = 800, 5 samples",
        "jobs_submitted": total,
        "jobs_done_correct": sum(r["correct"] for r in jobs),
        "jobs_lost_or_failed": total - len(jobs),
        "errors": errors,
        "distinct_job_ids": len({r["id"] for r in jobs}),
        "server_table": {"jobs": table[0], "done": table[1],
                         "done_once": sum(1 for c in done_events.values() if c == 1)},
        "wall_seconds": round(wall, 2),
        "jobs_per_minute": round(60 * len(jobs) / wall, 1),
        "latency_seconds": percentiles([r["latency"] for r in jobs]),
        "submit_seconds": percentiles([r["submit"] for r in jobs]),
        "status_request_seconds": percentiles(polls),
        "server_queued_seconds": percentiles([r["queued"] for r in jobs]),
        "server_planning_seconds": {"mean": round(statistics.mean(r["running"] for r in jobs),
                                                  3)},
    }
    write_json_atomic(args.output, result)
    print(json.dumps(result, indent=1))
    ok = (result["jobs_done_correct"] == total == result["distinct_job_ids"]
          == result["server_table"]["jobs"] == result["server_table"]["done_once"])
    print(f"{'OK' if ok else 'FAILED'}: {result['jobs_done_correct']} of {total} jobs done and "
          f"correct in {wall:.1f} s ({result['jobs_per_minute']} jobs/min), latency p50 "
          f"{result['latency_seconds']['p50']} s, p99 {result['latency_seconds']['p99']} s "
          f"-> {args.output}")
    if not ok:
        sys.exit(1)


if __name__ == "__main__":
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    main()
