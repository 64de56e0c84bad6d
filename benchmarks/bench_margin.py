"""Benchmark: what the clearance margin costs, in grasps on the most probable stable pose.

Run by hand: ``OMP_NUM_THREADS=1 python benchmarks/bench_margin.py [--margins 0 0.001 0.002]
[--n 1000] [--campaign campaigns/shared12.toml]``. For each part of the campaign, with its
first label, it masks the part with bbox and hull and plans the most probable stable pose at
each margin (franka_hand, the planner's defaults otherwise), printing the grasps returned per
method and margin: a pose that keeps fewer than ``n`` lost candidates to the margin. Where the
planner tested what the margin costs the pose (its walk with the margin went through every
candidate), the best P_F with and without it follows in brackets (without it: a lower bound
where the margin costs more than 0.1, docs/formats.md), and the margin the pose was planned at
where that is less (grasps.json ``margin_test``, docs/method.md).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from grippers import load_gripper
from planner.owner.masking import mask_part
from planner.owner.stable_poses import part_stable_poses
from planner.owner.upload import build_package
from planner.service.plan import PlanParams, plan_grasps
from sim.evaluation.campaign import read_campaign
from sim.evaluation.evaluate import load_entry

CAMPAIGN = Path(__file__).resolve().parents[1] / "campaigns" / "shared12.toml"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--margins", type=float, nargs="+", default=[0.0, 0.001, 0.002])
    parser.add_argument("--n", type=int, default=1000)
    parser.add_argument("--campaign", default=str(CAMPAIGN))
    args = parser.parse_args()
    gripper = load_gripper("franka_hand")
    methods = ("bbox", "hull")
    print("part | " + " | ".join(f"{m} {' / '.join(f'{x * 1000:g}' for x in args.margins)} mm"
                                 for m in methods))
    for entry in read_campaign(args.campaign).parts:
        part, labels = load_entry(entry)
        poses = part_stable_poses(part)
        top = max(q.probability for q in poses)
        counts = []
        for method in methods:
            package = build_package(part, mask_part(part, labels[0].private, method), poses)
            kept = []
            for margin in args.margins:
                params = PlanParams(n=args.n, clearance_margin=margin, min_prob=top * 0.999)
                document = plan_grasps(package, gripper, params)
                pose = max(document["poses"], key=lambda q: q["probability"])
                kept.append(_kept(pose, margin))
            counts.append(" / ".join(kept))
        print(f"{entry.name} | " + " | ".join(counts), flush=True)


def _kept(pose: dict, margin: float) -> str:
    """The grasps a pose returned, with its margin test (best P_F with / without the margin)
    and the margin it kept, if any."""
    text = str(len(pose["grasps"]))
    test = pose["margin_test"]
    if test is not None:
        best = [("-" if v is None else f"{v:.2f}") for v in (test["with"], test["without"])]
        kept = pose["clearance_margin"]
        at = f", at {kept * 1000:g} mm" if kept != margin else ""
        text += f" ({best[0]} / {best[1]}{at})"
    return text


if __name__ == "__main__":
    main()
