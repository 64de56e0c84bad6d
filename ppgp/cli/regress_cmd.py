"""``ppgp regress``: metrics.json held to a baseline metrics.json (sim.evaluation.regress)."""

from __future__ import annotations

import click

from sim.evaluation.regress import DEFAULT_TOLERANCE, compare, read_metrics


@click.command("regress")
@click.argument("metrics", type=click.Path(dir_okay=False), metavar="METRICS.json")
@click.option("--baseline", required=True, type=click.Path(dir_okay=False),
              metavar="BASELINE.json", help="The metrics.json of an earlier run to hold to.")
@click.option("--tolerance", type=click.FloatRange(0.0, 1.0), default=DEFAULT_TOLERANCE,
              show_default=True,
              help="Largest accepted drop of a value (absolute: the values are fractions).")
@click.pass_context
def regress_command(ctx, metrics, baseline, tolerance):
    """Fail (exit 1) when METRICS.json falls behind BASELINE.json.

    Both are metrics.json files of 'ppgp evaluate'. For every part and method of the baseline,
    lift_success and coverage_top_pose, and for every method of its table1, mean_coverage and
    lift_success, must not drop by more than the tolerance, turn null, or go missing. Prints one
    line per regression (part, method, metric, baseline and current value), one per value that
    rose by more than the tolerance ('improved', never a failure), and a summary line. Exit
    status: 0 no regression, 1 regressions, 2 unreadable or malformed files.
    """
    result = compare(read_metrics(metrics, "metrics"), read_metrics(baseline, "baseline"),
                     tolerance)
    for line in result.lines():
        click.echo(line)
    click.echo(result.summary())
    ctx.exit(1 if result.regressions else 0)
