"""``ppgp label``: private-zone labels of a part; ``ppgp nested``: check labels are nested.

Selector semantics (closed box and sphere on centroids in the file's frame and units, the
view camera, the rectangle's coordinates) are those of :mod:`planner.owner.labels` and
:mod:`planner.owner.camera`.
"""

from __future__ import annotations

import json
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
from planner.owner.part import DEFAULT_MAX_FACES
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

--selectors FILE adds the selectors of a labels.json (one --gui saved, say), in their order,
after the others: 'ppgp label PART --selectors labels.json -o again.json' remakes labels.json.

--gui opens the browser tool instead (docs/labelling.md): a page on http://HOST:PORT (loopback
unless --host says otherwise) where a shift-drag box over the part selects, Accept adds to the
label, and Save writes -o (default labels.json) with each box as the --view/--rect selector of
the camera it was drawn in; it prints the command line that makes the same file. It starts
from any selectors given; closing it without Save writes nothing.

{PART_HELP}"""


def _file_selectors(path: str) -> list[dict]:
    """The canonical selector records of a labels.json (or of a JSON list of selectors)."""
    try:
        with open(path) as fh:
            document = json.load(fh)
    except OSError as err:
        raise PpgpError(f"cannot read --selectors {path}: {err.strerror or err}") from None
    except json.JSONDecodeError as err:
        raise PpgpError(f"--selectors {path} is not valid JSON: {err.msg} (line {err.lineno} "
                        f"column {err.colno})") from None
    selectors = document.get("selectors") if isinstance(document, dict) else document
    if not isinstance(selectors, list):
        raise PpgpError(f"--selectors {path}: give a labels.json or a JSON list of selectors")
    records = []
    for number, selector in enumerate(selectors, start=1):
        try:
            records.append(normalize_selector(selector))
        except PpgpError as err:
            raise PpgpError(f"--selectors {path}: selector {number}: {err}") from None
    return records


def _selectors(boxes, spheres, face_files, features, views, rects, visible_only, fov, aspect,
               selector_files):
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
    records = [normalize_selector(s) for s in selectors]
    for path in selector_files:
        more = _file_selectors(path)
        records += more
        names += [f"selector {k} of --selectors {path}" for k in range(1, len(more) + 1)]
    return records, names


def _describe(record: dict) -> str:
    """One line naming a selector record for the summary."""
    def numbers(values):
        return " ".join(f"{v:g}" for v in values)

    if record.get("remove"):
        return "remove " + _describe({k: v for k, v in record.items() if k != "remove"})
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
@click.option("--selectors", "selector_files", type=click.Path(dir_okay=False), multiple=True,
              metavar="FILE", help="Also the selectors of this labels.json (or JSON list), "
                                   "in order.")
@click.option("-o", "--output", type=click.Path(dir_okay=False), default=None,
              help="Where to write labels.json (format ppgp.labels/1, see docs/formats.md); "
                   "required unless --gui (default labels.json there).")
@click.option("--gui", is_flag=True, help="Label in the browser (see above).")
@click.option("--host", default="127.0.0.1", show_default=True,
              help="With --gui: the address to serve on (loopback: this machine only).")
@click.option("--port", type=click.IntRange(1, 65535), default=None,
              help="With --gui: the port to serve on  [default: 8080 or the next free one].")
@click.option("--preview", type=click.Path(dir_okay=False), default=None, metavar="PNG",
              help="Also write a PNG of the part, private faces red and public grey: each "
                   "--view with its --rect (up to four), then iso views.")
@click.option("--preview-mesh", type=click.Path(dir_okay=False), default=None,
              metavar="MESH", help="Also write the part (file frame and units) with a colour "
                                   "per face, private red and public grey (.ply or .glb).")
def label_command(part, units, max_faces, boxes, spheres, face_files, features, views, rects,
                  visible_only, fov, aspect, selector_files, output, gui, host, port, preview,
                  preview_mesh):
    if gui and (preview is not None or preview_mesh is not None):
        raise PpgpError("--preview and --preview-mesh do not apply with --gui: the page shows "
                        "the label")
    if not gui and (host != "127.0.0.1" or port is not None):
        raise PpgpError("--host and --port go with --gui")
    if output is None and not gui:
        raise PpgpError("give -o labels.json (where to write the labels)")
    if preview is not None and not preview.lower().endswith(".png"):
        raise PpgpError(f"--preview {preview!r}: give a file name ending in .png")
    mesh_type = check_mesh_suffix(preview_mesh) if preview_mesh is not None else None
    if gui:  # before loading the part: a taken port or a wrong --host is said at once
        from planner.owner.label_gui import listen_check

        listen_check(host, 0 if port is None else port)
    selectors, names = _selectors(boxes, spheres, face_files, features, views, rects,
                                  visible_only, fov, aspect, selector_files)
    loaded = open_part(part, units, max_faces)
    masks = [select(loaded, s) for s in selectors]
    labels = labels_from_masks(loaded, selectors, masks, names)
    if gui:
        options = (("--units", units) if units != "auto" else ()) + (
            ("--max-faces", str(max_faces)) if max_faces != DEFAULT_MAX_FACES else ())
        _label_in_browser(loaded, tuple(selectors), output or "labels.json", part, options,
                          host, port)
        return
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


def _label_in_browser(loaded, selectors, output, part_arg, options, host, port):
    """Run the browser tool until Ctrl-C (or SIGTERM); only its Save writes ``output``."""
    import signal
    import threading

    from planner.owner.label_gui import LabelSession, serve

    stop = threading.Event()
    previous = signal.signal(signal.SIGTERM, lambda *_: stop.set())
    try:
        serve(LabelSession(loaded, selectors), output, part_arg, options, host, port, say, stop)
    except KeyboardInterrupt:
        pass
    finally:
        signal.signal(signal.SIGTERM, previous)
    say("labelling stopped")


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
