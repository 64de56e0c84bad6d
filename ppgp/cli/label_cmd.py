"""``ppgp label``: private-zone labels of a part; ``ppgp nested``: check labels are nested.

Selector semantics (closed box and sphere on centroids in the file's frame and units, the
view camera, the rectangle's coordinates) are those of :mod:`planner.owner.labels` and
:mod:`planner.owner.camera`.
"""

from __future__ import annotations

import math

import click

from planner.errors import PpgpError
from planner.jsonio import write_bytes_atomic, write_json_atomic
from planner.owner.label_preview import check_mesh_suffix, coloured_mesh, preview_png
from planner.owner.labels import (
    check_nested,
    labels_document,
    labels_from_masks,
    normalize_selector,
    read_face_file,
    read_labels,
    select,
)
from ppgp.cli.app import say
from ppgp.cli.options import PART_HELP, open_part, part_options

LABEL_HELP = f"""Label the private zone of PART and write labels.json (format ppgp.labels/1).

Selectors can be repeated and combine by union; with none, nothing is private (the unmasked
baseline). --box and --sphere take the input file's own frame and units and pick the triangles
whose centroid is inside (closed: on the boundary counts). --view AZ EL looks at the part from
azimuth AZ (about the file's +z, from +x) and elevation EL (above its xy plane), in degrees,
with a perspective camera (viser's model, vertical --fov) framing the part, and the k-th --rect
U0 V0 U1 V1 (normalized screen coordinates: 0 0 is the upper-left corner, 1 1 the lower-right)
picks the triangles whose centroid projects inside; --visible-only keeps, in every view, only
those whose centroid the camera sees. A selector that selects no triangle is an error that
gives the part's bounding box in the file frame ('ppgp inspect PART' shows it too). --preview
draws the label before anything is masked.

{PART_HELP}"""


def _selectors(boxes, spheres, face_files, features, views, rects, visible_only, fov, aspect):
    """Canonical selector records from the command-line options, in the order of --help, and
    the name of each on the command line (``--box 2``, ``--feature bore``, ...)."""
    if len(views) != len(rects):
        raise PpgpError(f"{len(views)} --view but {len(rects)} --rect: give one --rect "
                        "U0 V0 U1 V1 after each --view AZ EL")
    if visible_only and not views:
        raise PpgpError("--visible-only applies to --view selectors: give --view AZ EL --rect ...")
    selectors = [{"kind": "box", "min": list(b[:3]), "max": list(b[3:])} for b in boxes]
    selectors += [{"kind": "sphere", "center": list(s[:3]), "radius": s[3]} for s in spheres]
    selectors += [{"kind": "faces", "file": f, "indices": read_face_file(f)} for f in face_files]
    selectors += [{"kind": "feature", "name": n} for n in features]
    selectors += [{"kind": "view", "azimuth": az, "elevation": el, "rect": list(rect),
                   "visible_only": visible_only, "fov_y": math.radians(fov), "aspect": aspect}
                  for (az, el), rect in zip(views, rects)]
    names = [f"--box {k}" for k in range(1, len(boxes) + 1)]
    names += [f"--sphere {k}" for k in range(1, len(spheres) + 1)]
    names += [f"--faces {f}" for f in face_files]
    names += [f"--feature {n}" for n in features]
    names += [f"--view {k} with --rect {k}" for k in range(1, len(views) + 1)]
    return [normalize_selector(s) for s in selectors], names


def _describe(record: dict) -> str:
    """One line naming a selector record for the summary."""
    def numbers(values):
        return " ".join(f"{v:g}" for v in values)

    kind = record["kind"]
    if kind == "box":
        return f"box {numbers(record['min'])} .. {numbers(record['max'])}"
    if kind == "sphere":
        return f"sphere at {numbers(record['center'])} radius {record['radius']:g}"
    if kind == "faces":
        return f"faces from {record['file']} ({record['count']} given)"
    if kind == "feature":
        return f"feature {record['name']}"
    seen = ", visible only" if record["visible_only"] else ""
    return (f"view az {record['azimuth']:g} el {record['elevation']:g} "
            f"rect {numbers(record['rect'])}{seen}")


@click.command("label", help=LABEL_HELP)
@part_options
@click.option("--box", "boxes", nargs=6, type=float, multiple=True,
              metavar="XMIN YMIN ZMIN XMAX YMAX ZMAX",
              help="Private: triangles whose centroid is in this closed box (file frame, units).")
