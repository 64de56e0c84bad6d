"""``ppgp audit``: check an upload package against the true part and its labels."""

from __future__ import annotations

import click

from planner.jsonio import write_json_atomic
from planner.owner.audit import audit_package
from planner.owner.labels import read_labels
from planner.package import read_package
from ppgp.cli.app import say
from ppgp.cli.options import open_part, part_options_for


@click.command("audit")
@click.argument("package_path", metavar="PACKAGE", type=click.Path(dir_okay=False))
@part_options_for("--part")
@click.option("--labels", "labels_path", type=click.Path(dir_okay=False), required=True,
              help="The labels.json the package was masked with.")
@click.option("-o", "--output", type=click.Path(dir_okay=False), required=True,
              help="Where to write audit.json (format ppgp.audit/1, see docs/formats.md).")
def audit_command(package_path, part, units, max_faces, labels_path, output):
    """Privacy audit of PACKAGE (part.ppgp) against the TRUE part and its labels.

    Reports leaked private vertices, how much private surface the package reveals, and how far
    the masked part is from the true one (Chamfer, Hausdorff, volume ratio, multi-view
    similarity). Runs on the owner's side: it needs the true part.
    """
    loaded = open_part(part, units, max_faces)
    labels = read_labels(labels_path, loaded)
    package = read_package(package_path)
    report = audit_package(package, loaded, labels.private)
    write_json_atomic(output, report)
    say(f"{report['method']}: leaked private vertices {report['leaked_private_vertices']}, "
        f"revealed {100 * report['revealed_fraction']:.1f} % of the private surface, "
        f"similarity {report['similarity']:.3f} -> {output}")
