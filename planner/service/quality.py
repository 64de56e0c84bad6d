"""The Ferrari-Canny epsilon quality of a grasp (a deterministic comparator of P_F and P_S).

Epsilon (Ferrari and Canny 1992, their Q1, "L1": the sum of the contacts' normal forces is
at most 1) is the radius of the largest ball about the origin of wrench space inside the convex
hull of the contact wrenches: the smallest disturbance wrench, over all directions, that the
grasp can resist with unit total normal force. 0 when the hull does not contain the origin in
its interior (not in force closure). Dimensionless.

Contact model, per contact ``i`` at ``c_i`` (metres, part frame, origin at the centre of mass)
with outward surface normal ``o_i`` (the grasp records the faces' outward normals), inward unit
normal ``n_i = -o_i / |o_i|``, friction ``mu``:

* friction cone linearised by ``m`` edges (:data:`CONE_EDGES`, Dex-Net's 8), each a force of
  unit normal component, ``f_ij = n_i + mu (cos(2 pi j / m) t1_i + sin(2 pi j / m) t2_i)``,
  j = 0 .. m-1, where ``t1_i = unit(n_i x e)`` with ``e`` the coordinate axis least aligned
  with ``n_i`` (the first such axis) and ``t2_i = n_i x t1_i``;
* soft finger: the contact patch also resists a moment about the normal of at most
  ``gamma f_n`` (``gamma`` metres, the torsional friction: :func:`torsion`, for a uniformly
  pressed disc of radius ``r``, ``gamma = 2/3 mu r``), linearised by the two extreme wrenches
  of unit normal force and no tangential force, ``(n_i, c_i x n_i +- gamma n_i)``;
* wrench ``w = (f, tau / L)``, ``tau = c_i x f``, the torque divided by a characteristic
  length ``L`` (metres) so that force and torque share units (:func:`characteristic_length`:
  the largest distance from the centre of mass to a vertex of the mesh the planner sees).

Epsilon is then ``max(0, min_k -b_k)`` over the facets ``a_k . w + b_k <= 0`` (unit ``a_k``)
of scipy's ConvexHull (Qhull) of the ``2 (m + 2)`` wrenches in R^6: the distance from the
origin to the nearest facet plane when every ``b_k < 0``. A degenerate set (Qhull cannot
build a 6-D hull: e.g. ``mu = 0``, or coincident contacts) has epsilon 0.

Vectorised over grasps except for the hull: Qhull builds one hull per call, and scipy has no
batched hull, so :func:`ferrari_canny` loops over grasps for ConvexHull alone (20 points in 6-D,
about 2 ms per grasp); the wrenches are built for all grasps at once.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import ConvexHull, QhullError

from planner.errors import PpgpError

CONE_EDGES = 8
"""Edges of the linearised friction cone (Dex-Net's ``num_cone_faces``)."""

PATCH_RADIUS = 0.005
"""Radius of the soft finger's contact disc (m), Dex-Net's ``finger_radius``."""


def torsion(mu, patch_radius: float = PATCH_RADIUS):
    """The soft finger's torsional friction ``gamma = 2/3 mu r`` (m): the largest moment about
    the normal per unit normal force of a disc of radius ``r`` (m) under uniform pressure
    (Coulomb friction ``mu``: the moment is the integral of ``mu p rho`` over the disc)."""
    return 2.0 / 3.0 * np.asarray(mu, dtype=np.float64) * patch_radius


def characteristic_length(vertices: np.ndarray) -> float:
    """L (m): the largest distance from the part-frame origin (the centre of mass) to a vertex
    of ``vertices`` (V, 3) metres; the torques of :func:`ferrari_canny` are divided by it."""
    v = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
    if not len(v):
        raise PpgpError("the mesh has no vertices: no characteristic length")
    return float(np.sqrt((v * v).sum(axis=1).max()))


def contact_wrenches(contacts: np.ndarray, normals: np.ndarray, mu, length: float,
                     gamma=None, cone_edges: int = CONE_EDGES) -> np.ndarray:
    """The wrenches of the module docstring: (n, k * (cone_edges + 2), 6), per grasp the
    contacts' cone edges then their two torsion wrenches, each ``(f, tau / L)``.

    contacts : (n, k, 3) m, part frame (origin at the centre of mass); normals : (n, k, 3)
    outward surface normals (any length > 0); mu : float or (n,) friction; length : L > 0 (m);
    gamma : float or (n,) torsional friction (m), default :func:`torsion` of mu;
    cone_edges : m >= 3.
    """
    c = np.asarray(contacts, dtype=np.float64)
    o = np.asarray(normals, dtype=np.float64)
    if c.ndim != 3 or c.shape[2] != 3 or o.shape != c.shape:
        raise PpgpError(f"contacts {c.shape} and normals {o.shape} must both be (n, k, 3)")
    if not (np.isfinite(c).all() and np.isfinite(o).all()):
        raise PpgpError("contacts and normals must be finite")
    if not (isinstance(cone_edges, (int, np.integer)) and cone_edges >= 3):
        raise PpgpError(f"cone_edges must be an integer >= 3, got {cone_edges!r}")
    if not (np.isfinite(length) and length > 0):
        raise PpgpError(f"the characteristic length must be > 0 m, got {length!r}")
    mu = np.asarray(mu, dtype=np.float64).reshape(-1)[:, None, None]  # (1 or n, 1, 1)
    gamma = torsion(mu) if gamma is None else np.asarray(gamma, np.float64).reshape(-1)[:, None,
                                                                                        None]
    n = -o / np.linalg.norm(o, axis=2, keepdims=True)
    axis = np.argmin(np.abs(n), axis=2)  # the first least aligned coordinate axis
    t1 = np.cross(n, np.eye(3)[axis])
    t1 /= np.linalg.norm(t1, axis=2, keepdims=True)
    t2 = np.cross(n, t1)
    angle = 2.0 * np.pi * np.arange(cone_edges) / cone_edges
    # (n, k, m, 3) edge forces; cos/sin of the angles broadcast over the last axis
    f = (n[:, :, None] + mu[..., None] * (np.cos(angle)[None, None, :, None] * t1[:, :, None]
                                          + np.sin(angle)[None, None, :, None] * t2[:, :, None]))
    edges = np.concatenate([f, np.cross(c[:, :, None], f) / length], axis=3)
    twist = gamma[..., None] * n[:, :, None] * np.array([1.0, -1.0])[None, None, :, None]
    spins = np.concatenate([np.repeat(n[:, :, None], 2, axis=2),
                            (np.cross(c, n)[:, :, None] + twist) / length], axis=3)
    grasps = len(c)
    return np.concatenate([edges.reshape(grasps, -1, 6), spins.reshape(grasps, -1, 6)], axis=1)


def epsilon_of_wrenches(wrenches: np.ndarray) -> np.ndarray:
    """(n,) epsilon of each grasp's wrench set (n, p, 6): the distance from the origin to the
    boundary of the points' convex hull, 0 where the origin is not strictly inside or the hull
    is degenerate (module docstring). Loops over grasps for Qhull alone."""
    w = np.asarray(wrenches, dtype=np.float64)
    out = np.zeros(len(w))
    for i, points in enumerate(w):
        try:
            offsets = ConvexHull(points).equations[:, -1]
        except (QhullError, ValueError):
            continue  # flat or too few points: no interior, epsilon 0
        out[i] = max(0.0, float(-offsets.max()))
    return out


def ferrari_canny(contacts: np.ndarray, normals: np.ndarray, mu, length: float, gamma=None,
                  cone_edges: int = CONE_EDGES) -> np.ndarray:
    """(n,) the Ferrari-Canny epsilon (dimensionless, >= 0) of n grasps with soft-finger
    contacts and linearised cones (module docstring; arguments of :func:`contact_wrenches`:
    contacts and outward normals (n, k, 3), the planned grasps' ``contacts`` and ``normals``).
    A grasp with a NaN contact (a jaw that missed) has epsilon 0."""
    c = np.asarray(contacts, dtype=np.float64)
    o = np.asarray(normals, dtype=np.float64)
    known = np.isfinite(c).all(axis=(1, 2)) & np.isfinite(o).all(axis=(1, 2))
    mu = np.broadcast_to(np.asarray(mu, dtype=np.float64).reshape(-1), (len(c),))
    gamma = torsion(mu) if gamma is None else np.broadcast_to(
        np.asarray(gamma, dtype=np.float64).reshape(-1), (len(c),))
    out = np.zeros(len(c))
    if known.any():
        out[known] = epsilon_of_wrenches(contact_wrenches(
            c[known], o[known], mu[known], length, gamma[known], cone_edges))
    return out
