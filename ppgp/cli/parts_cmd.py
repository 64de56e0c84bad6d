"""``ppgp parts``: the built-in parametric parts, and ``ppgp parts export`` to a mesh file."""

from __future__ import annotations

from pathlib import Path

import click

from planner.errors import PpgpError
from planner.jsonio import write_bytes_atomic
from planner.owner.builtin import BUILTIN_NAMES, DEFAULT_PART, build_part
from ppgp.cli.app import say

UNIT_SCALE = {"m": 1.0, "mm": 1000.0, "cm": 100.0, "in": 1.0 / 0.0254}  # file units per metre
EXPORT_FORMATS = ("stl", "obj", "ply", "off", "glb")
_COLUMNS = ("name", "size mm", "faces", "features (faces)", "description")


@click.group("parts", invoke_without_command=True)
@click.pass_context
def parts_group(ctx: click.Context) -> None:
    """List the built-in parametric parts (the demo default and the test fixtures).

    Each is one closed solid in metres with named secret features known by construction;
    any command taking a PART accepts builtin:NAME. 'ppgp parts export' writes one to a file.
    """
    if ctx.invoked_subcommand is not None:
        return
    rows = []
    for name in BUILTIN_NAMES:
        part = build_part(name)
        size = " x ".join(f"{extent * 1000:.1f}" for extent in part.mesh.extents)
        features = ", ".join(f"{k} ({len(v)})" for k, v in part.features.items())
        rows.append((name, size, str(len(part.mesh.faces)), features, part.description))
    widths = [max(len(row[i]) for row in (_COLUMNS, *rows)) for i in range(len(_COLUMNS) - 1)]
    for row in (_COLUMNS, *rows):
        cells = [cell.rjust(w) if i == 2 else cell.ljust(w)
                 for i, (cell, w) in enumerate(zip(row, widths))]
        click.echo("  ".join([*cells, row[-1]]))
    click.echo(f"default part: {DEFAULT_PART}")


@parts_group.command("export")
@click.argument("name")
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False, path_type=Path),
              help="Mesh file to write; its suffix picks the format: "
                   f"{', '.join('.' + f for f in EXPORT_FORMATS)}.")
@click.option("--units", type=click.Choice(tuple(UNIT_SCALE)), default="mm", show_default=True,
              help="Length unit of the written coordinates. mm by default, since that is what "
                   "CAD STL files usually are; read it back with the same --units.")
def export_command(name: str, output: Path, units: str) -> None:
    """Write the built-in part NAME to a mesh file (atomically)."""
    file_type = output.suffix.lower().lstrip(".")
    if file_type not in EXPORT_FORMATS:
        raise PpgpError(f"cannot export to {output.name!r}: give -o a file name ending in "
                        f"{', '.join('.' + f for f in EXPORT_FORMATS)}")
    mesh = build_part(name).mesh
    mesh.apply_scale(UNIT_SCALE[units])
    data = mesh.export(file_type=file_type)
    write_bytes_atomic(output, data.encode("utf-8") if isinstance(data, str) else data)
    say(f"wrote builtin:{name} to {output} in {units}")
