"""Zippering replacement solids to the public surface: a provenance-tracked union.

The masked part is the union of the true solid with one replacement solid per private
component (:mod:`planner.owner.replacements`), computed by manifold3d with the true part's
triangles as one run (``face_id`` = the true face index) and each replacement, and each
made-up hole cap, as runs of their own (:mod:`planner.owner.provenance`). An output triangle
from the true part's run is public and knows its source face; every other output triangle is
mask surface. Public surface inside a replacement disappears, public triangles that cross one
are clipped along it, and the private triangles, all inside their grown replacements, vanish.

manifold3d takes only closed, consistently wound meshes (an open mesh gives status
NotManifold and an empty result, no exception), so :func:`zipper` tries, in order:

1. the true mesh as it is, if it is closed (every watertight shared and built-in part);
2. if it has open seams, those closed: boundary vertices closer than ``MERGE_DISTANCE`` merged
   (:func:`merge_seams`; an export whose seams almost meet); public faces at a merged vertex
   then lie within ``MERGE_DISTANCE`` (not exactly) on their source triangles, and the
   replacements are grown over both positions of every private vertex;
3. if it still has holes, the merged mesh with each boundary loop filled by a fan to the loop's centroid; the
   filled triangles are made-up geometry, so their surviving pieces get the mask role;
4. last resort: the public faces as they are, concatenated with the closed replacement
   shells, not zippered (the result is not watertight). This step cannot fail, so an open
   part is refused only for the reasons any part is (:mod:`planner.owner.masking`).

Each fallback used is reported in the notes.

The union's output is then welded (:func:`weld`): manifold3d leaves distinct vertices 1e-13
to 1e-8 m apart and slivers of 1e-17 m^2 where surfaces cross almost at a vertex, closed by
index but open to any loader that merges vertices by position. Vertices closer than
``WELD_DISTANCE`` (MARGIN / 100) become one, the faces that collapse go, and every face keeps
its role.
"""

from __future__ import annotations

from dataclasses import dataclass

import manifold3d
import numpy as np
from scipy.spatial import cKDTree

from planner.owner.mass import cap_boundary
from planner.owner.provenance import tracked_mesh, tracked_solid
from planner.owner.replacements import MARGIN, replacement
from planner.roles import ROLE_MASK, ROLE_PUBLIC

MERGE_DISTANCE = 1e-5  # metres: open seams whose boundary vertices are this close get merged
WELD_DISTANCE = MARGIN / 100  # metres (0.1 micrometre): union output vertices this close weld
Shell = tuple[np.ndarray, np.ndarray]  # (m, 3) float vertices, (k, 3) int faces of a solid


@dataclass(frozen=True)
class MaskedMesh:
    """A masked mesh before the privacy checks.

    vertices : (V, 3) float64, metres, part frame
    faces : (F, 3) int64
    roles : (F,) uint8, ROLE_PUBLIC or ROLE_MASK
    public_source : (F,) int64, true face index of each public face, -1 for mask faces
    notes : tuple of str, the fallbacks used
    """

    vertices: np.ndarray
    faces: np.ndarray
    roles: np.ndarray
    public_source: np.ndarray
    notes: tuple[str, ...] = ()


def _edges(faces: np.ndarray) -> tuple[np.ndarray, int]:
    """(3F, 2) int64 directed edges of (F, 3) faces, and a base for integer edge keys."""
    return faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2).astype(np.int64), int(faces.max()) + 1


def closed(faces: np.ndarray) -> bool:
    """Whether (F, 3) int faces close up: every directed edge once, its reverse once."""
    edges, base = _edges(faces)
    forward = np.sort(edges[:, 0] * base + edges[:, 1])
    backward = np.sort(edges[:, 1] * base + edges[:, 0])
    return bool(np.all(forward[1:] != forward[:-1]) and np.array_equal(forward, backward))


def public_part(vertices: np.ndarray, faces: np.ndarray, private: np.ndarray) -> MaskedMesh:
    """The public faces of (V, 3) ``vertices`` / (F, 3) ``faces`` with only the vertices they use.

    This is masking by deletion; unused vertices are dropped because they would be private.
    """
    kept = np.flatnonzero(~private)
    used, local = np.unique(faces[kept], return_inverse=True)
    return MaskedMesh(vertices[used], local.reshape(-1, 3),
                      np.full(len(kept), ROLE_PUBLIC, dtype=np.uint8), kept)


