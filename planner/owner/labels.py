"""Private-zone labels Z: a private flag per triangle of the loaded part (privacy side, III-C).

The paper's labelling tool marks a triangle private when it "projects within" a box the user
drags over the part; ``gamma`` = Area(private) / Area(mesh) measures the degree of privacy.
Here a label is made from selectors, combined by union (less the ``remove`` ones, below); no
selector means nothing is private (the unmasked baseline), and a selector that selects no face
is an error naming the part's file-frame bounding box (a box in the wrong units would otherwise
send the part unmasked).
Faces are those of ``part.mesh`` as :func:`load_part` makes them (after its repairs), in its
order.

Selectors (dicts with a ``kind``; :func:`normalize_selector` validates one and returns its
canonical record, the form kept in :class:`Labels` and in labels.json):

- ``{"kind": "box", "min": [x, y, z], "max": [x, y, z]}``: the triangles whose centroid lies
  in the CLOSED axis-aligned box, in the input file's own frame and units (``min <= max``
  on every axis; equal bounds give a flat box). A centroid on the boundary is inside; to
  absorb the round-off of mapping the part frame back to the file frame, the bounds are
  widened by 1e-9 of the file-frame bounding-box diagonal.
- ``{"kind": "sphere", "center": [x, y, z], "radius": r}``: centroid within distance ``r``
  (> 0) of ``center``, closed, same frame, units and tolerance.
- ``{"kind": "faces", "file": str | None, "count": k, "indices": [i, ...]}``: face indices
  of ``part.mesh``; the record keeps them sorted and unique with their ``count`` and the file
  they came from (:func:`read_face_file`). Negative or non-integer indices are refused, and
  indices beyond the part's faces when selecting.
- ``{"kind": "feature", "name": str}``: a named secret feature of a built-in part
  (``part.features``), exactly its faces.
- ``{"kind": "view", "azimuth": deg, "elevation": deg, "rect": [u0, v0, u1, v1],
  "visible_only": bool, "fov_y": rad, "aspect": w/h}``: the paper's drag-a-box tool without a
  screen. :func:`view_camera` looks at the part from azimuth/elevation in the FILE frame
  (azimuth about the file's +z from +x, elevation above its xy plane, degrees) with the
  perspective camera of :mod:`planner.owner.camera` (viser's model: vertical ``fov_y`` in
  radians, default 75 degrees; ``aspect`` = width / height, default 1), placed so the
  sphere about the centre of the file-frame bounding box through its corners just fits.
  A triangle is private if its centroid projects into the closed normalized rectangle
  (viser's ``on_rect_select`` coordinates: (0, 0) upper-left, u right, v down, ``0 <= u0 <
  u1 <= 1``, ``0 <= v0 < v1 <= 1``) in front of the camera. The centroid rule is the one of
  ``box`` and ``sphere``: a triangle straddling the rectangle's edge is in if and only if its
  centroid is. With ``visible_only`` a triangle must also be visible: a ray from the camera
  to its centroid (embree, through trimesh) first hits that triangle, or hits something no
  nearer than the centroid less 1e-4 of the bounding-sphere radius, or nothing.
  :func:`select_rect` is the same rule for any :class:`Camera` (the browser tool's).

Any selector may carry ``"remove": true`` (the browser tool's "remove from the label"): the
faces it picks are taken out of those the selectors before it made private, instead of added,
so the order of selectors matters once one removes. The canonical record keeps the key only
when it is true: labels without removal read and write as before.

:func:`read_labels` validates a labels.json fully and refuses labels made for another part
(the ``part_sha256`` of :func:`load_part`); :func:`check_nested` checks that a sequence of
labels is nested (each private set contains the one before), the premise of the paper's
coverage-monotonicity argument (Section IV).

labels.json (``ppgp.labels/1``, :func:`labels_document`): ``format``; ``part`` (name),
``part_sha256``, ``units`` and ``scale_to_m`` of the loaded part; ``faces`` (its face count);
``selectors`` (the canonical records above, in order); ``private_faces`` (sorted face
indices); ``private_count``; ``gamma`` (private area / total area, from ``part.face_areas``,
summed exactly: the same bytes on every CPU and numpy).
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import trimesh

from planner.errors import PpgpError
from planner.owner.camera import DEFAULT_FOV_Y, Camera
from planner.owner.part import Part

FORMAT = "ppgp.labels/1"
BOX_TOLERANCE = 1e-9  # of the file-frame bounding-box diagonal
VISIBILITY_TOLERANCE = 1e-4  # of the file-frame bounding-sphere radius
GAMMA_TOLERANCE = 1e-9  # a labels file's gamma against the one recomputed from its faces
_FIELDS = ("format", "part", "part_sha256", "units", "scale_to_m", "faces", "selectors",
           "private_faces", "private_count", "gamma")


@dataclass(frozen=True, eq=False)
class Labels:
    """The private zone Z of one part.

    part_sha256 : str, the ``sha256`` of the part the labels were made for
    private : (F,) bool, read-only, Z(t) for each face of ``part.mesh``
    selectors : tuple of dict, the canonical selector records it was made from
    gamma : float, private area / total area, in [0, 1]
    """

    part_sha256: str
    private: np.ndarray
    selectors: tuple[dict, ...]
    gamma: float

    def __post_init__(self) -> None:
        private = np.array(self.private, dtype=bool).reshape(-1)
        private.flags.writeable = False
        object.__setattr__(self, "private", private)
        object.__setattr__(self, "selectors", tuple(dict(s) for s in self.selectors))
        object.__setattr__(self, "gamma", float(self.gamma))

    @property
    def private_faces(self) -> np.ndarray:
        """(k,) int64, sorted indices of the private faces."""
        return np.flatnonzero(self.private)

    @property
    def count(self) -> int:
        """Number of private faces."""
        return int(self.private.sum())


# ---- validation of selector values (no part needed) --------------------------------------


def _real(value: Any, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise PpgpError(f"{what} must be a number, got {value!r}")
    if not math.isfinite(value):
        raise PpgpError(f"{what} must be a finite number, got {value}")
    return float(value)


def _reals(value: Any, count: int, what: str) -> list[float]:
    if not isinstance(value, (list, tuple, np.ndarray)) or len(value) != count:
        raise PpgpError(f"{what} must be {count} numbers, got {value!r}")
    return [_real(v, what) for v in value]


def _index_array(value: Any, what: str) -> np.ndarray:
    """(k,) int64 face indices as given, from a list of non-negative integers."""
    try:
        array = np.asarray(value) if isinstance(value, (list, tuple, np.ndarray)) else None
    except ValueError:  # a ragged list
        array = None
    if array is not None and array.ndim == 1 and array.size == 0:
        return np.zeros(0, dtype=np.int64)
    if array is None or array.ndim != 1 or array.dtype.kind not in "iu":
        raise PpgpError(f"{what} must be a list of integer face indices")
    if array.min() < 0:
        raise PpgpError(f"{what}: face index {int(array.min())} is negative; indices start at 0")
    return array.astype(np.int64)


def _indices(value: Any, what: str) -> np.ndarray:
    """(k,) int64 sorted unique face indices from a list of non-negative integers."""
    return np.unique(_index_array(value, what))


def _box(selector: Mapping) -> dict:
    lower = _reals(selector.get("min"), 3, "box min")
    upper = _reals(selector.get("max"), 3, "box max")
    for axis, lo, hi in zip("xyz", lower, upper):
        if lo > hi:
            raise PpgpError(f"box {axis}min {lo:g} is greater than {axis}max {hi:g}: "
                            "give XMIN YMIN ZMIN XMAX YMAX ZMAX")
    return {"kind": "box", "min": lower, "max": upper}


def _sphere(selector: Mapping) -> dict:
    center = _reals(selector.get("center"), 3, "sphere centre")
    radius = _real(selector.get("radius"), "sphere radius")
    if radius <= 0.0:
        raise PpgpError(f"sphere radius must be > 0, got {radius:g}")
    return {"kind": "sphere", "center": center, "radius": radius}


def _faces(selector: Mapping) -> dict:
    source = selector.get("file")
    if source is not None and not isinstance(source, str):
        raise PpgpError(f"faces selector file must be a path or null, got {source!r}")
    indices = _indices(selector.get("indices"), f"faces {source or 'selector'}")
    return {"kind": "faces", "file": source, "count": len(indices), "indices": indices.tolist()}


def _feature(selector: Mapping) -> dict:
    name = selector.get("name")
    if not isinstance(name, str) or not name:
        raise PpgpError(f"feature selector needs a feature name, got {name!r}")
    return {"kind": "feature", "name": name}


def _rect(value: Any) -> list[float]:
    rect = _reals(value, 4, "view rect")
    u0, v0, u1, v1 = rect
    if not (0.0 <= u0 < u1 <= 1.0 and 0.0 <= v0 < v1 <= 1.0):
        raise PpgpError(f"view rect {' '.join(f'{x:g}' for x in rect)} must satisfy "
                        "0 <= U0 < U1 <= 1 and 0 <= V0 < V1 <= 1 (normalized screen "
                        "coordinates, origin at the upper-left corner)")
    return rect


def _view(selector: Mapping) -> dict:
    azimuth = _real(selector.get("azimuth"), "view azimuth")
    elevation = _real(selector.get("elevation"), "view elevation")
    if not -90.0 <= elevation <= 90.0:
        raise PpgpError(f"view elevation must be within [-90, 90] degrees, got {elevation:g}")
    visible_only = selector.get("visible_only", False)
    if not isinstance(visible_only, bool):
        raise PpgpError(f"view visible_only must be true or false, got {visible_only!r}")
    fov_y = _real(selector.get("fov_y", DEFAULT_FOV_Y), "view fov_y")
    if not 0.0 < fov_y < math.pi:
        raise PpgpError("view fov_y must be between 0 and 180 degrees, "
                        f"got {math.degrees(fov_y):g}")
    aspect = _real(selector.get("aspect", 1.0), "view aspect")
    if aspect <= 0.0:
        raise PpgpError(f"view aspect (width / height) must be > 0, got {aspect:g}")
    return {"kind": "view", "azimuth": azimuth, "elevation": elevation,
            "rect": _rect(selector.get("rect")), "visible_only": visible_only,
            "fov_y": fov_y, "aspect": aspect}


# ---- selection on a part ------------------------------------------------------------------


def file_centroids(part: Part) -> np.ndarray:
    """(F, 3) float, the centroids of ``part.mesh``'s faces in the file's frame and units."""
    return part.to_file_frame(part.mesh.triangles_center)


def file_bounds(part: Part) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper corners ((3,) float each) of the part's bounding box in the file's
    frame and units: the box ``--box`` and ``--sphere`` numbers live in."""
    vertices = part.to_file_frame(part.mesh.vertices)
    return vertices.min(axis=0), vertices.max(axis=0)


