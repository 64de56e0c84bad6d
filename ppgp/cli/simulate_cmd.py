"""``ppgp simulate``: planned grasps tried on the TRUE part in headless PyBullet (sim.simulate)."""

from __future__ import annotations

import click

from ppgp.cli.app import say
from ppgp.cli.options import (
    cache_option,
    coacd_threshold_option,
    executor_options,
    open_part,
    part_options,
)
from ppgp.cli.progress import progress_bar
from sim.body import DEFAULT_TUG_K
from sim.executor import WorkerCrashed, open_executor
from sim.perturbation import NOISE_MODES, OVERRIDE_OPTIONS
from sim.simulate import (
    DEFAULT_DENSITY,
    check_part,
    read_grasps,
    simulate,
    summarize,
    summary_of,
)


@click.command("simulate")
@part_options
@click.option("--grasps", "grasps_path", required=True, type=click.Path(dir_okay=False),
              metavar="GRASPS.json", help="The grasps 'ppgp plan' returned for this part.")
@click.option("--max-grasps", type=click.IntRange(min=1), default=None,
              help="Simulate the K grasps of highest P_F (P_S for a --metric ps plan) per "
                   "stable pose  [default: all].")
@click.option("--shake", is_flag=True, default=False,
              help="Add the shake tier to every trial after the hold.")
@click.option("--workers", type=click.IntRange(min=1), default=1, show_default=True,
              help="Processes, one PyBullet client each (rows do not depend on it).")
@click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True,
              help="Run seed; each trial's seed derives from it and (pose, grasp).")
@cache_option
@click.option("--density", type=click.FloatRange(min=0.0, min_open=True),
              default=DEFAULT_DENSITY, show_default=True,
              help="Density of the true part (kg/m^3), for its mass and inertia.")
@coacd_threshold_option
@click.option("--noise", type=click.Choice(NOISE_MODES), default="none", show_default=True,
              help="Execution noise: none executes each planned grasp exactly; plan draws each "
                   "trial's gripper pose, friction and in-plane part pose from the noise model "
                   "grasps.json records (P_F's).")
@click.option("--noise-scale", type=float, default=None, metavar="S",
              help="Multiply the plan's sigmas by S (with --noise plan)  [default: 1].")
@click.option("--gripper-sigma-t", type=float, default=None, metavar="M",
              help="Gripper translation sigma (m per axis), replacing the mode's.")
@click.option("--gripper-sigma-r", type=float, default=None, metavar="RAD",
              help="Gripper rotation sigma (rad per axis), replacing the mode's.")
@click.option("--object-sigma-t", type=float, default=None, metavar="M",
              help="Part in-plane translation sigma (m, table x and y), replacing the mode's.")
@click.option("--object-sigma-r", type=float, default=None, metavar="RAD",
              help="Part rotation sigma about the table normal (rad), replacing the mode's.")
@click.option("--mu-sigma", type=float, default=None,
              help="Friction coefficient sigma, replacing the mode's.")
@click.option("--mu", type=float, default=None,
              help="The part's mean friction coefficient, replacing the plan's (its sigma "
                   "still drawn about it under --noise plan).")
@click.option("--grip-force", type=float, default=None, metavar="N",
              help="Grip force per finger (N), replacing the gripper's max_grip_force.")
@click.option("--repeats", type=int, default=1, show_default=True, metavar="K",
              help="Trials per grasp, each with its own seed and perturbation.")
@click.option("--tug-k", type=float, default=DEFAULT_TUG_K, show_default=True, metavar="K",
              help="After the hold, tug the part with K times its weight up and in four "
                   "tilted directions; a part that slips is a failure (0: no tugs).")
@executor_options
@click.option("-o", "--output", type=click.Path(dir_okay=False), required=True,
              help="Trial log (JSON Lines, format ppgp.trial/1); an existing one is resumed.")
def simulate_command(part, units, max_faces, grasps_path, max_grasps, shake, workers, seed,
                     cache_dir, density, coacd_threshold, noise, noise_scale, gripper_sigma_t,
                     gripper_sigma_r, object_sigma_t, object_sigma_r, mu_sigma, mu, grip_force,
                     repeats, tug_k, executor, ray_address, output):
    """Try the planned grasps of GRASPS.json on the TRUE PART, one physics trial per grasp.

    In each trial the true part rests in the planned stable pose and the gripper the plan was
    made for approaches, closes, lifts, holds (and shakes with --shake) and is tugged
    (--tug-k), --repeats times per grasp, under the plan's execution noise with --noise plan.
    One row per trial is
    appended to the output as trials finish; rerunning the same command resumes an
    interrupted run. Every row also says whether the planned gripper pose collides with the
    true mesh (python-fcl), independently of the physics.
    """
    loaded = open_part(part, units, max_faces)
    grasps = read_grasps(grasps_path)
    check_part(grasps, loaded)
    given = (gripper_sigma_t, gripper_sigma_r, object_sigma_t, object_sigma_r, mu_sigma)
    sigmas = dict(zip(OVERRIDE_OPTIONS, given))
    with open_executor(executor, ray_address, workers) as runner, \
            progress_bar("trials", "trial") as progress:
        try:
            run = simulate(loaded, grasps, output, max_grasps=max_grasps, shake=shake,
                           workers=workers, seed=seed, cache_dir=cache_dir, density=density,
                           progress=progress, say=say, coacd_threshold=coacd_threshold,
                           noise=noise, noise_scale=noise_scale, sigmas=sigmas,
                           repeats=repeats, tug_k=tug_k, mu=mu, grip_force=grip_force,
                           executor=runner)
        except WorkerCrashed as err:
            raise click.ClickException(
                f"{err}; the trials finished so far are safe in {output}: rerun the same "
                "command to resume") from None
    say(f"{run.recorded} trials run")
    for pose in grasps.poses:
        if not pose["grasps"]:
            say(f"pose {pose['pose_id']}: no grasps were planned, nothing to simulate")
    poses = summarize(run.rows)
    for pose in poses:
        say(f"pose {pose['pose_id']}: " + _summary_line(pose))
    if len(poses) > 1:
        say("all poses: " + _summary_line(summary_of(run.rows)))
    say(f"-> {output}")


def _summary_line(counts: dict) -> str:
    n = max(counts["trials"], 1)
    others = ", ".join(f"{k} {name}" for name, k in counts["outcomes"].items()
                       if name not in ("success", "approach_collision_part",
                                       "approach_collision_table"))
    return (f"{counts['trials']} trials, {counts['success']} lifted "
            f"({100 * counts['success_rate']:.1f} %), "
            f"approach collisions {counts['approach_collision_part']} part / "
            f"{counts['approach_collision_table']} table, {counts['collides_true_part']} "
            f"({100 * counts['collides_true_part'] / n:.1f} %) collide with the true mesh"
            + (f"; {others}" if others else ""))