def merge_seams(vertices: np.ndarray, faces: np.ndarray, public_vertex: np.ndarray
                ) -> np.ndarray:
    """Close open seams: merge boundary vertices closer than MERGE_DISTANCE.

    vertices : (V, 3) float, metres; faces : (F, 3) int; public_vertex : (V,) bool, used by a
    public face. Only vertices on boundary edges merge, never two ends of one edge (that would
    collapse real geometry), and never transitively: vertices rank public first, then by
    index; a vertex with no better-ranked partner is a keeper, and every other vertex moves
    onto its best-ranked keeper partner, if it has one. So no vertex moves farther than
    MERGE_DISTANCE and no public vertex moves onto a private-only one.
    Returns (V,) int64 ``keeper``: the vertex each vertex becomes (itself if unmerged).
    """
    edges, base = _edges(faces)
    keys = edges.min(axis=1) * base + edges.max(axis=1)
    _, inverse, counts = np.unique(keys, return_inverse=True, return_counts=True)
    seam = np.unique(edges[counts[inverse] == 1])
    pairs = seam[cKDTree(vertices[seam]).query_pairs(MERGE_DISTANCE, output_type="ndarray")]
    pairs = pairs[~np.isin(pairs.min(axis=1) * base + pairs.max(axis=1), keys)]
    count = len(vertices)
    rank = np.empty(count, dtype=np.int64)
    rank[np.lexsort((np.arange(count), ~public_vertex))] = np.arange(count)
    return _merge_onto_keepers(pairs, rank)


def _merge_onto_keepers(pairs: np.ndarray, rank: np.ndarray) -> np.ndarray:
    """One non-transitive round of merging close vertex ``pairs`` (P, 2) int.

    rank : (V,) int, lower is better. A vertex with no better-ranked partner is a keeper;
    every other vertex moves onto its best-ranked keeper partner, if it has one, so no vertex
    moves farther than the pair distance and keepers stay where they are.
    Returns (V,) int64, the vertex each vertex becomes (itself if unmerged).
    """
    count = len(rank)
    better = np.where(rank[pairs[:, 0]] < rank[pairs[:, 1]], pairs[:, 0], pairs[:, 1])
    worse = pairs[:, 0] + pairs[:, 1] - better
    moved = np.zeros(count, dtype=bool)
    moved[worse] = True
    better, worse = better[~moved[better]], worse[~moved[better]]
    order = np.lexsort((rank[better], worse))
    first = order[np.r_[True, worse[order][1:] != worse[order][:-1]]] if len(order) else order
    keeper = np.arange(count)
    keeper[worse[first]] = better[first]
    return keeper


