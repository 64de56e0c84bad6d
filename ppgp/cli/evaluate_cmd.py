"""``ppgp evaluate``: a campaign (or one part) through the whole chain, into a report folder."""

from __future__ import annotations

import click

from ppgp.cli.app import say
from ppgp.cli.options import cache_option, executor_options
from ppgp.cli.progress import progress_bar
from sim.evaluation.campaign import UNITS, one_part_campaign, read_campaign
from sim.evaluation.evaluate import RunOptions, evaluate
from sim.executor import WorkerCrashed, open_executor


@click.command("evaluate")
@click.argument("campaign_file", metavar="[CAMPAIGN.toml]", required=False,
                type=click.Path(dir_okay=False))
@click.option("--part", default=None, metavar="PART",
              help="One part instead of a campaign: a mesh file or builtin:NAME.")
@click.option("--units", type=click.Choice(UNITS), default="auto", show_default=True,
              help="Length unit of --part.")
@click.option("--labels", multiple=True, metavar="LABELS.json",
              help="With --part: its label file(s); repeat for a nested sequence.")
@click.option("--n", type=click.IntRange(min=1), default=None,
              help="Grasps planned per stable pose  [default: the campaign's, else 1000].")
@click.option("--sim-grasps", type=click.IntRange(min=1), default=None,
              help="Top grasps of the top pose simulated per method  [default: the "
                   "campaign's, else 20].")
@click.option("--calibration-per-bin", type=click.IntRange(min=0), default=None,
              help="Grasps per P_F bin of the calibration set, per method and part (0: no "
                   "calibration set)  [default: the campaign's, else 5].")
@click.option("--repeats", type=click.IntRange(min=1), default=None,
              help="Trials per grasp of the calibration set  [default: the campaign's, else 5].")
@click.option("--sensitivity", is_flag=True,
              help="Also rerun the calibration set at each point of the campaign's "
                   "[sensitivity] grid (grip force, friction, execution noise; one at a time) "
                   "and report how lift rates and P_F's AUC move.")
@click.option("--convergence", is_flag=True,
              help="Also rerun the calibration set with 1 ms steps, 150 solver iterations and "
                   "half the coacd threshold (or the campaign's [convergence] variants), one at "
                   "a time, same seeds, and count the outcomes that flip.")
@click.option("--workers", type=click.IntRange(min=1), default=1, show_default=True,
              help="Processes for planning and simulation (results do not depend on it).")
@click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True)
@click.option("--service", metavar="URL", default=None,
              help="Plan on the planning service at URL ('ppgp serve'), as a factory would, "
                   "instead of here  [default: the campaign's [service] url, if any].")
@click.option("--token-file", type=click.Path(dir_okay=False), default=None,
              help="The token for --service  [default: the campaign's token_file, else "
                   "$PPGP_TOKEN].")
@cache_option
@executor_options
@click.option("-o", "--output", type=click.Path(file_okay=False), required=True,
              help="Report folder (resumed if it holds an earlier run of the same campaign).")
def evaluate_command(campaign_file, part, units, labels, n, sim_grasps, calibration_per_bin,
                     repeats, sensitivity, convergence, workers, seed, service, token_file,
                     cache_dir, executor, ray_address, output):
    """Evaluate masking on parts: plan on each masked package, measure coverage against the
    true part's executable grasps, collisions with the true mesh and lift success in
    simulation, and write Table I, Figures 6-7, calibration and a report to OUTPUT.

    Give a campaign file (docs/evaluation.md, "Campaigns") or --part with --labels. A rerun into the same
    folder reuses what is done and resumes the trial logs.
    """
    if (campaign_file is None) == (part is None):
        raise click.UsageError("give either CAMPAIGN.toml or --part PART --labels L...")
    if campaign_file is not None and labels:
        raise click.UsageError("--labels goes with --part; a campaign lists its own labels")
    campaign = (read_campaign(campaign_file) if campaign_file is not None
                else one_part_campaign(part, units, list(labels)))
    campaign = campaign.with_overrides(n=n, sim_grasps=sim_grasps,
                                       calibration_per_bin=calibration_per_bin, repeats=repeats)
    entry = campaign.service
    url = service or (entry.url if entry is not None else None)
    if url is None and token_file is not None:
        raise click.UsageError("--token-file goes with --service URL (or a campaign [service])")
    client = None
    if url is not None:
        from planner.owner.client import ServiceClient

        client = ServiceClient.connect(url, token_file or (entry.token_file if entry else None))
        say(f"planning on the service at {url}")
    with open_executor(executor, ray_address, workers) as runner, \
            progress_bar("trials", "trial") as progress:
        options = RunOptions(seed=seed, workers=workers, cache_dir=cache_dir, say=say,
                             progress=progress, service=client, executor=runner)
        try:
            metrics = evaluate(campaign, output, options, sensitivity=sensitivity,
                               convergence=convergence)
        except WorkerCrashed as err:
            raise click.ClickException(f"{err}; rerun the same command to resume") from None
    for method, row in metrics["table1"].items():
        say(f"{method:8s} mean alpha {_show(row['mean_coverage'])}, "
            f"% collision true {_show(row['pct_collision_true'], 1)}, "
            f"lift {_show(row['lift_success'])}, similarity {_show(row['similarity'])}")
    for point in (metrics["sensitivity"] or {}).get("points", []):
        say(f"sensitivity {point['variable']} = {point['value']:g}: lift "
            f"{_show(point['lift_rate']['value'])}, P_F AUC {_show(point['auc']['value'])}")
    for variant in (metrics["convergence"] or {}).get("variants", []):
        flips = variant["flips"]
        say(f"convergence {variant['variant']} = {variant['value']:g}: "
            f"{flips['success']['count']} of {flips['compared']} successes flip, "
            f"{flips['outcome']['count']} outcomes")
    say(f"report: {output}/index.html")


def _show(value, digits: int = 3) -> str:
    return "-" if value is None else f"{value:.{digits}f}"
