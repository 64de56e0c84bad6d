"""``ppgp inspect``: what a user needs to write a label of a part (frame, units, size, features).

Prints the units ppgp reads the file in (and how it chose them), the mesh's size and whether it
is closed, its bounding box in the file's own frame (the frame and units of ``ppgp label --box``
and ``--sphere``) in file units and in metres, the built-in part's named features, its mass
properties at the default density and a summary of its stable poses. ``--json`` writes the same
as one ``ppgp.inspect/1`` document on stdout (fields: :func:`inspect_document`).
"""

from __future__ import annotations

import click
import numpy as np

from planner.jsonio import dumps
from planner.owner.labels import UNIT_NAMES, file_bounds
from planner.owner.part import Part
from planner.owner.stable_poses import part_stable_poses
from planner.owner.units import guess_units
from ppgp.cli.options import PART_HELP, open_part, part_options
from sim.body import DEFAULT_DENSITY

FORMAT = "ppgp.inspect/1"
MIN_PROB = 0.01
"""The stable pose threshold p of ``ppgp poses`` (its default), for the pose count shown."""
UNITS_RULE = "largest extent E < 1: m; 1 <= E < 10: in; E >= 10: mm"


def _box(lower: np.ndarray, upper: np.ndarray) -> dict:
    return {"min": lower, "max": upper, "extents": upper - lower, "center": (lower + upper) / 2.0}


def _units_record(part: Part, units_option: str, lower: np.ndarray, upper: np.ndarray) -> dict:
    """How the unit was chosen: ``given`` (--units), ``builtin`` (built-in parts are in metres)
    or ``guessed`` from the largest file-frame extent (``largest_extent``, file units)."""
    largest = float(np.max(upper - lower))
    if part.source.startswith("builtin:"):
        how = "builtin"
    elif units_option != "auto":
        how = "given"
    else:
        how = "guessed"
    record = {"how": how, "largest_extent": largest}
    if how == "guessed":
        record["rule"] = UNITS_RULE
    else:
        record["auto_would_guess"] = guess_units(largest)
    return record


def inspect_document(part: Part, units_option: str = "auto",
                     density: float = DEFAULT_DENSITY) -> dict:
    """The ``ppgp.inspect/1`` document of a loaded part.

    Fields: ``format``; the part's identity (``part``, ``part_sha256``, ``units``,
    ``scale_to_m``) and ``source``; ``units_choice`` (``how``: guessed | given | builtin,
    ``largest_extent`` in file units, the guessing ``rule`` or what ``auto_would_guess``);
    ``faces``, ``vertices``, ``bodies``, ``watertight``; ``bbox_file`` and ``bbox_m`` (``min``,
    ``max``, ``extents``, ``center``: the file-frame bounding box in file units and in metres);
    ``features`` (name -> ``faces`` count and file-frame ``bbox_file``; empty for a file part);
    ``mass`` (``density`` kg/m^3, ``source`` closed | capped | convex_hull, ``volume_m3``,
    ``mass_kg``, ``center_of_mass_file`` in file units, ``principal_moments_kg_m2``,
    ``principal_axes_file``: 3x3, columns = the part frame's x, y, z axes in the file frame);
    ``stable_poses`` (``sinks``: all stable poses, ``min_prob``, ``at_least_min_prob``,
    ``top_probability``); ``T_file_part`` (4x4, metres); ``notes`` (what the loader guessed or
    repaired).
    """
    lower, upper = file_bounds(part)
    features = {}
    for name, faces in sorted(part.features.items()):
        points = part.to_file_frame(part.mesh.vertices[np.unique(part.mesh.faces[faces])])
        features[name] = {"faces": len(faces),
                          "bbox_file": _box(points.min(axis=0), points.max(axis=0))}
    poses = part_stable_poses(part)
    kept = [pose for pose in poses if pose.probability >= MIN_PROB]
    return {
        "format": FORMAT,
        **part.identity(),
        "source": part.source,
        "units_choice": _units_record(part, units_option, lower, upper),
        "faces": len(part.mesh.faces),
        "vertices": len(part.mesh.vertices),
        "bodies": part.bodies,
        "watertight": part.watertight,
        "bbox_file": _box(lower, upper),
        "bbox_m": _box(lower * part.scale_to_m, upper * part.scale_to_m),
        "features": features,
        "mass": {
            "density": float(density),
            "source": part.mass_source,
            "volume_m3": part.volume,
            "mass_kg": density * part.volume,
            "center_of_mass_file": part.T_file_part[:3, 3] / part.scale_to_m,
            "principal_moments_kg_m2": density * np.diag(part.inertia),
            "principal_axes_file": part.T_file_part[:3, :3],
        },
        "stable_poses": {
            "sinks": len(poses),
            "min_prob": MIN_PROB,
            "at_least_min_prob": len(kept),
            "top_probability": poses[0].probability,
        },
        "T_file_part": part.T_file_part,
        "notes": list(part.notes),
    }


