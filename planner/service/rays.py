"""First-hit ray casting against one triangle mesh, through Embree (embreex).

:class:`RayScene` builds the Embree scene once per mesh and answers batched first-hit queries.
It calls embreex directly rather than through ``trimesh.ray.ray_pyembree``: trimesh's
``intersects_first`` re-normalises and converts every ray twice, which made it 2.4 times slower
than the bare Embree call on 2.5 M rays (0.88 s against 0.37 s).

Embree works in float32. The scene holds the mesh translated to its bounding-box centre and
scaled to a unit diagonal, so float32 coordinates keep about 1e-7 of the part's size; distances
are then recomputed in float64 metres by intersecting each ray with the plane of the triangle it
hit. Embree does not cull back faces: a ray that starts inside the mesh reports the face it
leaves through, and callers must test the normal's sign themselves.
"""

from __future__ import annotations

import numpy as np
import trimesh

from planner.errors import PpgpError

try:
    from embreex import rtcore_scene
    from embreex.mesh_construction import TriangleMesh
except ImportError:  # pragma: no cover - embreex is a dependency; this is the clear message
    rtcore_scene = None


def _check_embree() -> None:
    if rtcore_scene is None or not trimesh.ray.has_embree:
        raise PpgpError("ray casting needs Embree: install it with 'pip install embreex'")


class RayScene:
    """An Embree scene of one triangle mesh, for first-hit ray queries.

    vertices : (V, 3) float, metres
    faces : (F, 3) int, vertex indices; the winding gives the outward side

    Attributes
    ----------
    vertices : (V, 3) float64, metres (a copy)
    faces : (F, 3) int64 (a copy)
    normals : (F, 3) float64, unit outward face normals (from the winding; zero for a face of
        zero area)
    offsets : (F,) float64, metres: ``normals[f] . p`` for every point p of face f's plane
    table : (4, F + 1) float64, rows nx, ny, nz, offset per face; the extra last column is all
        zero, so gathering with Embree's miss index -1 reads a zero normal
    centre : (3,) float64 and scale : float, the Embree frame: ``(p - centre) * scale``

    A scene pickles as its two arrays and rebuilds Embree on unpickling, so it can be sent to
    worker processes.
    """

    def __init__(self, vertices: np.ndarray, faces: np.ndarray):
        _check_embree()
        vertices = np.array(vertices, dtype=np.float64)
        faces = np.array(faces, dtype=np.int64)
        if vertices.ndim != 2 or vertices.shape[1] != 3 or not np.isfinite(vertices).all():
            raise PpgpError(f"mesh vertices must be a finite (V, 3) array, got {vertices.shape}")
        if faces.ndim != 2 or faces.shape[1] != 3 or len(faces) == 0:
            raise PpgpError(f"mesh faces must be a non-empty (F, 3) array, got shape {faces.shape}")
        if faces.min() < 0 or faces.max() >= len(vertices):
            raise PpgpError(f"mesh faces index vertices outside 0..{len(vertices) - 1}")
        self.vertices = vertices
        self.faces = faces
        corners = vertices[faces]
        normals = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
        length = np.linalg.norm(normals, axis=1)
        self.normals = np.divide(normals, length[:, None], out=np.zeros_like(normals),
                                 where=length[:, None] > 0)
        self.offsets = np.einsum("ij,ij->i", self.normals, corners[:, 0])
        self.table = np.zeros((4, len(faces) + 1))
        self.table[:3, :-1] = self.normals.T
        self.table[3, :-1] = self.offsets
        low, high = vertices.min(axis=0), vertices.max(axis=0)
        self.centre = 0.5 * (low + high)
        self.scale = 1.0 / max(float(np.linalg.norm(high - low)), 1e-12)
        self._embree = rtcore_scene.EmbreeScene()
        TriangleMesh(scene=self._embree, vertices=self.to_embree(vertices),
                     indices=faces.astype(np.int32))

    def __reduce__(self):
        return RayScene, (self.vertices, self.faces)

    def to_embree(self, points: np.ndarray) -> np.ndarray:
        """(k, 3) metres -> (k, 3) float32 in the scene's Embree frame."""
        points = np.asarray(points, dtype=np.float64)
        return ((points - self.centre) * self.scale).astype(np.float32)

    def cast(self, origins: np.ndarray, directions: np.ndarray,
             max_distance: float | np.ndarray) -> np.ndarray:
        """The first face each ray hits within ``max_distance``; the raw, fast query.

        origins : (k, 3) float32, already in the Embree frame (:meth:`to_embree`)
        directions : (k, 3) float32, unit vectors (not re-normalised here)
        max_distance : float or (k,) float, metres; hits farther along the ray are misses
        returns face : (k,) int32, -1 for a miss
        """
        limit = np.ascontiguousarray(
            np.broadcast_to(np.asarray(max_distance, dtype=np.float64) * self.scale,
                            (len(origins),)), dtype=np.float32)
        return self._embree.run(origins, directions, dists=limit)

    def first_hits(self, origins: np.ndarray, directions: np.ndarray,
                   max_distance: float = np.inf) -> tuple[np.ndarray, np.ndarray]:
        """The first face each ray hits and the distance to it.

        origins : (k, 3) float, metres
        directions : (k, 3) float, unit vectors (not re-normalised here)
        max_distance : float, metres; hits farther along the ray are misses
        returns face : (k,) int32, -1 for a miss; distance : (k,) float64, metres along the ray,
            inf for a miss (nan for a ray lying in the plane of the face it grazes)
        """
        origins = np.asarray(origins, dtype=np.float64).reshape(-1, 3)
        directions = np.asarray(directions, dtype=np.float64).reshape(-1, 3)
        if origins.shape != directions.shape:
            raise PpgpError(f"ray origins {origins.shape} and directions {directions.shape} differ")
        face = self.cast(self.to_embree(origins), directions.astype(np.float32), max_distance)
        hit = face >= 0
        normal = self.normals[face[hit]]
        along = np.einsum("ij,ij->i", normal, directions[hit])
        gap = self.offsets[face[hit]] - np.einsum("ij,ij->i", normal, origins[hit])
        distance = np.full(len(face), np.inf)
        with np.errstate(divide="ignore", invalid="ignore"):
            distance[hit] = np.where(along != 0, gap / np.where(along != 0, along, 1.0), np.nan)
        return face, distance
