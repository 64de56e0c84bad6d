"""``ppgp simulate``: planned grasps tried on the TRUE part in headless PyBullet (sim.simulate)."""

from __future__ import annotations

import click

from ppgp.cli.app import say
from ppgp.cli.options import cache_option, coacd_threshold_option, open_part, part_options
from ppgp.cli.progress import progress_bar
from sim.simulate import (
    DEFAULT_DENSITY,
    WorkerCrashed,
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
              help="Simulate the K grasps of highest P_F per stable pose  [default: all].")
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
@click.option("-o", "--output", type=click.Path(dir_okay=False), required=True,
              help="Trial log (JSON Lines, format ppgp.trial/1); an existing one is resumed.")
def simulate_command(part, units, max_faces, grasps_path, max_grasps, shake, workers, seed,
                     cache_dir, density, coacd_threshold, output):
    """Try the planned grasps of GRASPS.json on the TRUE PART, one physics trial per grasp.

    In each trial the true part rests in the planned stable pose and the gripper the plan was
    made for approaches, closes, lifts and holds (and shakes with --shake). One row per trial is
    appended to the output as trials finish; rerunning the same command resumes an
    interrupted run. Every row also says whether the planned gripper pose collides with the
    true mesh (python-fcl), independently of the physics.
    """
    loaded = open_part(part, units, max_faces)
    grasps = read_grasps(grasps_path)
    check_part(grasps, loaded)
    with progress_bar("trials", "trial") as progress:
        try:
            run = simulate(loaded, grasps, output, max_grasps=max_grasps, shake=shake,
                           workers=workers, seed=seed, cache_dir=cache_dir, density=density,
                           progress=progress, say=say, coacd_threshold=coacd_threshold)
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
