"""Benchmark: simulated grasp trials per second on one core, and the coacd cost per part.

Run by hand: ``OMP_NUM_THREADS=1 python benchmarks/bench_trials.py [--parts SPEC ...]
[--grasps 40] [--cache DIR] [--threshold 0.05] [--shake] [--iterations 50] [--tug-k 2]
[--noise none|plan] [--noise-scale S] [--repeats K] [--spread] [--density KG_M3]``.

For each part (default: a 40 x 40 x 80 mm box, the default built-in part and four shared
parts, three of them with many coacd pieces) it

1. loads the part and times :func:`sim.body.prepare_part_body` twice: the first call runs
   coacd (into a fresh temporary cache unless ``--cache`` is given; "coacd s" wall and
   "cpu s" process CPU), the second ("cached s") reads the cache;
2. plans grasps on the unmasked part (an empty label, ``delete`` masking is then the identity)
   with :func:`planner.service.plan.plan_grasps`, franka_hand, up to ``--grasps`` per pose
   over the poses with probability >= 0.01, and keeps the first ``--grasps`` of them in pose
   order; with ``--spread`` instead it plans the most probable pose at tau 0 (n = 1,000) and
   keeps ``--grasps`` grasps at evenly spaced ranks of P_F, so that they span its range;
3. runs them as ``ppgp simulate`` does, in this process (one DIRECT client): each pose
   settled once (:func:`sim.trial.settle_pose`), then :func:`sim.trial.run_trial` from the
   settled pose, ``--repeats`` times per grasp with the seeds and execution noise of
   ``ppgp simulate --noise ... --repeats ... --tug-k ...``, and reports wall-clock and CPU
   trials per second (settling included), the mean steps per trial, the outcome counts, the
   success rate and the trial-level ROC AUC of P_F against success
   (:func:`sim.evaluation.calibration.roc_auc`, "-" when every trial has the same outcome).

It prints wall-clock and process CPU rates: on a machine shared with other jobs the CPU rate is
the fair one.
"""

from __future__ import annotations

import argparse
import collections
import dataclasses
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np
import trimesh

from grippers import load_gripper
from planner.owner.masking import mask_part
from planner.owner.part import load_part
from planner.owner.stable_poses import part_stable_poses
from planner.owner.upload import build_package
from planner.service.plan import PlanParams, plan_grasps
from sim.body import DEFAULT_DENSITY, DEFAULT_MU, DEFAULT_THRESHOLD, DEFAULT_TUG_K, prepare_part_body
from sim.evaluation.calibration import roc_auc
from sim.perturbation import NOISE_MODES, noise_settings
from sim.simulate import trial_seed
from sim.trial import TrialSettings, run_trial, settle_pose

SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "parts"
DEFAULT_PARTS = ["box", "builtin:flange"] + [
    str(SHARED / f"{name}.stl") for name in ("gello_franka_l6", "so101_motor_holder",
                                             "ariac_pump_body", "tm_angle_block")]


def _box(folder: Path) -> str:
    path = folder / "box_40x40x80.stl"
    trimesh.creation.box([0.04, 0.04, 0.08]).export(path)
    return str(path)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--parts", nargs="+", default=DEFAULT_PARTS,
                        help="part files, builtin:NAME, or 'box' (default: %(default)s)")
    parser.add_argument("--grasps", type=int, default=40, help="trials per part")
    parser.add_argument("--cache", default=None,
                        help="coacd cache folder (default: a fresh temporary one)")
    parser.add_argument("--iterations", type=int, default=TrialSettings().solver_iterations)
    parser.add_argument("--shake", action="store_true")
    parser.add_argument("--threshold", type=float, default=DEFAULT_THRESHOLD,
                        help="coacd concavity threshold (default: %(default)s)")
    parser.add_argument("--tug-k", type=float, default=DEFAULT_TUG_K,
                        help="tug force in part weights, 0 for none (default: %(default)s)")
    parser.add_argument("--noise", choices=NOISE_MODES, default="none")
    parser.add_argument("--noise-scale", type=float, default=None)
    parser.add_argument("--repeats", type=int, default=1, help="trials per grasp")
    parser.add_argument("--density", type=float, default=DEFAULT_DENSITY,
                        help="kg/m^3 of every part body (7850 for steel)")
    parser.add_argument("--spread", action="store_true",
                        help="grasps spread over P_F of a tau-0 plan of the top pose")
    args = parser.parse_args()
    scratch = Path(tempfile.mkdtemp(prefix="ppgp-bench-"))
    cache = Path(args.cache) if args.cache else scratch / "cache"
    gripper = load_gripper("franka_hand")
    settings = TrialSettings(solver_iterations=args.iterations, shake=args.shake,
                             tug_k=args.tug_k)
    print(f"solver iterations {settings.solver_iterations}, shake {settings.shake}, "
          f"tug_k {settings.tug_k}, noise {args.noise} x{args.noise_scale or 1}, "
          f"repeats {args.repeats}, cache {cache}")
    print(f"{'part':26s} {'pieces':>6s} {'coacd s':>8s} {'cpu s':>6s} {'cached s':>8s} "
          f"{'trials':>6s} {'trials/s':>8s} {'cpu t/s':>7s} {'steps':>5s} {'rate':>5s} "
          f"{'AUC':>5s}  outcomes")
    try:
        for spec in args.parts:
            _bench(spec, scratch, cache, gripper, settings, args)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