def _bounding_sphere(part: Part) -> tuple[np.ndarray, float]:
    """Centre (3,) and radius of the sphere about the centre of the part's file-frame
    bounding box through its corners, in file units."""
    lower, upper = file_bounds(part)
    return (lower + upper) / 2.0, float(np.linalg.norm(upper - lower)) / 2.0


def _box_tolerance(part: Part) -> float:
    return BOX_TOLERANCE * 2.0 * _bounding_sphere(part)[1]


def _pick_box(part: Part, record: dict) -> np.ndarray:
    tol = _box_tolerance(part)
    centroids = file_centroids(part)
    lower = np.asarray(record["min"]) - tol
    upper = np.asarray(record["max"]) + tol
    return np.all((centroids >= lower) & (centroids <= upper), axis=1)


def _pick_sphere(part: Part, record: dict) -> np.ndarray:
    distance = np.linalg.norm(file_centroids(part) - np.asarray(record["center"]), axis=1)
    return distance <= record["radius"] + _box_tolerance(part)


def _pick_faces(part: Part, record: dict) -> np.ndarray:
    count = len(part.mesh.faces)
    indices = np.asarray(record["indices"], dtype=np.int64)
    if len(indices) and indices[-1] >= count:
        source = record["file"] or "the faces selector"
        raise PpgpError(f"face index {int(indices[-1])} from {source} is out of range: "
                        f"{part.name} has {count} faces (0..{count - 1}) as ppgp loads it")
    private = np.zeros(count, dtype=bool)
    private[indices] = True
    return private


