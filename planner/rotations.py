"""Rotation matrices from axis and angle (Rodrigues' formula), for both sides of the planner.

The vectorised rotation of many vectors by many small rotations inside P_F stays in
:func:`planner.service.robustness._rotate` (float32 columns, exact at zero); this is the one
matrix form.
"""

from __future__ import annotations

import numpy as np


def axis_angle_matrix(axis, angle: float) -> np.ndarray:
    """(3, 3) float: the rotation by ``angle`` radians about the unit vector ``axis`` (3,),
    ``I + sin(angle) K + (1 - cos(angle)) K^2`` with ``K`` the cross-product matrix of axis."""
    k = np.asarray(axis, dtype=float)
    skew = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + np.sin(angle) * skew + (1.0 - np.cos(angle)) * (skew @ skew)


def rotation_matrix(rotation_vector) -> np.ndarray:
    """(3, 3) float: the rotation ``exp(skew(v))`` of a rotation vector ``v`` (3,), radians
    (its direction the axis, its length the angle; the identity below 1e-15 rad)."""
    v = np.asarray(rotation_vector, dtype=float)
    angle = float(np.linalg.norm(v))
    if angle < 1e-15:
        return np.eye(3)
    return axis_angle_matrix(v / angle, angle)
