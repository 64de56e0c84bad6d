"""The Ferrari-Canny epsilon (planner.service.quality) on a real cube, against a hand
computation."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from planner.service.quality import (
    characteristic_length,
    contact_wrenches,
    ferrari_canny,
    torsion,
)
from planner.service.rays import RayScene
from planner.service.robustness import close_jaws, force_closure

HALF = 0.025  # the cube's half side a (m)
MU = 0.5
OPENING = 0.085


def _cube_grasp(axis):
    """Contacts and outward normals (1, 2, 3) of the jaws closed on a 50 mm cube (centre of
    mass at the origin) from its centre along ``axis``, and the cube's vertices."""
    mesh = trimesh.creation.box((2 * HALF,) * 3)
    scene = RayScene(mesh.vertices, mesh.faces)
    closing = close_jaws(scene, np.zeros((1, 3)), np.asarray([axis], float), OPENING)
    return closing.contacts, closing.normals, mesh.vertices


def _hand_epsilon(mu: float, k: float, g: float) -> float:
    """Epsilon of the cube face pair with 4 cone edges (derivation in the test below)."""
    return 1.0 / np.sqrt(max(1 + 2 / mu**2 + 2 / k**2, 2 * max(1 / mu**2, 1 / k**2) + 1 / g**2))


@pytest.mark.parametrize("gamma", [None, 0.02])
def test_epsilon_of_a_cube_face_pair_is_the_hand_computation(gamma):
    """Two contacts at the centres of opposite faces x = -a and x = +a of a cube of half side
    a, centre of mass at the origin; inward normals n1 = +x, n2 = -x; friction mu; 4 cone
    edges, which the code's tangent basis puts at +-y, +-z for either normal; torques over L
    (the cube's largest vertex radius, a sqrt 3); k = mu a / L, g = gamma / L. In the
    coordinates (fx, fy, fz, tx, ty, tz) the 12 wrenches are

        contact 1 edges (1, +-mu, 0, 0, 0, -+k), (1, 0, +-mu, 0, +-k, 0)
        contact 2 edges (-1, +-mu, 0, 0, 0, +-k), (-1, 0, +-mu, 0, -+k, 0)
        torsion (1, 0, 0, +-g, 0, 0), (-1, 0, 0, +-g, 0, 0).

    Epsilon is 1 / max |d| over the polar polytope {d : d . w <= 1 for every wrench w}. With
    u = mu d2 - k d6, v = mu d2 + k d6 (and s, r alike for d3, d5) the constraints are
    |u|, |s| <= 1 - d1, |v|, |r| <= 1 + d1, g |d4| <= 1 - |d1|, and |d|^2 = d1^2 + d4^2 +
    (u+v)^2 / 4mu^2 + (v-u)^2 / 4k^2 + (the same in s, r). For fixed d1 the maximum is at
    the box's corners: each pair gives max(1/mu^2 + d1^2/k^2, d1^2/mu^2 + 1/k^2). The result,
    F(d1) = d1^2 + 2 max(...) + (1 - |d1|)^2 / g^2, is convex on [0, 1] and even, so its
    maximum over [-1, 1] is at d1 = 0 or 1:

        F(0) = 2 max(1/mu^2, 1/k^2) + 1/g^2,   F(1) = 1 + 2/mu^2 + 2/k^2,
        epsilon = 1 / sqrt(max(F(0), F(1))).

    The default torsion (2/3 mu 5 mm) makes F(0) the larger (the grasp is weakest in twisting
    about its axis); gamma = 20 mm makes F(1) the larger.
    """
    contacts, normals, vertices = _cube_grasp([1.0, 0.0, 0.0])
    np.testing.assert_allclose(contacts[0], [[-HALF, 0, 0], [HALF, 0, 0]], atol=1e-9)
    length = characteristic_length(vertices)
    assert length == pytest.approx(HALF * np.sqrt(3))
    g = (torsion(MU) if gamma is None else gamma) / length
    expected = _hand_epsilon(MU, MU * HALF / length, g)
    f0 = 2 * max(1 / MU**2, 1 / (MU * HALF / length)**2) + 1 / g**2
    assert (f0 > 1 + 2 / MU**2 + 2 / (MU * HALF / length)**2) == (gamma is None)
    epsilon = ferrari_canny(contacts, normals, MU, length, gamma=gamma, cone_edges=4)
    assert epsilon[0] == pytest.approx(expected, rel=1e-9)
    # the default 8 edges contain the 4 (every other edge): a larger hull, epsilon no smaller
    assert ferrari_canny(contacts, normals, MU, length, gamma=gamma)[0] >= expected


def test_the_wrenches_are_the_hand_listed_ones():
    contacts, normals, vertices = _cube_grasp([1.0, 0.0, 0.0])
    length = characteristic_length(vertices)
    w = contact_wrenches(contacts, normals, MU, length, gamma=0.01, cone_edges=4)[0]
    k, g = MU * HALF / length, 0.01 / length
    expected = [(1, 0, MU, 0, k, 0), (1, -MU, 0, 0, 0, k), (1, 0, -MU, 0, -k, 0),
                (1, MU, 0, 0, 0, -k),
                (-1, 0, MU, 0, -k, 0), (-1, MU, 0, 0, 0, k), (-1, 0, -MU, 0, k, 0),
                (-1, -MU, 0, 0, 0, -k),
                (1, 0, 0, g, 0, 0), (1, 0, 0, -g, 0, 0), (-1, 0, 0, -g, 0, 0),
                (-1, 0, 0, g, 0, 0)]
    assert {tuple(np.round(r, 12)) for r in w} == {tuple(np.round(r, 12)) for r in expected}


def test_epsilon_is_zero_out_of_force_closure_and_positive_inside():
    """Jaws closed on the cube along an axis tilted in the xy plane: contacts on the x faces,
    normals +-x, the line between them the axis. Tilted 40 degrees (beyond atan 0.5 = 26.6)
    the grasp is not in force closure and epsilon is 0; 15 degrees, both hold."""
    for degrees, closed in ((40.0, False), (15.0, True)):
        t = np.radians(degrees)
        contacts, normals, vertices = _cube_grasp([np.cos(t), np.sin(t), 0.0])
        fc = force_closure(contacts[:, 0], contacts[:, 1], normals[:, 0], normals[:, 1], MU)
        epsilon = ferrari_canny(contacts, normals, MU, characteristic_length(vertices))
        assert fc[0] == closed
        assert (epsilon[0] > 0) == closed


def test_degenerate_grasps_have_epsilon_zero():
    contacts, normals, vertices = _cube_grasp([1.0, 0.0, 0.0])
    length = characteristic_length(vertices)
    assert ferrari_canny(contacts, normals, 0.0, length)[0] == 0.0  # no friction: a flat set
    missed = contacts.copy()
    missed[0, 1] = np.nan  # a jaw that missed
    np.testing.assert_array_equal(
        ferrari_canny(np.concatenate([contacts, missed]), np.concatenate([normals, normals]),
                      MU, length) > 0, [True, False])