def _pick_feature(part: Part, record: dict) -> np.ndarray:
    name = record["name"]
    if not part.features:
        raise PpgpError(f"{part.name} has no named features (only built-in parts have them): "
                        "select with --box, --sphere, --faces or --view")
    if name not in part.features:
        raise PpgpError(f"{part.name} has no feature {name!r}: choose one of "
                        f"{', '.join(sorted(part.features))}")
    private = np.zeros(len(part.mesh.faces), dtype=bool)
    private[part.features[name]] = True
    return private


def view_camera(part: Part, azimuth: float, elevation: float, fov_y: float = DEFAULT_FOV_Y,
                aspect: float = 1.0) -> Camera:
    """The orbit camera of a view selector, in the file's frame and units.

    Looks at the centre of the file-frame bounding box from ``azimuth``/``elevation``
    (degrees, see :meth:`Camera.orbit`) and frames the sphere through the box's corners.
    """
    center, radius = _bounding_sphere(part)
    return Camera.orbit(center, radius, azimuth, elevation, fov_y, aspect)


def visible_faces(part: Part, camera: Camera, faces: np.ndarray) -> np.ndarray:
    """(k,) bool: whether each face in ``faces`` ((k,) int) is seen at its centroid by
    ``camera`` (file frame and units; the rule of ``visible_only``, module docstring)."""
    mesh = trimesh.Trimesh(part.to_file_frame(part.mesh.vertices), part.mesh.faces, process=False)
    offsets = mesh.triangles_center[faces] - camera.position
    distance = np.linalg.norm(offsets, axis=1)
    origins = np.broadcast_to(camera.position, offsets.shape)
    hit_faces, rays, locations = mesh.ray.intersects_id(
        origins, offsets / distance[:, None], multiple_hits=False, return_locations=True)
    first_face = np.full(len(faces), -1)
    first_distance = np.full(len(faces), np.inf)
    first_face[rays] = hit_faces
    first_distance[rays] = np.linalg.norm(locations - camera.position, axis=1)
    tol = VISIBILITY_TOLERANCE * _bounding_sphere(part)[1]
    return (first_face == faces) | (first_distance >= distance - tol)


