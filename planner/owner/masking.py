"""Masking phi_Z (paper Section V-B): hide the private zone of a part before upload.

:func:`mask_part` takes a part and its private faces Z and returns a :class:`MaskedPart`, every
face with a role (:mod:`planner.roles`): public surface of the true part, or mask surface that
stands in for private geometry. Three methods:

- ``delete``: the public triangles only, with only the vertices they use (the private zone
  becomes holes; the result is open unless nothing is private).
- ``bbox``: each private component (connected by shared edges) is replaced by its box aligned
  with the part frame; ``hull``: by its convex hull. Both are grown by
  :data:`planner.owner.replacements.MARGIN` and zippered to the public surface by a union with
  the true solid (:mod:`planner.owner.zipper`), so the masked part is watertight whenever the
  input is, also for a loader that merges vertices by position (the union's output is welded
  at 0.1 micrometre). Public surface inside a replacement is swallowed (reported in the notes).

manifold3d only takes closed meshes, so a part it refuses (an open input: 4 of the 30 shared
parts) goes down the fallback chain of :mod:`planner.owner.zipper`, and the notes say so and
which step worked:

1. merge boundary vertices closer than 10 micrometres (seams that almost meet), then union;
2. also fill each boundary loop with a fan to its centroid (mask faces: made-up geometry),
   then union;
3. last resort: the public faces and the replacement shells side by side, not zippered and
   not watertight.

The last step cannot fail; masking is refused (PpgpError) for an unknown method, a label of the
wrong shape, a label covering every face, or replacements that swallow every public face.

Privacy guard, run on every result: no output face may come from a private triangle and no
private-only vertex (used by no public triangle, see :func:`private_only_vertices`) may lie
within ``LEAK_DISTANCE`` of an output vertex. A failure there is a bug, not a user error: it
raises :class:`PrivacyLeak` and nothing is returned. The output is deterministic: the same part
and label give the same arrays, byte for byte.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from planner.errors import PpgpError
from planner.owner.part import Part
from planner.owner.replacements import private_components
from planner.owner.zipper import MaskedMesh, closed, public_part, zipper
from planner.package import METHODS
from planner.roles import ROLE_PUBLIC

LEAK_DISTANCE = 1e-6  # metres: no private-only vertex may have an output vertex this close
SWALLOWED_NOTE = 0.01  # report swallowed public area above this fraction of the public area


class PrivacyLeak(AssertionError):
    """A masked result still holds private geometry: a bug in masking, never shipped."""


@dataclass(frozen=True, eq=False)
class MaskedPart:
    """A masked part, in the part frame, in metres.

    vertices : (V, 3) float64, metres, part frame
    faces : (F, 3) int64 vertex indices, outward wound
    roles : (F,) uint8, ROLE_PUBLIC (surface of the true part, possibly clipped) or ROLE_MASK
    method : ``delete`` | ``bbox`` | ``hull``
    watertight : bool, whether the masked mesh is closed
    components : int, private connected components removed or replaced
    notes : tuple of str, for the user: fallbacks used, public area swallowed, ...
    public_source : (F,) int64, for each public face the index of the true part's face it lies
        on, -1 for mask faces. Owner-side only (audit and tests): it ties the masked part to
        the true mesh and must NOT go into the upload package.
    """

    vertices: np.ndarray
    faces: np.ndarray
    roles: np.ndarray
    method: str
    watertight: bool
    components: int
    notes: tuple[str, ...]
    public_source: np.ndarray


def _check_label(part: Part, private: np.ndarray, method: str) -> np.ndarray:
    """The label as a (F,) bool array; PpgpError for a bad method or label."""
    if method not in METHODS:
        raise PpgpError(f"unknown masking method {method!r}: choose one of {', '.join(METHODS)}")
    private = np.asarray(private)
    faces = len(part.mesh.faces)
    if private.shape != (faces,) or private.dtype != bool:
        raise PpgpError(
            f"the label is {private.dtype} of shape {private.shape} but part {part.name} has "
            f"{faces} faces: give one true/false per face (was the label made for this part?)"
        )
    if private.all():
        raise PpgpError(
            f"every face of {part.name} is labelled private: nothing left to grasp; "
            "label only the proprietary zone"
        )
    return private


def private_only_vertices(mesh: trimesh.Trimesh, private: np.ndarray) -> np.ndarray:
    """(n, 3) float positions, metres, that only the private zone of ``mesh`` reveals.

    The vertices used by private faces only, less those within LEAK_DISTANCE of a vertex of a
    public face (a near-duplicate vertex across the label's border: the public surface shows
    that point anyway).
    """
    public = np.zeros(len(mesh.vertices), dtype=bool)
    public[mesh.faces[~private]] = True
    private_only = np.zeros(len(mesh.vertices), dtype=bool)
    private_only[mesh.faces[private]] = True
    private_only &= ~public
    points = mesh.vertices[private_only]
    if len(points) and public.any():
        distance, _ = cKDTree(mesh.vertices[public]).query(
            points, distance_upper_bound=LEAK_DISTANCE)
        points = points[~np.isfinite(distance)]
    return points


def _guard(part: Part, private: np.ndarray, out: MaskedMesh) -> None:
    """Raise PrivacyLeak if ``out`` holds a private face or a private-only vertex."""
    public = out.public_source >= 0
    if np.any(private[out.public_source[public]]):
        raise PrivacyLeak(f"masking {part.name}: an output face comes from a private face")
    hidden = private_only_vertices(part.mesh, private)
    if len(hidden):
        distance, _ = cKDTree(out.vertices).query(hidden, distance_upper_bound=LEAK_DISTANCE)
        if np.isfinite(distance).any():
            raise PrivacyLeak(f"masking {part.name}: a private-only vertex is in the output")


def surface_area(vertices: np.ndarray, faces: np.ndarray) -> float:
    """Total area of (F, 3) faces over (V, 3) vertices, in the square of their unit (m^2 here)."""
    corners = vertices[faces]
    cross = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    return float(np.linalg.norm(cross, axis=1).sum() / 2)


def mask_part(part: Part, private: np.ndarray, method: str) -> MaskedPart:
    """Mask the private zone of ``part`` with ``method`` (see the module docstring).

    part : a loaded part (planner.owner.part.load_part)
    private : (F,) bool over ``part.mesh.faces``, True = private (the label Z)
    method : ``delete`` | ``bbox`` | ``hull``
    An empty label returns the part unchanged (all faces public, public_source = arange(F)).
    Raises PpgpError for an unknown method, a label of the wrong shape, a label covering every
    face, or a result with no public face left.
    """
    private = _check_label(part, private, method)
    vertices = np.asarray(part.mesh.vertices, dtype=np.float64)
    faces = np.asarray(part.mesh.faces, dtype=np.int64)
    if not private.any():
        return MaskedPart(vertices.copy(), faces.copy(),
                          np.full(len(faces), ROLE_PUBLIC, dtype=np.uint8), method,
                          part.watertight, 0, ("nothing is private: the part is sent unchanged",),
                          np.arange(len(faces)))
    components = private_components(part.mesh.face_adjacency, private)
    if method == "delete":
        out = public_part(vertices, faces, private)
        notes = [f"{len(components)} private component(s) deleted: the masked part is open "
                 "there"]
    else:
        out = zipper(vertices, faces, private, components, method)
        notes = list(out.notes)
    public = out.roles == ROLE_PUBLIC
    if not public.any():
        hint = " or use --method hull" if method == "bbox" else ""
        raise PpgpError(f"the {method} replacements of {part.name} swallow its whole public "
                        f"surface: nothing left to grasp; label a smaller zone{hint}")
    _guard(part, private, out)
    if not part.watertight:
        notes.insert(0, f"{part.name} is not watertight (an open mesh)")
    swallowed = 1.0 - (surface_area(out.vertices, out.faces[public])
                       / surface_area(vertices, faces[~private]))
    if swallowed > SWALLOWED_NOTE:
        notes.append(f"the {method} replacements swallow {100 * swallowed:.1f} % of the public "
                     "surface (no grasp contacts there)")
    return MaskedPart(out.vertices, out.faces, out.roles, method, closed(out.faces),
                      len(components), tuple(notes), out.public_source)