def _text(doc: dict) -> list[str]:
    """The plain-text report of an inspect document, one line each; coordinates within 1e-9
    of the part's size of 0 (round-off of the part frame's round trip) show as 0."""
    unit = UNIT_NAMES[doc["units"]]
    size = float(np.max(doc["bbox_file"]["extents"]))

    def _vector(values) -> str:
        return " ".join(f"{v if abs(v) > 1e-9 * size else 0.0:.6g}" for v in values)

    choice = doc["units_choice"]
    if choice["how"] == "guessed":
        how = (f"guessed from the largest extent {choice['largest_extent']:.6g} "
               f"({choice['rule']}); pass --units m|cm|mm|in if that is wrong")
    elif choice["how"] == "given":
        how = f"given with --units (auto would guess {choice['auto_would_guess']})"
    else:
        how = "built-in parts are in metres"
    box, box_m, mass, poses = doc["bbox_file"], doc["bbox_m"], doc["mass"], doc["stable_poses"]
    lines = [
        f"part:          {doc['part']} ({doc['source']})",
        f"units:         {unit}, {how}",
        f"mesh:          {doc['faces']} faces, {doc['vertices']} vertices, {doc['bodies']} "
        f"bod{'y' if doc['bodies'] == 1 else 'ies'}, "
        f"{'watertight' if doc['watertight'] else 'NOT watertight (open)'}",
        f"bounding box in the file frame, {unit} (the frame and units of --box and --sphere):",
        f"  min          {_vector(box['min'])}",
        f"  max          {_vector(box['max'])}",
        f"  extents      {_vector(box['extents'])}",
        f"  centre       {_vector(box['center'])}",
        f"  in metres    min {_vector(box_m['min'])}, max {_vector(box_m['max'])}, "
        f"extents {_vector(box_m['extents'])}",
        f"  as a label   --box {_vector(box['min'])} {_vector(box['max'])} (every face)",
    ]
    if doc["features"]:
        lines.append("features (--feature NAME; file-frame bounding box, file units):")
        lines += [f"  {name}: {f['faces']} faces, {_vector(f['bbox_file']['min'])} to "
                  f"{_vector(f['bbox_file']['max'])}" for name, f in doc["features"].items()]
    else:
        lines.append("features:      none (only built-in parts have named features)")
    lines += [
        f"mass:          at {mass['density']:g} kg/m^3 ({mass['source']} mesh): volume "
        f"{mass['volume_m3'] * 1e6:.6g} cm^3, mass {mass['mass_kg'] * 1000:.6g} g",
        f"  centre of mass (file frame, {unit})  {_vector(mass['center_of_mass_file'])}",
        f"  principal moments (kg m^2)  {_vector(mass['principal_moments_kg_m2'])}",
        f"stable poses:  {poses['sinks']} ({poses['at_least_min_prob']} with p >= "
        f"{poses['min_prob']:g}), the most probable p = {poses['top_probability']:.4f}",
    ]
    return lines


@click.command("inspect", help=f"""Describe PART for labelling: the units ppgp reads it in
(and how it chose them), faces, vertices, whether it is watertight, its bounding box in the
file's own frame (the frame and units of 'ppgp label --box' and '--sphere') in file units and in
metres, the built-in part's features, mass properties at {DEFAULT_DENSITY:g} kg/m^3 and its
stable poses. Writes nothing.

{PART_HELP}""")
@part_options
@click.option("--json", "as_json", is_flag=True,
              help=f"Print one JSON document ({FORMAT}) instead of text.")
def inspect_command(part, units, max_faces, as_json):
    loaded = open_part(part, units, max_faces)
    document = inspect_document(loaded, units)
    if as_json:
        click.echo(dumps(document), nl=False)
    else:
        click.echo("\n".join(_text(document)))