@click.option("--sphere", "spheres", nargs=4, type=float, multiple=True, metavar="X Y Z R",
              help="Private: triangles whose centroid is within R of X Y Z (file frame, units).")
@click.option("--faces", "face_files", type=click.Path(dir_okay=False), multiple=True,
              metavar="FILE", help="Private: face indices of the part as ppgp loads it, from a "
                                   "JSON list or whitespace/comma separated integers.")
@click.option("--feature", "features", multiple=True, metavar="NAME",
              help="Private: a named feature of a built-in part (see 'ppgp parts').")
@click.option("--view", "views", nargs=2, type=float, multiple=True, metavar="AZ EL",
              help="A view of the part (degrees, file frame); pairs with the same-numbered --rect.")
@click.option("--rect", "rects", nargs=4, type=float, multiple=True, metavar="U0 V0 U1 V1",
              help="Private: triangles whose centroid projects into this rectangle of its --view.")
@click.option("--visible-only", is_flag=True,
              help="In every --view, keep only triangles whose centroid is not occluded.")
@click.option("--fov", type=click.FloatRange(0.0, 180.0, min_open=True, max_open=True),
              default=75.0, show_default=True,
              help="Vertical field of view of the --view camera, degrees (viser's default).")
@click.option("--aspect", type=click.FloatRange(0.0, min_open=True), default=1.0,
              show_default=True, help="Width / height of the --view screen.")
@click.option("-o", "--output", type=click.Path(dir_okay=False), required=True,
              help="Where to write labels.json (format ppgp.labels/1, see docs/formats.md).")
@click.option("--preview", type=click.Path(dir_okay=False), default=None, metavar="PNG",
              help="Also write a PNG of the part, private faces red and public grey: each "
                   "--view with its --rect (up to four), then iso views.")
@click.option("--preview-mesh", type=click.Path(dir_okay=False), default=None,
              metavar="MESH", help="Also write the part (file frame and units) with a colour "
                                   "per face, private red and public grey (.ply or .glb).")
def label_command(part, units, max_faces, boxes, spheres, face_files, features, views, rects,
                  visible_only, fov, aspect, output, preview, preview_mesh):
    if preview is not None and not preview.lower().endswith(".png"):
        raise PpgpError(f"--preview {preview!r}: give a file name ending in .png")
    mesh_type = check_mesh_suffix(preview_mesh) if preview_mesh is not None else None
    selectors, names = _selectors(boxes, spheres, face_files, features, views, rects,
                                  visible_only, fov, aspect)
    loaded = open_part(part, units, max_faces)
    masks = [select(loaded, s) for s in selectors]
    labels = labels_from_masks(loaded, selectors, masks, names)
    pictures = []
    if preview is not None:
        pictures.append((preview, preview_png(loaded, labels)))
    if mesh_type is not None:
        pictures.append((preview_mesh, coloured_mesh(loaded, labels, mesh_type)))
    write_json_atomic(output, labels_document(loaded, labels))
    for path, data in pictures:
        write_bytes_atomic(path, data)
    for record, mask in zip(selectors, masks):
        say(f"{_describe(record)}: {int(mask.sum())} faces")
    total = len(labels.private)
    if not selectors:
        say("no selector: nothing is private (the unmasked baseline)")
    elif labels.count == total:
        say("warning: every face is private; masking will refuse these labels")
    say(f"{labels.count} of {total} faces private, gamma = {labels.gamma:.4f} -> {output}")
    for path, _ in pictures:
        say(f"preview -> {path}")


@click.command("nested", help="Check that labels of PART are nested: each file's private faces "
                             "contain the previous file's (least private first). Prints gamma "
                             f"per file; exits 2 if they are not nested.\n\n{PART_HELP}")
@part_options
@click.argument("labels_files", nargs=-1, required=True, metavar="LABELS.json...",
                type=click.Path(dir_okay=False))
def nested_command(part, units, max_faces, labels_files):
    loaded = open_part(part, units, max_faces)
    labels = [read_labels(path, loaded) for path in labels_files]
    for path, label in zip(labels_files, labels):
        click.echo(f"{path}: {label.count} private faces, gamma = {label.gamma:.6f}")
    check_nested(labels, labels_files)
    click.echo(f"nested: {len(labels)} labels, each containing the one before")
