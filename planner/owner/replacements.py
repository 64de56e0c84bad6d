"""Private components and the solids that replace them (masking by box or hull).

The private zone splits into connected components by shared edges (two private triangles that
share only a vertex belong to different components). Each component is replaced by one closed,
outward-wound solid built from the component's vertices ``P``:

- ``bbox``: the box of ``P`` aligned with the part frame, ``[min P - MARGIN, max P + MARGIN]``;
- ``hull``: the convex hull of ``P`` (+) the cube ``[-MARGIN, MARGIN]^3`` (a Minkowski sum: the
  hull of every point of ``P`` moved to the 8 corners of that cube).

Both are the Minkowski sum of the plain box or hull with the same cube, so every point within
``MARGIN`` of the component lies strictly inside its replacement, a flat component (one planar
triangle, coplanar faces) still gets a solid slab ``2 * MARGIN`` thick, and a component's hull
solid lies inside its box solid. Without the margin, private triangles lying on the boundary of
their own replacement survive a union (17 of the 30 shared parts leaked).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse
from scipy.sparse.csgraph import connected_components
from scipy.spatial import ConvexHull, QhullError

MARGIN = 1e-5  # metres: how far each replacement reaches beyond its component's vertices
_CUBE = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=np.float64)
_BOX_FACES = np.array([  # outward triangles over the corners of _CUBE (index = 4 x + 2 y + z)
    [0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
    [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3],
], dtype=np.int64)


def graph_components(edges: np.ndarray, count: int) -> np.ndarray:
    """(count,) int component label of each node of the undirected graph ``edges`` (E, 2) int.

    Labels follow the lowest node of each component (node 0 is in component 0).
    """
    graph = scipy.sparse.coo_matrix(
        (np.ones(len(edges), dtype=np.int8), (edges[:, 0], edges[:, 1])), shape=(count, count)
    )
    return connected_components(graph, directed=False)[1]


def private_components(face_adjacency: np.ndarray, private: np.ndarray) -> list[np.ndarray]:
    """The private faces grouped into components connected by shared edges.

    face_adjacency : (E, 2) int, pairs of faces that share an edge (trimesh's face_adjacency)
    private : (F,) bool
    Returns a list of (k,) int64 sorted face indices, ordered by their first face.
    """
    faces = np.flatnonzero(private)
    position = np.full(len(private), -1, dtype=np.int64)
    position[faces] = np.arange(len(faces))
    pairs = position[face_adjacency]
    label = graph_components(pairs[(pairs >= 0).all(axis=1)], len(faces))
    order = np.argsort(label, kind="stable")
    return np.split(faces[order], np.cumsum(np.bincount(label))[:-1])


def _grown_hull_points(points: np.ndarray) -> np.ndarray:
    """(m, 3) points whose convex hull is hull(points) (+) [-MARGIN, MARGIN]^3.

    A vertex p + c of that Minkowski sum needs the normal cone of hull vertex p to reach into
    the octant of cube corner c; a corner is skipped only when, on some axis, every facet
    normal at p points away from it (so the cone cannot reach it). On a smooth patch that keeps
    about one corner in eight. A flat component has no 3-D hull: all its points go to all
    corners.
    """
    try:
        hull = ConvexHull(points)
    except QhullError:
        return (points[:, None, :] + MARGIN * _CUBE[None, :, :]).reshape(-1, 3)
    normals = hull.equations[:, :3]
    upper = np.full(points.shape, -np.inf)
    lower = np.full(points.shape, np.inf)
    for corner in range(3):
        np.maximum.at(upper, hull.simplices[:, corner], normals)
        np.minimum.at(lower, hull.simplices[:, corner], normals)
    vertices = hull.vertices
    reach = np.where(_CUBE[None, :, :] > 0, upper[vertices, None, :] >= 0,
                     lower[vertices, None, :] <= 0).all(axis=2)
    vertex, corner = np.nonzero(reach)
    return points[vertices[vertex]] + MARGIN * _CUBE[corner]


def replacement(points: np.ndarray, method: str) -> tuple[np.ndarray, np.ndarray]:
    """The closed, outward-wound solid that replaces one component (see module docstring).

    points : (n, 3) float, the component's vertices, metres, part frame
    method : ``bbox`` | ``hull``
    Returns vertices (m, 3) float64 and faces (k, 3) int64.
    """
    if method == "bbox":
        lower = points.min(axis=0) - MARGIN
        upper = points.max(axis=0) + MARGIN
        return np.where(_CUBE > 0, upper, lower), _BOX_FACES.copy()
    hull = ConvexHull(_grown_hull_points(points))
    faces = hull.simplices.astype(np.int64)
    corners = hull.points[faces]
    normal = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    inward = np.einsum("ij,ij->i", normal, hull.equations[:, :3]) < 0
    faces[inward] = faces[inward][:, ::-1]
    used, faces = np.unique(faces, return_inverse=True)
    return hull.points[used], faces.reshape(-1, 3)