def _bench(spec: str, scratch: Path, cache: Path, gripper, settings: TrialSettings,
           args) -> None:
    grasps, threshold = args.grasps, args.threshold
    part = load_part(_box(scratch) if spec == "box" else spec)
    t0, c0 = time.perf_counter(), time.process_time()
    body = prepare_part_body(part, cache_dir=cache, threshold=threshold, density=args.density)
    first, first_cpu = time.perf_counter() - t0, time.process_time() - c0
    t0 = time.perf_counter()
    body = prepare_part_body(part, cache_dir=cache, threshold=threshold, density=args.density)
    cached = time.perf_counter() - t0
    poses = part_stable_poses(part)
    masked = mask_part(part, np.zeros(len(part.mesh.faces), dtype=bool), "delete")
    package = build_package(part, masked, poses)
    if args.spread:
        document = plan_grasps(package, gripper, PlanParams(n=1000, tau=0.0))
        pose = max(document["poses"], key=lambda q: q["probability"])
        ranked = sorted(pose["grasps"], key=lambda g: g["p_f"])
        picks = np.unique(np.linspace(0, len(ranked) - 1, min(grasps, len(ranked))).astype(int))
        jobs = [(pose["pose_id"], pose["T_table_part"], ranked[i]) for i in picks]
    else:
        document = plan_grasps(package, gripper, PlanParams(n=grasps))
        jobs = [(pose["pose_id"], pose["T_table_part"], grasp)
                for pose in document["poses"] for grasp in pose["grasps"]][:grasps]
    noise = noise_settings(args.noise, document["parameters"]["robustness"], DEFAULT_MU,
                           args.noise_scale)
    settings = dataclasses.replace(settings, **noise)
    if not jobs:
        print(f"{part.name:26s} no grasps planned")
        return
    outcomes: collections.Counter = collections.Counter()
    steps, scores, lifted = 0, [], []
    wall, cpu = time.perf_counter(), time.process_time()
    settled: dict = {}
    for pose_id, T, grasp in jobs:
        if pose_id not in settled:
            settled[pose_id] = settle_pose(body, T, settings)
        for repeat in range(args.repeats):
            row = run_trial(body, gripper.to_dict(), pose_id, T, grasp, settings,
                            seed=trial_seed(0, pose_id, grasp["id"], repeat),
                            settled=settled[pose_id])
            outcomes[row["outcome"]] += 1
            steps += row["steps"]
            scores.append(grasp["p_f"])
            lifted.append(row["outcome"] == "success")
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    n = len(lifted)
    auc = roc_auc(scores, lifted)
    summary = ", ".join(f"{k} {v}" for k, v in outcomes.most_common())
    print(f"{part.name:26s} {body.pieces:6d} {first:8.2f} {first_cpu:6.1f} {cached:8.4f} "
          f"{n:6d} {n / wall:8.1f} {n / cpu:7.1f} {steps / n:5.0f} {sum(lifted) / n:5.2f} "
          f"{'-' if auc is None else format(auc, '.2f'):>5s}  {summary}; P_F "
          f"{min(scores):.2f}-{max(scores):.2f}", flush=True)


if __name__ == "__main__":
    main()