def select_rect(part: Part, camera: Camera, rect: Sequence[float],
                visible_only: bool = False) -> np.ndarray:
    """(F,) bool: faces whose file-frame centroid projects into ``rect`` seen by ``camera``.

    camera : a :class:`Camera` in the file's frame and units
    rect : [u0, v0, u1, v1], closed, normalized screen coordinates (upper-left origin, v down)
    visible_only : also require the centroid not to be occluded (see the module docstring)
    """
    u0, v0, u1, v1 = _rect(list(rect))
    uv, _ = camera.project(file_centroids(part))
    inside = (uv[:, 0] >= u0) & (uv[:, 0] <= u1) & (uv[:, 1] >= v0) & (uv[:, 1] <= v1)
    if visible_only and inside.any():
        faces = np.flatnonzero(inside)
        inside[faces[~visible_faces(part, camera, faces)]] = False
    return inside


def _pick_view(part: Part, record: dict) -> np.ndarray:
    camera = view_camera(part, record["azimuth"], record["elevation"], record["fov_y"],
                         record["aspect"])
    return select_rect(part, camera, record["rect"], record["visible_only"])


class _Kind(NamedTuple):
    normalize: Callable[[Mapping], dict]
    pick: Callable[[Part, dict], np.ndarray]


_KINDS: dict[str, _Kind] = {
    "box": _Kind(_box, _pick_box),
    "sphere": _Kind(_sphere, _pick_sphere),
    "faces": _Kind(_faces, _pick_faces),
    "feature": _Kind(_feature, _pick_feature),
    "view": _Kind(_view, _pick_view),
}
SELECTOR_KINDS: tuple[str, ...] = tuple(_KINDS)


def normalize_selector(selector: Mapping) -> dict:
    """Validate a selector dict and return its canonical record (see the module docstring).

    Raises PpgpError (one line) for an unknown kind or a bad value (NaN, a radius <= 0,
    min > max, a rect outside [0, 1] or empty, a negative face index, ...).
    """
    kind = selector.get("kind") if isinstance(selector, Mapping) else None
    if kind not in _KINDS:
        raise PpgpError(f"unknown selector {selector!r}: the kind must be one of "
                        f"{', '.join(SELECTOR_KINDS)}")
    remove = selector.get("remove", False)
    if not isinstance(remove, bool):
        raise PpgpError(f"selector remove must be true or false, got {remove!r}")
    record = _KINDS[kind].normalize(selector)
    return {**record, "remove": True} if remove else record


