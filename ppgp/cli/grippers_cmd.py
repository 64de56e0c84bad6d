"""``ppgp grippers``: the gripper presets, and the full parameters of one gripper."""

from __future__ import annotations

import json

import click

from grippers import list_presets, load_gripper

_COLUMNS = ("name", "max opening mm", "finger length mm", "grip force N", "mass kg")


@click.command("grippers")
@click.option("--show", "show", metavar="NAME|FILE",
              help="Print this gripper's full parameters as JSON (format ppgp.gripper/1); "
                   "NAME is a preset, FILE a gripper JSON file.")
def grippers_command(show: str | None) -> None:
    """List the built-in parallel-jaw gripper presets.

    Any command taking a gripper accepts a preset name or a JSON file of the format printed
    by --show. Frame: origin at the grasp centre, y the closing axis, z the approach.
    """
    if show is not None:
        click.echo(json.dumps(load_gripper(show).to_dict(), indent=1))
        return
    rows = [
        (g.name, f"{g.max_opening * 1000:.1f}", f"{g.finger_length * 1000:.1f}",
         f"{g.max_grip_force:.0f}", f"{g.mass:.3f}")
        for g in map(load_gripper, list_presets())
    ]
    widths = [max(len(r[i]) for r in (_COLUMNS, *rows)) for i in range(len(_COLUMNS))]
    for row in (_COLUMNS, *rows):
        cells = [row[0].ljust(widths[0])] + [c.rjust(w) for c, w in zip(row[1:], widths[1:])]
        click.echo("  ".join(cells))
