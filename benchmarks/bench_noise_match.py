"""Benchmark: P_F and P_S computed at the execution noise, scored against a campaign's trials.

Run by hand on a finished ``ppgp evaluate CAMPAIGN --sensitivity -o RUN``:

    OMP_NUM_THREADS=1 python benchmarks/bench_noise_match.py RUN [--samples 100]

The comparators of ``ppgp evaluate`` score the plan's P_F and P_S, both computed under the
plan's noise model (5 mm, 0.1 rad, sigma_mu 0.1), against trials run at a fraction of it. This
asks what a planner told the execution noise would predict: for every calibration grasp of
every part and method (``RUN/work/<part>/tau0.<method>.grasps.json``, on the package
``<method>.ppgp`` the planner saw), P_F and P_S from the same ``--samples`` in-plane noise
samples (:func:`planner.service.robustness.probability_success`) with the sigmas and friction
the trials ran with (each trial row's ``noise``), once per execution: the calibration trials
(``<method>.calibration.trials.jsonl``) and each sensitivity point's
(``sensitivity/<method>.<point>.trials.jsonl``). Per execution it prints the trial-level AUC,
pooled and within part, of the plan's own P_F, of P_F and P_S at the execution noise, and the
paired gain of P_S over P_F at that noise, with the cluster-bootstrap intervals of
:func:`sim.evaluation.calibration.calibration_report` (1,000 resamples, 95 %).
"""

from __future__ import annotations

import argparse
import json
from collections import defaultdict
from pathlib import Path

import numpy as np

from grippers import ParallelJawGripper
from planner.package import read_package
from planner.service.params import RobustnessParams
from planner.service.rays import RayScene
from planner.service.robustness import probability_success
from sim.evaluation.calibration import calibration_report, paired_auc_difference
from sim.evaluation.comparators import plan_checker

NOISE_KEYS = {"sigma_gripper_translation": "gripper_translation_sigma",
              "sigma_gripper_rotation": "gripper_rotation_sigma",
              "sigma_object_translation": "object_translation_sigma",
              "sigma_object_rotation": "object_rotation_sigma",
              "sigma_mu": "mu_sigma", "mu": "mu"}
"""RobustnessParams field: the trial row's ``noise`` key it is taken from."""


def _rows(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def _scores(folder: Path, method: str, rows: list[dict], samples: int) -> dict:
    """{(pose_id, grasp_id): (p_f, p_s)} at the noise of ``rows`` (one execution, one noise)."""
    plan = json.loads((folder / f"tau0.{method}.grasps.json").read_text())
    package = read_package(folder / f"{method}.ppgp")
    noise = rows[0]["noise"]
    params = RobustnessParams(samples=samples,
                              **{field: noise[key] for field, key in NOISE_KEYS.items()})
    gripper = ParallelJawGripper.from_dict(plan["gripper"])
    scene = RayScene(package.vertices, package.faces)
    wanted = defaultdict(set)
    for r in rows:
        wanted[r["pose_id"]].add(r["grasp_id"])
    out = {}
    for pose in plan["poses"]:
        chosen = [g for g in pose["grasps"] if g["id"] in wanted[pose["pose_id"]]]
        if not chosen:
            continue

        def stack(key):
            return np.array([g[key] for g in chosen], dtype=np.float64)

        rng = np.random.default_rng([pose["pose_id"], len(chosen)])
        checker = plan_checker(package, gripper, plan["parameters"], pose)
        p_f, p_s = probability_success(scene, package.roles, checker, stack("center"),
                                       stack("axis"), stack("width"), pose["T_table_part"],
                                       params, rng)
        for k, g in enumerate(chosen):
            out[(pose["pose_id"], g["id"])] = (float(p_f[k]), float(p_s[k]))
    return out


def _auc(report: dict, key: str) -> str:
    s = report[key]
    return f"{s['value']:.3f} [{s['lo']:.3f}, {s['hi']:.3f}]"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", type=Path, help="the -o folder of a finished ppgp evaluate")
    parser.add_argument("--samples", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    executions = defaultdict(list)  # name: trial rows with part, method and the four scores
    for folder in sorted((args.run / "work").iterdir()):
        for log in sorted(folder.glob("*.calibration.trials.jsonl")):
            method = log.name.split(".")[0]
            logs = [("campaign", log)] + [
                (p.name.split(".", 1)[1].removesuffix(".trials.jsonl"), p)
                for p in sorted((folder / "sensitivity").glob(f"{method}.noise_scale-*"))]
            for name, path in logs:
                rows = [r for r in _rows(path) if r["outcome"] != "sim_error"]
                if not rows:
                    continue
                scores = _scores(folder, method, rows, args.samples)
                for r in rows:
                    p_f, p_s = scores[(r["pose_id"], r["grasp_id"])]
                    executions[name].append({"part": folder.name, "method": method,
                                             "grasp": f"{method}/{r['pose_id']}/{r['grasp_id']}",
                                             "plan_p_f": r["p_f"], "p_f": p_f, "p_s": p_s,
                                             "success": r["outcome"] == "success"})
        print(f"scored {folder.name}", flush=True)
    for name, rows in executions.items():
        outcome = np.array([r["success"] for r in rows])
        part = np.array([r["part"] for r in rows], dtype=object)
        grasp = np.array([r["grasp"] for r in rows], dtype=object)

        def rng():
            return np.random.default_rng([args.seed, 17])

        print(f"\n{name}: {len(rows)} trials, lift rate {outcome.mean():.3f}")
        for key in ("plan_p_f", "p_f", "p_s"):
            values = np.array([r[key] for r in rows])
            report = calibration_report(values, outcome, part, grasp, rng())
            print(f"  {key:9s} AUC {_auc(report, 'auc')}, within part "
                  f"{_auc(report, 'auc_within_part')}")
        gain = paired_auc_difference(np.array([r["p_f"] for r in rows]),
                                     np.array([r["p_s"] for r in rows]), outcome, part, grasp,
                                     rng())
        print(f"  P_S - P_F at this noise: AUC {_auc(gain, 'auc')}, within part "
              f"{_auc(gain, 'auc_within_part')}")


if __name__ == "__main__":
    main()
