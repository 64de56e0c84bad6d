"""Benchmark: P_F and P_S computed at the execution noise, scored against a campaign's trials.

Run by hand on a finished ``ppgp evaluate CAMPAIGN --sensitivity -o RUN``:

    OMP_NUM_THREADS=1 python benchmarks/bench_noise_match.py RUN [--samples 100]

``ppgp evaluate`` now scores P_F, P_S and E_S at the execution noise itself (comparators
``p_f_exec``, ``p_s_exec``, ``e_s_exec``: :func:`sim.evaluation.comparators.execution_scores`);
this rescoring is for a run made before that, or at another ``--samples``. It asks what a
planner told the execution noise would predict: for every calibration grasp of every part and
method (``RUN/work/<part>/tau0.<method>.grasps.json``, on the package ``<method>.ppgp`` the
planner saw), P_F, P_S and the robust epsilon E_S from the same ``--samples`` in-plane noise
samples (:func:`sim.evaluation.comparators.execution_scores`) with the sigmas and friction
the trials ran with (each trial row's ``noise``), once per execution: the calibration trials
(``<method>.calibration.trials.jsonl``) and each sensitivity point's
(``sensitivity/<method>.<point>.trials.jsonl``). Per execution it prints the trial-level AUC,
pooled and within part, of the plan's own P_F, of P_F, P_S and E_S at the execution noise,
and the paired gains of P_S over P_F and of E_S over P_S at that noise, with the
cluster-bootstrap intervals of
:func:`sim.evaluation.calibration.calibration_report` (1,000 resamples, 95 %).
``--margin-zero`` also scores P_S with each pose's clearance margin set to 0 (the same samples:
what P_S would rank without the margin in its sampled grippers) and its paired gain over P_S.
"""

from __future__ import annotations

import argparse
import json
from collections import defaultdict
from dataclasses import replace
from pathlib import Path

import numpy as np

from grippers import ParallelJawGripper
from planner.package import read_package
from sim.evaluation.calibration import calibration_report, paired_auc_difference
from sim.evaluation.comparators import execution_scores
from sim.simulate import read_grasps


def _rows(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def _scores(folder: Path, method: str, rows: list[dict], samples: int, seed: int,
            margin_zero: bool = False) -> dict:
    """{(pose_id, grasp_id): {"p_f_exec", "p_s_exec", "e_s_exec"}} at the noise of ``rows``
    (one execution, one noise): :func:`sim.evaluation.comparators.execution_scores`, as
    ``ppgp evaluate``; with ``margin_zero`` at clearance margin 0 in every pose."""
    path = folder / f"tau0.{method}.grasps.json"
    plan, grasps = json.loads(path.read_text()), read_grasps(path)
    wanted = defaultdict(set)
    for r in rows:
        wanted[r["pose_id"]].add(r["grasp_id"])
    chosen = tuple({**pose, "grasps": [g for g in pose["grasps"]
                                        if g["id"] in wanted[pose["pose_id"]]],
                    **({"clearance_margin": 0.0} if margin_zero else {})}
                   for pose in grasps.poses)
    return execution_scores(read_package(folder / f"{method}.ppgp"),
                            ParallelJawGripper.from_dict(plan["gripper"]), plan,
                            replace(grasps, poses=chosen), rows[0]["noise"], seed, method,
                            samples)


def _auc(report: dict, key: str) -> str:
    s = report[key]
    return f"{s['value']:.3f} [{s['lo']:.3f}, {s['hi']:.3f}]"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", type=Path, help="the -o folder of a finished ppgp evaluate")
    parser.add_argument("--samples", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--margin-zero", action="store_true",
                        help="also score P_S with the clearance margin at 0")
    args = parser.parse_args()
    keys = ("plan_p_f", "p_f", "p_s", "e_s") + (("p_s0",) if args.margin_zero else ())
    gains = (("p_f", "p_s"), ("p_s", "e_s")) + ((("p_s", "p_s0"),) if args.margin_zero else ())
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
                scores = _scores(folder, method, rows, args.samples, args.seed)
                zero = (_scores(folder, method, rows, args.samples, args.seed, True)
                        if args.margin_zero else {})
                for r in rows:
                    key = (r["pose_id"], r["grasp_id"])
                    score = scores[key]
                    executions[name].append({"part": folder.name, "method": method,
                                             "grasp": f"{method}/{r['pose_id']}/{r['grasp_id']}",
                                             "plan_p_f": r["p_f"], "p_f": score["p_f_exec"],
                                             "p_s": score["p_s_exec"], "e_s": score["e_s_exec"],
                                             **({"p_s0": zero[key]["p_s_exec"]} if zero else {}),
                                             "success": r["outcome"] == "success"})
        print(f"scored {folder.name}", flush=True)
    for name, rows in executions.items():
        outcome = np.array([r["success"] for r in rows])
        part = np.array([r["part"] for r in rows], dtype=object)
        grasp = np.array([r["grasp"] for r in rows], dtype=object)

        def rng():
            return np.random.default_rng([args.seed, 17])

        print(f"\n{name}: {len(rows)} trials, lift rate {outcome.mean():.3f}")
        for key in keys:
            values = np.array([r[key] for r in rows])
            report = calibration_report(values, outcome, part, grasp, rng(),
                                        probability=key != "e_s")
            print(f"  {key:9s} AUC {_auc(report, 'auc')}, within part "
                  f"{_auc(report, 'auc_within_part')}")
        for base, key in gains:
            gain = paired_auc_difference(np.array([r[base] for r in rows]),
                                         np.array([r[key] for r in rows]), outcome, part, grasp,
                                         rng())
            print(f"  {key} - {base} at this noise: AUC {_auc(gain, 'auc')}, within part "
                  f"{_auc(gain, 'auc_within_part')}")


if __name__ == "__main__":
    main()