def select(part: Part, selector: Mapping) -> np.ndarray:
    """(F,) bool over ``part.mesh.faces``: the faces one selector picks."""
    record = normalize_selector(selector)
    return _KINDS[record["kind"]].pick(part, record)


def select_box(part: Part, lower: Sequence[float], upper: Sequence[float]) -> np.ndarray:
    """(F,) bool: centroid in the closed box [lower, upper] ((3,) each, file frame and units)."""
    return select(part, {"kind": "box", "min": list(lower), "max": list(upper)})


def select_sphere(part: Part, center: Sequence[float], radius: float) -> np.ndarray:
    """(F,) bool: centroid within ``radius`` of ``center`` ((3,)), file frame and units."""
    return select(part, {"kind": "sphere", "center": list(center), "radius": radius})


def select_faces(part: Part, indices: Sequence[int]) -> np.ndarray:
    """(F,) bool: the given face indices of ``part.mesh``."""
    return select(part, {"kind": "faces", "file": None, "indices": indices})


def select_feature(part: Part, name: str) -> np.ndarray:
    """(F,) bool: the faces of the built-in part's feature ``name``."""
    return select(part, {"kind": "feature", "name": name})


def select_view(part: Part, azimuth: float, elevation: float, rect: Sequence[float],
                visible_only: bool = False, fov_y: float = DEFAULT_FOV_Y,
                aspect: float = 1.0) -> np.ndarray:
    """(F,) bool: the view selector (degrees for azimuth/elevation, radians for fov_y)."""
    return select(part, {"kind": "view", "azimuth": azimuth, "elevation": elevation,
                         "rect": list(rect), "visible_only": visible_only, "fov_y": fov_y,
                         "aspect": aspect})


def read_face_file(path: str | Path) -> np.ndarray:
    """(k,) int64 sorted unique face indices from a file.

    The file holds a JSON list of integers, or integers separated by whitespace and/or commas.
    """
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as err:
        raise PpgpError(f"cannot read the faces file {path}: {err.strerror or err}") from None
    if text.lstrip().startswith("["):
        try:
            value = json.loads(text)
        except json.JSONDecodeError as err:
            raise PpgpError(f"faces file {path} is not valid JSON: {err.msg} "
                            f"(line {err.lineno} column {err.colno})") from None
        return _indices(value, f"faces file {path}")
    tokens = [t for t in re.split(r"[\s,]+", text) if t]
    try:
        indices = np.array(tokens, dtype=str).astype(np.int64)
    except ValueError:
        bad = next(t for t in tokens if not re.fullmatch(r"[+-]?\d+", t))
        raise PpgpError(f"faces file {path}: {bad!r} is not an integer face index; give "
                        "integers separated by spaces, commas or newlines, or a JSON list"
                        ) from None
    return _indices(indices, f"faces file {path}")


# ---- labels ---------------------------------------------------------------------------------


def gamma_of(part: Part, private: np.ndarray) -> float:
    """Private area / total area of ``part.mesh`` for (F,) bool ``private`` (paper III-C).

    From the file-frame face areas, each sum correctly rounded (``math.fsum``), so that gamma
    depends on the file and the faces only, not on the CPU's BLAS kernel or numpy's summation
    order."""
    areas = part.face_areas
    return math.fsum(areas[private]) / math.fsum(areas)


UNIT_NAMES = {"m": "m", "cm": "cm", "mm": "mm", "in": "inches"}


def _numbers(values: Sequence[float], size: float) -> str:
    """``[x y z]`` to 6 digits; within 1e-9 of ``size`` of 0 (frame round-off) shows as 0."""
    return "[" + " ".join(f"{v if abs(v) > 1e-9 * size else 0.0:.6g}" for v in values) + "]"


