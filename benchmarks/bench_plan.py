"""Benchmark: the planning service (Algorithm 1) on upload packages.

Run by hand (one BLAS thread, as the planner's workers use):

    OMP_NUM_THREADS=1 python benchmarks/bench_plan.py            # speed table
    OMP_NUM_THREADS=1 python benchmarks/bench_plan.py --coverage # every shared part x method

The speed table plans the most probable stable pose of unmasked packages at n = 10,000 and
25 samples on the built-in parts and six shared parts, and prints per part: faces, P_F grasps
per second (25 samples, one process), P_S grasps per second (25 samples, one process, on
collision-free candidates of the pose), seconds for the pose with ``--metric pf`` (one
process) and with ``--metric ps`` (``--ps-workers``, default 2), candidates evaluated per second
and seconds per returned grasp (both of the pf plan; the pose's seconds include subdivision
and candidate generation), and the process's peak memory. ``--margin`` sets the clearance
margin of every plan (default: the planner's). ``--coverage`` masks every shared
part with a box label over the first third of its longest axis with each method and plans all
poses at ``--n`` grasps (default 1,000), printing how many grasps each returns (in all poses,
in the most probable one, and how many of them slid along the pads); ``--parts NAME ...``
restricts it to those shared parts. ``--simulate K --out DIR`` then tries the K best grasps of
each package's most probable pose on the TRUE part in PyBullet (``ppgp simulate``'s trial as
the evaluation's Table I runs it: nominal execution, lift and hold, no tugs; logs
``DIR/PART.METHOD.trials.jsonl``, resumed) and prints how many lifted, and at the end the
packages whose top-pose grasps all failed.
"""

from __future__ import annotations

import argparse
import csv
import resource
import statistics
import time
from pathlib import Path

import numpy as np

from bench_masking import first_third  # the same label as the masking benchmark
from grippers import load_gripper
from planner.owner.builtin import BUILTIN_NAMES
from planner.owner.masking import METHODS, mask_part
from planner.owner.part import load_part
from planner.owner.stable_poses import part_stable_poses
from planner.owner.upload import build_package
from planner.service.candidates import antipodal_pairs, candidate_contacts, grasps_from_pairs
from planner.service.collision import CollisionChecker
from planner.service.plan import PlanParams, plan_grasps
from planner.service.rays import RayScene
from planner.service.robustness import (
    RobustnessParams,
    probability_force_closure,
    probability_success,
)
from planner.service.subdivide import subdivide
from sim.body import DEFAULT_DENSITY
from sim.simulate import simulate

SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "parts"
SPEED_SHARED = ["gello_franka_l6", "odri_frame_connector", "so101_upper_arm", "tm_featuretype",
                "ariac_pump_body", "gello_gripper_handle"]


def shared_files() -> dict[str, Path]:
    with open(SHARED / "MANIFEST.tsv", newline="") as fh:
        return {row["name"]: SHARED / row["file"] for row in csv.DictReader(fh, delimiter="\t")}


def package_of(part, private, method):
    poses = part_stable_poses(part)
    return build_package(part, mask_part(part, private, method), poses)


DENSITY = {"tm_dowel_pin": 7850.0}
"""kg/m^3 of the shared parts whose default density misrepresents them in physics: the steel
dowel pin weighs 0.33 g at 1200 and the fingers pass through it (campaigns/catalogue.toml)."""


def lifted_top_pose(part, document: dict, k: int, log: Path) -> tuple[int, int]:
    """(lifted, trials) of the ``k`` best grasps of ``document``'s most probable pose (its
    first) on the TRUE ``part``, lifted and held without tugs, logged to ``log`` (resumed)."""
    top = {**document, "poses": document["poses"][:1]}
    run = simulate(part, top, log, max_grasps=k, tug_k=0.0,
                   density=DENSITY.get(part.name, DEFAULT_DENSITY))
    return sum(r["outcome"] == "success" for r in run.rows), len(run.rows)


def peak_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def first_candidates(package, gripper, count=20000):
    """(centers, axes, widths) of the package's first ``count`` antipodal candidates."""
    v, f, r, _ = subdivide(package.vertices, package.faces, package.roles, 0.02)
    contacts = candidate_contacts(v, f, r, np.random.default_rng(0))
    pairs, _ = antipodal_pairs(contacts, 0.002, gripper.max_opening, 0.5)
    return grasps_from_pairs(contacts, pairs[:count])


def pf_rate(package, gripper, count=20000) -> float:
    """P_F grasps per second (25 samples, one process) on the package's first candidates."""
    centers, axes, _ = first_candidates(package, gripper, count)
    scene = RayScene(package.vertices, package.faces)
    start = time.perf_counter()
    probability_force_closure(scene, package.roles, centers, axes, gripper.max_opening,
                              RobustnessParams(), np.random.default_rng(0))
    return len(centers) / (time.perf_counter() - start)


def ps_rate(package, gripper, margin, count=2000) -> float:
    """P_S grasps per second (25 samples, one process) on up to ``count`` candidates that pass
    the nominal collision check in the most probable pose (the ones a plan computes it for)."""
    centers, axes, widths = first_candidates(package, gripper)
    pose = package.poses[0].T_table_part
    checker = CollisionChecker(package.vertices, package.faces, gripper, margin=margin)
    frames = checker.grasp_frames(centers, axes, widths, pose)[2]
    free = np.flatnonzero(checker.check(frames, widths, pose).free)[:count]
    scene = RayScene(package.vertices, package.faces)
    start = time.perf_counter()
    probability_success(scene, package.roles, checker, centers[free], axes[free], widths[free],
                        pose, RobustnessParams(), np.random.default_rng(0))
    return len(free) / (time.perf_counter() - start)


