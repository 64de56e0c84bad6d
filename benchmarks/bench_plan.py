"""Benchmark: the planning service (Algorithm 1) on upload packages.

Run by hand (one BLAS thread, as the planner's workers use):

    OMP_NUM_THREADS=1 python benchmarks/bench_plan.py            # speed table
    OMP_NUM_THREADS=1 python benchmarks/bench_plan.py --coverage # every shared part x method

The speed table plans the most probable stable pose of unmasked packages at n = 10,000 and
25 samples on the built-in parts and six shared parts, and prints per part: faces, candidate
generation seconds, P_F grasps per second (25 samples, one process), seconds for the pose,
candidates evaluated per second (candidates looked at over the pose's seconds, which include
subdivision and candidate generation), seconds per returned grasp (the pose's seconds over the
grasps it returned), and the process's peak memory. ``--coverage`` masks every shared
part with a box label over the first third of its longest axis with each method and plans all
poses at ``--n`` grasps (default 1,000), printing how many grasps each returns.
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
from planner.service.plan import PlanParams, plan_grasps
from planner.service.rays import RayScene
from planner.service.robustness import RobustnessParams, probability_force_closure
from planner.service.subdivide import subdivide

SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "parts"
SPEED_SHARED = ["gello_franka_l6", "odri_frame_connector", "so101_upper_arm", "tm_featuretype",
                "ariac_pump_body", "gello_gripper_handle"]


def shared_files() -> dict[str, Path]:
    with open(SHARED / "MANIFEST.tsv", newline="") as fh:
        return {row["name"]: SHARED / row["file"] for row in csv.DictReader(fh, delimiter="\t")}


def package_of(part, private, method):
    poses = part_stable_poses(part)
    return build_package(part, mask_part(part, private, method), poses)


def peak_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def pf_rate(package, gripper, count=20000) -> float:
    """P_F grasps per second (25 samples, one process) on the package's first candidates."""
    v, f, r, _ = subdivide(package.vertices, package.faces, package.roles, 0.02)
    contacts = candidate_contacts(v, f, r, np.random.default_rng(0))
    pairs, _ = antipodal_pairs(contacts, 0.002, gripper.max_opening, 0.5)
    centers, axes, _ = grasps_from_pairs(contacts, pairs[:count])
    scene = RayScene(package.vertices, package.faces)
    start = time.perf_counter()
    probability_force_closure(scene, package.roles, centers, axes, gripper.max_opening,
                              RobustnessParams(), np.random.default_rng(0))
    return len(centers) / (time.perf_counter() - start)


def speed_table(gripper) -> None:
    files = shared_files()
    specs = [f"builtin:{n}" for n in BUILTIN_NAMES] + [str(files[n]) for n in SPEED_SHARED]
    print(f"{'part':28s} {'faces':>6s} {'P_F/s':>8s} {'pose s':>7s} {'cand/s':>8s} "
          f"{'grasps':>6s} {'s/grasp':>8s} {'peak MB':>8s}")
    pose_seconds, rates = [], []
    for spec in specs:
        part = load_part(spec)
        package = package_of(part, np.zeros(len(part.mesh.faces), bool), "delete")
        rate = pf_rate(package, gripper)
        top = package.poses[0].probability
        start = time.perf_counter()
        document = plan_grasps(package, gripper, PlanParams(n=10000, min_prob=top))
        seconds = time.perf_counter() - start
        cand = document["candidates"]
        pose = document["poses"][0]
        grasps = len(pose["grasps"])
        pose_seconds.append(seconds)
        rates.append(rate)
        per = f"{seconds / grasps:8.5f}" if grasps else "       -"
        evaluated = pose["counts"]["evaluated"]
        print(f"{part.name:28s} {len(part.mesh.faces):6d} {rate:8.0f} {seconds:7.2f} "
              f"{evaluated / seconds:8.0f} {grasps:6d} {per} {peak_mb():8.0f}   "
              f"({cand['antipodal']} antipodal candidates, {evaluated} evaluated)")
    print(f"P_F: median {statistics.median(rates):.0f} grasps/s, slowest {min(rates):.0f}; "
          f"one pose at n = 10000: median {statistics.median(pose_seconds):.2f} s, worst "
          f"{max(pose_seconds):.2f} s; peak memory {peak_mb():.0f} MB")


def coverage_run(gripper, n: int) -> None:
    empty = 0
    for name, path in shared_files().items():
        part = load_part(path)
        row = []
        for method in METHODS:
            start = time.perf_counter()
            document = plan_grasps(package_of(part, first_third(part), method), gripper,
                                   PlanParams(n=n))
            counts = [len(p["grasps"]) for p in document["poses"]]
            empty += sum(counts) == 0
            row.append(f"{method} {sum(counts):6d} in {time.perf_counter() - start:5.1f} s")
        print(f"{name:30s} " + "  ".join(row))
    print(f"packages with no grasp at all: {empty}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--coverage", action="store_true")
    parser.add_argument("--n", type=int, default=1000)
    parser.add_argument("--gripper", default="franka_hand")
    args = parser.parse_args()
    gripper = load_gripper(args.gripper)
    if args.coverage:
        coverage_run(gripper, args.n)
    else:
        speed_table(gripper)


if __name__ == "__main__":
    main()