def _selects_nothing(part: Part, record: dict, name: str) -> PpgpError:
    """The error for a selector (canonical ``record``, called ``name``) that picked no face:
    it names the part's file-frame bounding box, the frame and units of --box and --sphere."""
    lower, upper = file_bounds(part)
    size = float(np.max(upper - lower))
    kind = record["kind"]
    if kind == "box":
        outside = bool(np.any(np.asarray(record["min"]) > upper)
                       or np.any(np.asarray(record["max"]) < lower))
        why = "it lies outside the part" if outside else "no face centroid is inside it"
        todo = "give the box in those units"
    elif kind == "sphere":
        center = np.asarray(record["center"])
        gap = float(np.linalg.norm(np.maximum(0.0, np.maximum(lower - center, center - upper))))
        outside = gap > record["radius"]
        why = "it lies outside the part" if outside else "no face centroid is within it"
        todo = "give the centre and radius in those units"
    elif kind == "view":
        unseen = " unoccluded" if record["visible_only"] else ""
        why = f"no face centroid projects{unseen} into its rectangle"
        todo = "draw the rectangle over the part as this view shows it"
    elif kind == "faces":
        why = "it lists no face index"
        todo = f"give face indices in 0..{len(part.mesh.faces) - 1}"
    else:
        why = "the feature has no face in the part as ppgp loads it"
        todo = "choose another feature"
    bounds = f"{_numbers(lower, size)} to {_numbers(upper, size)} {UNIT_NAMES[part.units]}"
    return PpgpError(
        f"{name} selects no triangle ({why}); the part's bounding box in the file frame is "
        f"{bounds}; {todo} (no selector at all gives the unmasked baseline)")


def labels_from_masks(part: Part, selectors: Sequence[Mapping], masks: Sequence[np.ndarray],
                      names: Sequence[str] | None = None) -> Labels:
    """Labels from selectors and the (F,) bool faces each picked: in order, each selector's
    faces become private, or public again for a ``remove`` selector (without removal: the
    union).

    names : what to call each selector in an error (default ``selector 1 (box)``, ...)
    Raises PpgpError if a selector picked no face: a selector that selects nothing (a box in
    the wrong units, a rectangle beside the part) would otherwise let the part go unmasked.
    Labels with nothing private come from no selector at all.
    """
    count = len(part.mesh.faces)
    records = tuple(normalize_selector(s) for s in selectors)
    names = (list(names) if names is not None else
             [f"selector {i} ({r['kind']})" for i, r in enumerate(records, start=1)])
    private = np.zeros(count, dtype=bool)
    for record, mask, name in zip(records, masks, names):
        mask = np.asarray(mask, dtype=bool).reshape(count)
        if not mask.any():
            raise _selects_nothing(part, record, name)
        if record.get("remove"):
            private &= ~mask
        else:
            private |= mask
    return Labels(part.sha256, private, records, gamma_of(part, private))


def make_labels(part: Part, selectors: Sequence[Mapping],
                names: Sequence[str] | None = None) -> Labels:
    """Labels of ``part`` from selector dicts (union, less ``remove`` selectors); no
    selector: nothing private, gamma 0.

    PpgpError if any selector selects no face (see :func:`labels_from_masks`).
    """
    return labels_from_masks(part, selectors, [select(part, s) for s in selectors], names)


def _refuse_other_part(sha256: str, part: Part, made_for: str) -> None:
    """PpgpError unless ``sha256`` is ``part``'s; ``made_for`` says whose labels they are."""
    if sha256 != part.sha256:
        raise PpgpError(
            f"{made_for} (sha256 {sha256[:12]}), not for {part.name} (sha256 "
            f"{part.sha256[:12]}; the same file with other --units is another part): "
            "label this part with 'ppgp label'"
        )


def labels_document(part: Part, labels: Labels) -> dict:
    """The ``ppgp.labels/1`` document of ``labels`` for ``part`` (refuses another part's)."""
    _refuse_other_part(labels.part_sha256, part, "these labels were made for another part")
    if len(labels.private) != len(part.mesh.faces):
        raise PpgpError(f"these labels have {len(labels.private)} faces; {part.name} has "
                        f"{len(part.mesh.faces)}")
    return {
        "format": FORMAT,
        **part.identity(),
        "faces": len(part.mesh.faces),
        "selectors": list(labels.selectors),
        "private_faces": labels.private_faces,
        "private_count": labels.count,
        "gamma": labels.gamma,
    }