def plan_top_pose(package, gripper, workers, **params) -> tuple[dict, float]:
    """The plan of the most probable pose at n = 10,000 and its wall-clock seconds."""
    top = package.poses[0].probability
    start = time.perf_counter()
    document = plan_grasps(package, gripper, PlanParams(n=10000, min_prob=top, **params),
                           workers=workers)
    return document, time.perf_counter() - start


def speed_table(gripper, margin, ps_workers) -> None:
    files = shared_files()
    specs = [f"builtin:{n}" for n in BUILTIN_NAMES] + [str(files[n]) for n in SPEED_SHARED]
    print(f"{'part':28s} {'faces':>6s} {'P_F/s':>8s} {'P_S/s':>7s} {'pf s':>6s} {'ps s':>6s} "
          f"{'cand/s':>8s} {'grasps':>6s} {'s/grasp':>8s} {'peak MB':>8s}")
    pf_seconds, ps_seconds, rates, ps_rates = [], [], [], []
    for spec in specs:
        part = load_part(spec)
        package = package_of(part, np.zeros(len(part.mesh.faces), bool), "delete")
        rate = pf_rate(package, gripper)
        s_rate = ps_rate(package, gripper, margin)
        document, seconds = plan_top_pose(package, gripper, 1, clearance_margin=margin)
        ps_document, ps_secs = plan_top_pose(package, gripper, ps_workers, metric="ps",
                                             clearance_margin=margin)
        cand = document["candidates"]
        pose = document["poses"][0]
        grasps = len(pose["grasps"])
        pf_seconds.append(seconds)
        ps_seconds.append(ps_secs)
        rates.append(rate)
        ps_rates.append(s_rate)
        per = f"{seconds / grasps:8.5f}" if grasps else "       -"
        evaluated = pose["counts"]["evaluated"]
        ps_grasps = len(ps_document["poses"][0]["grasps"])
        print(f"{part.name:28s} {len(part.mesh.faces):6d} {rate:8.0f} {s_rate:7.0f} "
              f"{seconds:6.2f} {ps_secs:6.2f} {evaluated / seconds:8.0f} {grasps:6d} {per} "
              f"{peak_mb():8.0f}   ({cand['antipodal']} antipodal candidates, {evaluated} "
              f"evaluated; ps: {ps_grasps} grasps)")
    print(f"P_F: median {statistics.median(rates):.0f} grasps/s, slowest {min(rates):.0f}; "
          f"P_S: median {statistics.median(ps_rates):.0f} grasps/s, slowest "
          f"{min(ps_rates):.0f}; one pose at n = 10000: pf median "
          f"{statistics.median(pf_seconds):.2f} s, worst {max(pf_seconds):.2f} s; ps "
          f"({ps_workers} workers) median {statistics.median(ps_seconds):.2f} s, worst "
          f"{max(ps_seconds):.2f} s; peak memory {peak_mb():.0f} MB")


def coverage_run(gripper, n: int, margin: float, parts: list[str] | None, simulate_k: int = 0,
                 out: Path | None = None) -> None:
    empty, failed = 0, []
    files = shared_files()
    unknown = sorted(set(parts or []) - set(files))
    if unknown:
        raise SystemExit(f"--parts: no shared part named {', '.join(unknown)}")
    for name, path in files.items():
        if parts and name not in parts:
            continue
        part = load_part(path)
        row = []
        for method in METHODS:
            start = time.perf_counter()
            document = plan_grasps(package_of(part, first_third(part), method), gripper,
                                   PlanParams(n=n, clearance_margin=margin))
            counts = [len(p["grasps"]) for p in document["poses"]]
            empty += sum(counts) == 0
            slid = sum(g["slide"] > 0 for p in document["poses"] for g in p["grasps"])
            row.append(f"{method} {sum(counts):6d} (top {counts[0]:4d}, slid {slid:5d}) in "
                       f"{time.perf_counter() - start:5.1f} s")
            if simulate_k and counts[0]:
                lifted, tried = lifted_top_pose(part, document, simulate_k,
                                                out / f"{name}.{method}.trials.jsonl")
                row.append(f"lifted {lifted}/{tried}")
                if lifted == 0:
                    failed.append(f"{name} {method}")
        print(f"{name:30s} " + "  ".join(row), flush=True)
    print(f"packages with no grasp at all: {empty}")
    if simulate_k:
        print(f"packages whose top-pose grasps all failed: {len(failed)} "
              f"{', '.join(failed)}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--coverage", action="store_true")
    parser.add_argument("--n", type=int, default=1000)
    parser.add_argument("--gripper", default="franka_hand")
    parser.add_argument("--margin", type=float, default=PlanParams().clearance_margin)
    parser.add_argument("--ps-workers", type=int, default=2)
    parser.add_argument("--parts", nargs="+", metavar="NAME",
                        help="--coverage on these shared parts only (MANIFEST.tsv names)")
    parser.add_argument("--simulate", type=int, default=0, metavar="K",
                        help="--coverage: simulate the K best grasps of each top pose")
    parser.add_argument("--out", type=Path, help="--simulate: folder of the trial logs")
    args = parser.parse_args()
    gripper = load_gripper(args.gripper)
    if args.simulate and not (args.coverage and args.out):
        parser.error("--simulate needs --coverage and --out DIR")
    if args.coverage:
        if args.out:
            args.out.mkdir(parents=True, exist_ok=True)
        coverage_run(gripper, args.n, args.margin, args.parts, args.simulate, args.out)
    else:
        speed_table(gripper, args.margin, args.ps_workers)


if __name__ == "__main__":
    main()
