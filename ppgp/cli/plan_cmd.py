"""``ppgp plan``: Algorithm 1 on an upload package (the planning service's job)."""

from __future__ import annotations

import click
from tqdm import tqdm

from grippers import load_gripper
from planner.package import read_package
from planner.service.plan import PlanParams, plan_package
from planner.service.robustness import MAX_MU, MAX_SAMPLES, RobustnessParams
from planner.validate import pool_size
from ppgp.cli.app import say

DEFAULTS = PlanParams()


def gripper_option(func):
    return click.option("--gripper", default="franka_hand", show_default=True,
                        metavar="NAME|FILE",
                        help="Gripper preset (see 'ppgp grippers') or gripper JSON file.")(func)


@click.command("plan")
@click.argument("package_path", metavar="PACKAGE", type=click.Path(dir_okay=False))
@gripper_option
@click.option("--n", type=int, default=DEFAULTS.n, show_default=True,
              help="Grasps per stable pose.")
@click.option("--tau", type=float, default=DEFAULTS.tau, show_default=True,
              help="Keep grasps whose metric (P_F or P_S) is above tau.")
@click.option("--metric", default=DEFAULTS.metric, show_default=True, metavar="pf|ps",
              help="Robustness that thresholds and ranks: pf, force closure under noise (the "
                   "paper's); ps, force closure and a collision-free approach under the "
                   "stable pose's in-plane noise (records p_f and p_s from the same samples).")
@click.option("--clearance-margin", type=float, default=DEFAULTS.clearance_margin,
              show_default=True,
              help="Distance (m) the swept gripper boxes keep from the masked part and the "
                   "table, in the collision check and in P_S.")
@click.option("--eps", type=float, default=DEFAULTS.eps, show_default=True,
              help="Subdivide until no edge is longer than this (m).")
@click.option("--samples", type=int, default=DEFAULTS.robustness.samples, show_default=True,
              help=f"Monte-Carlo samples per grasp for P_F or P_S (at most {MAX_SAMPLES}).")
@click.option("--mu", type=float, default=DEFAULTS.robustness.mu, show_default=True,
              help=f"Mean friction coefficient, in [0, {MAX_MU:g}].")
@click.option("--min-prob", type=float, default=DEFAULTS.min_prob, show_default=True,
              help="Plan the stable poses with at least this probability.")
@click.option("--seed", type=int, default=DEFAULTS.seed, show_default=True,
              help="Seed of every random step; same inputs and seed, same bytes.")
@click.option("--workers", type=int, default=1, show_default=True,
              help="Processes for P_F (results do not depend on it); at most one per CPU.")
@click.option("--timing/--no-timing", default=False, show_default=True,
              help="Record each pose's wall-clock seconds in grasps.json (the file is then "
                   "no longer byte-identical across runs).")
@click.option("-o", "--output", type=click.Path(dir_okay=False), required=True,
              help="Where to write grasps.json (format ppgp.grasps/1, see docs/formats.md).")
def plan_command(package_path, gripper, n, tau, metric, clearance_margin, eps, samples, mu,
                 min_prob, seed, workers, timing, output):
    """Plan robust, collision-free grasps for each stable pose of PACKAGE (part.ppgp).

    The planner sees the upload package and nothing else: the masked mesh, its face roles and
    the stable poses. Grasps touch public faces only and are ranked by the metric.
    """
    params = PlanParams(n=n, tau=tau, metric=metric, eps=eps, min_prob=min_prob, seed=seed,
                        clearance_margin=clearance_margin,
                        robustness=RobustnessParams(samples=samples, mu=mu))
    pool_size(workers, 1)  # a bad count is refused before the package is read
    package = read_package(package_path)
    hand = load_gripper(gripper)
    with tqdm(desc="candidates", unit="grasp", unit_scale=True, leave=False,
              disable=None) as bar:
        def progress(looked, total):
            bar.total = total
            bar.update(looked)

        plan = plan_package(package, hand, params, workers=workers, timing=timing,
                            progress=progress)
    plan.write(output)
    document = plan.document
    for note in document["notes"]:
        say(note)
    c = document["candidates"]
    say(f"{c['contacts']} contacts, {c['pairs_total']} pairs, {c['within_width']} within "
        f"{hand.max_opening * 1000:g} mm, {c['antipodal']} antipodal")
    for pose in document["poses"]:
        k = pose["counts"]
        say(f"pose {pose['pose_id']} (p = {pose['probability']:.3f}): {k['accepted']} grasps "
            f"from {k['evaluated']} candidates ({k['table_collision']} hit the table, "
            f"{k['mesh_collision'] + k['inside']} the part; of the rest {k['robust']} have "
            f"{'P_F' if metric == 'pf' else 'P_S'} > {tau} and {k['not_public']} of those close "
            "on mask surface)")
    say(f"-> {output}")