def _load_document(path: Path) -> dict:
    try:
        text = path.read_text()
    except OSError as err:
        raise PpgpError(f"cannot read labels file {path}: {err.strerror or err}") from None
    try:
        document = json.loads(text)
    except json.JSONDecodeError as err:
        raise PpgpError(f"{path} is not a labels file: invalid JSON ({err.msg} at line "
                        f"{err.lineno} column {err.colno})") from None
    if not isinstance(document, dict):
        raise PpgpError(f"{path} is not a labels file: expected a JSON object of format {FORMAT}")
    if document.get("format") != FORMAT:
        raise PpgpError(f"{path} has format {document.get('format')!r}, not {FORMAT}: "
                        "give a file written by 'ppgp label'")
    missing = [k for k in _FIELDS if k not in document]
    if missing:
        raise PpgpError(f"{path} is not a complete labels file: it lacks {', '.join(missing)}")
    return document


def _integer(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def read_labels(path: str | Path, part: Part) -> Labels:
    """Read and fully validate a labels.json for ``part``; PpgpError (one line) if anything
    is wrong, including labels made for another part."""
    path = Path(path)
    doc = _load_document(path)
    sha = doc["part_sha256"]
    if not isinstance(sha, str):
        raise PpgpError(f"{path}: part_sha256 must be a string")
    _refuse_other_part(sha, part, f"{path} holds labels made for part {doc['part']!r}")
    count = len(part.mesh.faces)
    if doc["units"] != part.units or doc["scale_to_m"] != part.scale_to_m:
        raise PpgpError(f"{path}: units {doc['units']!r} / scale_to_m {doc['scale_to_m']!r} do "
                        f"not match the part ({part.units}, {part.scale_to_m})")
    if not _integer(doc["faces"]) or doc["faces"] != count:
        raise PpgpError(f"{path} was made for a part with {doc['faces']!r} faces; "
                        f"{part.name} has {count}")
    array = _index_array(doc["private_faces"], f"{path}: private_faces")
    if array.size and (array[-1] >= count or np.any(np.diff(array) <= 0)):
        raise PpgpError(f"{path}: private_faces must be sorted, unique face indices in "
                        f"0..{count - 1}")
    if not _integer(doc["private_count"]) or doc["private_count"] != len(array):
        raise PpgpError(f"{path}: private_count {doc['private_count']!r} is not the number of "
                        f"private faces ({len(array)})")
    private = np.zeros(count, dtype=bool)
    private[array] = True
    gamma = gamma_of(part, private)
    if isinstance(doc["gamma"], bool) or not isinstance(doc["gamma"], (int, float)) \
            or not abs(doc["gamma"] - gamma) <= GAMMA_TOLERANCE:
        raise PpgpError(f"{path}: gamma {doc['gamma']!r} does not match its private faces "
                        f"(their area share is {gamma:.12g})")
    if not isinstance(doc["selectors"], list):
        raise PpgpError(f"{path}: selectors must be a list")
    for number, selector in enumerate(doc["selectors"], start=1):
        try:
            canonical = normalize_selector(selector)
        except PpgpError as err:
            raise PpgpError(f"{path}: selector {number}: {err}") from None
        if canonical != selector:
            raise PpgpError(f"{path}: selector {number} is not as 'ppgp label' writes it: "
                            f"{selector!r}")
    return Labels(sha, private, tuple(doc["selectors"]), float(doc["gamma"]))


def check_nested(labels: Sequence[Labels], names: Sequence[str] | None = None) -> None:
    """Check that each label's private faces contain the previous label's.

    labels : labels of one part, least private first
    names : what to call them in the error (default ``labels 1``, ``labels 2``, ...)
    Raises PpgpError naming the first pair that is not nested, or a label of another part.
    """
    names = list(names) if names is not None else [f"labels {i}" for i in range(1, len(labels) + 1)]
    for index in range(1, len(labels)):
        before, after = labels[index - 1], labels[index]
        if after.part_sha256 != before.part_sha256:
            raise PpgpError(f"{names[index]} is for another part than {names[index - 1]}")
        lost = np.flatnonzero(before.private & ~after.private)
        if len(lost):
            raise PpgpError(
                f"{names[index - 1]} is not nested in {names[index]}: {len(lost)} of its private "
                f"faces (first: face {int(lost[0])}) are public in {names[index]}; each label "
                "must contain the one before it"
            )
