"""Benchmark: why P_S's test refuses force closure on trials that lift.

Run by hand on a finished ``ppgp evaluate CAMPAIGN -o RUN``:

    OMP_NUM_THREADS=1 python benchmarks/bench_verdicts.py RUN [--point noise_scale-1]

For every calibration trial of every part and method (``RUN/work/<part>/
<method>.calibration.trials.jsonl``, or with ``--point`` that sensitivity point's
``sensitivity/<method>.<point>.trials.jsonl``) it takes P_S's verdict on the trial
(:func:`sim.evaluation.comparators.trial_verdicts`, as ``ppgp evaluate`` gives it) and, for the
``no_closure`` ones, closes the jaws at the trial's executed gripper
(:func:`planner.service.robustness.close_jaws` on the contact line, on the package) to say
which condition failed: a jaw ray misses the part, a contact lies on a mask face, a back face,
an inward normal outside the friction cone (by how many degrees beyond it), or the contact
order. It prints the outcomes of the trials under each verdict, then the count of each
reason among the no-closure trials that lifted and those that failed, and the median and
quartiles of the cone excess.
"""

from __future__ import annotations

import argparse
import json
from collections import Counter, defaultdict
from pathlib import Path

import numpy as np

from grippers import ParallelJawGripper
from planner.package import read_package
from planner.roles import ROLE_PUBLIC
from planner.service.rays import RayScene
from planner.service.robustness import close_jaws
from sim.evaluation.comparators import executed_grippers, trial_verdicts
from sim.simulate import read_grasps


def _rows(path: Path) -> list[dict]:
    return [r for r in (json.loads(line) for line in path.read_text().splitlines()
                        if line.strip()) if r["outcome"] != "sim_error"]


def _reasons(package, grasps, rows: list[dict], max_opening: float):
    """(reason, lifted, cone excess in degrees or None) of each trial of ``rows`` (the
    no-closure ones of one method and part, of the grasps of ``grasps``): the first of the
    sample test's conditions that fails at the trial's executed gripper."""
    if not rows:
        return
    T, slides, _ = executed_grippers(grasps, rows)
    axes = T[:, :3, 1]
    closing = close_jaws(RayScene(package.vertices, package.faces),
                         T[:, :3, 3] + slides[:, None] * T[:, :3, 2], axes, max_opening)
    for k, r in enumerate(rows):
        faces, excess = closing.faces[k], None
        if (faces < 0).any():
            reason = "a jaw misses the part"
        elif (package.roles[faces] != ROLE_PUBLIC).any():
            reason = "a contact on a mask face"
        else:
            a1, a2 = closing.normals[k] @ axes[k]
            if not (a1 < 0 < a2):
                reason = "a back face"
            else:
                angle = np.degrees(np.arccos(min(-a1, a2)))
                excess = angle - np.degrees(np.arctan(r["mu"]))
                reason = ("a normal outside the friction cone" if excess > 0
                          else "the contact order")
        yield reason, r["outcome"] == "success", excess


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", type=Path, help="the -o folder of a finished ppgp evaluate")
    parser.add_argument("--point", help="a sensitivity point's trials, e.g. noise_scale-1")
    args = parser.parse_args()
    outcomes, counts, excess = defaultdict(Counter), defaultdict(Counter), defaultdict(list)
    for folder in sorted((args.run / "work").iterdir()):
        for log in sorted(folder.glob("*.calibration.trials.jsonl")):
            method = log.name.split(".")[0]
            if args.point:
                log = folder / "sensitivity" / f"{method}.{args.point}.trials.jsonl"
            rows = _rows(log) if log.is_file() else []
            if not rows:
                continue
            path = folder / f"tau0.{method}.grasps.json"
            plan, package = json.loads(path.read_text()), read_package(folder / f"{method}.ppgp")
            gripper = ParallelJawGripper.from_dict(plan["gripper"])
            grasps = read_grasps(path)
            verdicts = trial_verdicts(package, gripper, plan, grasps, rows)
            for r, v in zip(rows, verdicts):
                outcomes[v][r["outcome"]] += 1
            refused = [r for r, v in zip(rows, verdicts) if v == "no_closure"]
            for reason, lifted, beyond in _reasons(package, grasps, refused, gripper.max_opening):
                counts[reason]["lifted" if lifted else "failed"] += 1
                if beyond is not None:
                    excess[lifted].append(beyond)
    for verdict, c in outcomes.items():
        print(f"{verdict}: " + ", ".join(f"{o} {n}" for o, n in c.most_common()))
    for reason, c in counts.items():
        print(f"{reason:38s} lifted {c['lifted']:5d}  failed {c['failed']:5d}")
    for lifted, values in excess.items():
        q1, median, q3 = np.percentile(values, [25, 50, 75])
        print(f"cone excess, {'lifted' if lifted else 'failed'}: median {median:.1f} degrees "
              f"(quartiles {q1:.1f}, {q3:.1f}), {len(values)} trials")


if __name__ == "__main__":
    main()