def weld(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Weld vertices closer than WELD_DISTANCE and drop the faces that collapse.

    vertices : (V, 3) float, metres; faces : (F, 3) int, a closed mesh (the union's output).
    manifold3d keeps distinct vertices 1e-13 to 1e-8 m apart where surfaces cross almost at a
    vertex; a loader that welds by position (trimesh, most CAD tools) merges them, and faces
    between them become edges or flaps, so the mesh it sees is open. Welding here first (by
    rounds of :func:`_merge_onto_keepers`, lower index kept, until no two vertices are that
    close, so each vertex moves at most once and less than WELD_DISTANCE) drops the faces with
    a repeated corner and the flaps this leaves (two faces on the same three corners, wound
    opposite ways: a body of zero volume). A weld that would join two sheets (the edges at the
    welded vertex then have four faces) is undone and those vertices stay apart; if no weld
    closes, the input is returned as it is. Every vertex kept is a vertex of the input, and the
    result is closed whenever the input is.
    Returns welded (V', 3) vertices, (F', 3) int64 faces, and (F,) bool ``kept`` over ``faces``.
    """
    pairs = cKDTree(vertices).query_pairs(WELD_DISTANCE, output_type="ndarray")
    frozen = np.zeros(len(vertices), dtype=bool)
    while len(pairs):
        pairs = pairs[~frozen[pairs].any(axis=1)]
        keeper = _weld_keepers(pairs, len(vertices))
        corners = keeper[faces]
        joined = np.bincount(keeper, minlength=len(vertices))[keeper] > 1
        kept = _surviving(corners, joined)
        if closed(corners[kept]):
            used, local = np.unique(corners[kept], return_inverse=True)
            return vertices[used], local.reshape(-1, 3).astype(np.int64), kept
        bad = np.zeros(len(vertices), dtype=bool)
        bad[_open_edges(corners[kept])] = True
        joined &= bad[keeper]
        if not np.any(joined & ~frozen):
            break
        frozen |= joined
    return vertices, np.asarray(faces, dtype=np.int64), np.ones(len(faces), dtype=bool)


def _weld_keepers(pairs: np.ndarray, count: int) -> np.ndarray:
    """(count,) int64 the vertex each vertex welds onto: rounds of :func:`_merge_onto_keepers`
    over the close ``pairs`` (P, 2) whose ends are both unmoved, until none is left."""
    rank = np.arange(count)
    keeper = np.arange(count)
    while len(pairs):
        keeper = _merge_onto_keepers(pairs, rank)[keeper]
        pairs = pairs[(keeper[pairs] == pairs).all(axis=1)]
    return keeper


def _surviving(corners: np.ndarray, welded: np.ndarray) -> np.ndarray:
    """(F,) bool over welded face ``corners`` (F, 3) int: not collapsed (three distinct
    corners) and not half of a flap (the same corners as one other face, wound the other way).

    welded : (V,) bool, the vertices in a weld of two or more; only a face at one of them can
    have become a flap.
    """
    kept = ((corners[:, 0] != corners[:, 1]) & (corners[:, 1] != corners[:, 2])
            & (corners[:, 2] != corners[:, 0]))
    near = np.flatnonzero(kept & welded[corners].any(axis=1))
    ordered = np.sort(corners[near], axis=1)
    _, group, size = np.unique(ordered, axis=0, return_inverse=True, return_counts=True)
    group = group.reshape(-1)
    pair = size[group] == 2
    turn = np.where(_even_rotation(corners[near], ordered), 1, -1)
    windings = np.bincount(group[pair], weights=turn[pair], minlength=len(size))
    kept[near[pair & (windings[group] == 0)]] = False
    return kept


def _open_edges(faces: np.ndarray) -> np.ndarray:
    """(k,) int vertices of the undirected edges of (F, 3) ``faces`` not on exactly two faces."""
    edges, base = _edges(faces)
    keys = edges.min(axis=1) * base + edges.max(axis=1)
    unique, counts = np.unique(keys, return_counts=True)
    bad = unique[counts != 2]
    return np.unique(np.concatenate([bad // base, bad % base]))


def _even_rotation(corners: np.ndarray, ordered: np.ndarray) -> np.ndarray:
    """(F,) bool: whether each row of ``corners`` (F, 3) is a rotation of ``ordered`` (sorted)."""
    start = np.argmax(corners == ordered[:, :1], axis=1)
    following = corners[np.arange(len(corners)), (start + 1) % 3]
    return following == ordered[:, 1]


def _solid(vertices: np.ndarray, faces: np.ndarray, face_source: np.ndarray,
           caps: np.ndarray) -> tuple[manifold3d.Manifold, int] | None:
    """The true solid (``faces`` then made-up ``caps``) as a tracked Manifold and its run id.

    face_source : (F,) int, true face index of each of ``faces``; caps : (G, 3) int over the
    same (V, 3) ``vertices``. None if manifold3d refuses it.
    """
    all_faces = np.concatenate([faces, caps])
    face_id = np.concatenate([face_source, len(face_source) + np.arange(len(caps))])
    solid, ids = tracked_solid(vertices, all_faces, [len(faces), len(caps)], face_id)
    return (solid, int(ids[0])) if solid.status() == manifold3d.Error.NoError else None


def _union(solid: tuple[manifold3d.Manifold, int], shells: list[Shell],
           note: str | None) -> MaskedMesh:
    """The union of the true ``solid`` (from :func:`_solid`) with the replacement ``shells``."""
    tools = [tracked_solid(v, f, [len(f)], np.arange(len(f)))[0] for v, f in shells]
    union = manifold3d.Manifold.batch_boolean([solid[0], *tools], manifold3d.OpType.Add)
    if union.status() != manifold3d.Error.NoError:
        raise RuntimeError(f"manifold3d union failed ({union.status()}): a bug in masking")
    out = tracked_mesh(union)
    vertices, faces, kept = weld(out.vertices, out.faces)
    public = out.run_id[kept] == solid[1]
    return MaskedMesh(
        vertices=vertices,
        faces=faces,
        roles=np.where(public, ROLE_PUBLIC, ROLE_MASK).astype(np.uint8),
        public_source=np.where(public, out.face_id[kept], -1),
        notes=() if note is None else (note,),
    )


def _concatenate(vertices: np.ndarray, faces: np.ndarray, private: np.ndarray,
                 shells: list[Shell]) -> MaskedMesh:
    """The public faces and the replacement shells side by side (step 4, not watertight)."""
    public = public_part(vertices, faces, private)
    parts_v, parts_f, offset = [public.vertices], [public.faces], len(public.vertices)
    for shell_vertices, shell_faces in shells:
        parts_v.append(shell_vertices)
        parts_f.append(shell_faces + offset)
        offset += len(shell_vertices)
    mask_faces = sum(len(f) for _, f in shells)
    return MaskedMesh(
        vertices=np.concatenate(parts_v),
        faces=np.concatenate(parts_f),
        roles=np.concatenate([public.roles, np.full(mask_faces, ROLE_MASK, dtype=np.uint8)]),
        public_source=np.concatenate([public.public_source, np.full(mask_faces, -1)]),
        notes=("manifold3d could not close the part even after merging seams and filling "
               "holes: the public faces and the replacement shells are sent side by side, not "
               "zippered, and the masked part is not watertight",),
    )


def zipper(vertices: np.ndarray, faces: np.ndarray, private: np.ndarray,
           components: list[np.ndarray], method: str) -> MaskedMesh:
    """Replace each private component by its solid and zipper it to the public surface.

    vertices : (V, 3) float, metres, part frame; faces : (F, 3) int, outward wound
    private : (F,) bool; components : list of (k,) int face indices (replacements module)
    method : ``bbox`` | ``hull``
    Tries the steps of the module docstring in order and returns the first that works.
    """
    corners = [np.unique(faces[component]) for component in components]
    no_caps = np.empty((0, 3), dtype=np.int64)
    solid = _solid(vertices, faces, np.arange(len(faces)), no_caps) if closed(faces) else None
    if solid is not None:
        return _union(solid, [replacement(vertices[c], method) for c in corners], None)
    public_vertex = np.zeros(len(vertices), dtype=bool)
    public_vertex[faces[~private]] = True
    keeper = merge_seams(vertices, faces, public_vertex)
    merges = int(np.count_nonzero(keeper != np.arange(len(vertices))))
    shells = [replacement(np.concatenate([vertices[c], vertices[keeper[c]]]), method)
              for c in corners]
    corners_after = keeper[faces]
    alive = ((corners_after[:, 0] != corners_after[:, 1])
             & (corners_after[:, 1] != corners_after[:, 2])
             & (corners_after[:, 2] != corners_after[:, 0]))
    used, merged_faces = np.unique(corners_after[alive], return_inverse=True)
    merged_faces = merged_faces.reshape(-1, 3)
    merged_vertices = vertices[used]
    source = np.flatnonzero(alive)
    refused = "manifold3d refused the mesh as it is (open or not edge-manifold): "
    merged = (f"{merges} boundary vertices closer than {MERGE_DISTANCE * 1e6:g} micrometres to "
              "a neighbour merged into it")
    if merges and closed(merged_faces):
        solid = _solid(merged_vertices, merged_faces, source, no_caps)
        if solid is not None:
            return _union(solid, shells, refused + merged + " before the union")
    capped_vertices, capped_faces = cap_boundary(merged_vertices, merged_faces)
    holes = len(capped_vertices) - len(merged_vertices)
    if holes and closed(capped_faces):
        solid = _solid(capped_vertices, merged_faces, source, capped_faces[len(merged_faces):])
        if solid is not None:
            return _union(solid, shells, refused + (merged + " and " if merges else "")
                          + f"{holes} hole(s) closed with made-up mask faces (fans to the hole "
                          "centroids) before the union")
    return _concatenate(vertices, faces, private, shells)
