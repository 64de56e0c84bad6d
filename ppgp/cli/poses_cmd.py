"""``ppgp poses``: quasi-static stable poses of a part."""

from __future__ import annotations

import click

from planner.jsonio import write_json_atomic
from planner.owner.pose_file import poses_document
from planner.owner.stable_poses import part_stable_poses
from ppgp.cli.app import say
from ppgp.cli.options import PART_HELP, open_part, part_options


def min_prob_option(func):
    return click.option(
        "--min-prob",
        type=click.FloatRange(0.0, 1.0, max_open=True),
        default=0.01,
        show_default=True,
        help="Keep stable poses with at least this probability (the threshold p).",
    )(func)


@click.command("poses", help=f"Stable poses of PART on a table, most probable first.\n\n{PART_HELP}")
@part_options
@min_prob_option
@click.option("-o", "--output", type=click.Path(dir_okay=False), required=True,
              help="Where to write poses.json (format ppgp.poses/1, see docs/formats.md).")
def poses_command(part, units, max_faces, min_prob, output):
    loaded = open_part(part, units, max_faces)
    poses = part_stable_poses(loaded)
    document = poses_document(loaded, poses, min_prob)
    write_json_atomic(output, document)
    for record in document["poses"]:
        say(f"pose {record['id']}: p = {record['probability']:.4f}, "
            f"margin {record['margin'] * 1000:.1f} mm")
    say(f"{len(document['poses'])} of {len(poses)} stable poses with p >= {min_prob} -> {output}")
