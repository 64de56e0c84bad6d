"""Robustness P_F (force closure) and P_S (force closure and a free approach) under noise.

The Monte-Carlo estimate of Dex-Net's RobustPointGraspMetrics3D (paper Section III-A), vectorised
over grasps and samples. A grasp is a centre ``x`` (3,) and a unit axis ``u`` (3,) from contact 1
to contact 2, in the part frame (metres; origin at the centre of mass). The mesh stays fixed.

Noise model, per sample, exactly as implemented (ten standard normals ``z`` per sample):

* object pose: rotation ``R_o = exp(skew(xi_o))``, ``xi_o = sigma_object_rotation * z[0:3]``
  (about the part-frame origin, the centre of mass), translation ``t_o ~ N(0, s_ot^2 I)``;
* gripper pose: rotation ``R_g = exp(skew(xi_g))``, ``xi_g = sigma_gripper_rotation * z[3:6]``
  (about the grasp centre), translation ``t_g ~ N(0, s_gt^2 I)``;
* the grasp seen from the fixed mesh is the inverse object transform of the perturbed gripper:
  ``x' = R_o^T (x + t_g - t_o)`` and ``u' = R_o^T R_g u``. Since ``t_g - t_o`` is isotropic
  Gaussian and independent of ``R_o``, ``R_o^T (t_g - t_o)`` has the same law as one draw
  ``t = sqrt(s_ot^2 + s_gt^2) * z[6:9]``, so ``x' = R_o^T x + t`` exactly in distribution;
* friction: ``mu' = max(mu + sigma_mu * z[9], 0)``.

The jaws then close along ``u'`` from the maximum opening ``w``: jaw 1 starts at ``x' - (w/2) u'``
moving along ``+u'``, jaw 2 at ``x' + (w/2) u'`` moving along ``-u'``, each at most ``w`` far;
each jaw's first hit is its contact. A sample succeeds iff both jaws hit, both hit faces are
public (``planner.roles.ROLE_PUBLIC``; a contact on a mask face fails), both are front faces
(``n1 . u' < 0`` and ``n2 . u' > 0`` for outward normals: a jaw that starts inside the part
hits a face from behind), contact 1 does not lie beyond contact 2 along ``u'``, and the
two-contact soft-finger force closure holds: each inward normal within ``atan(mu')`` of the line
between the contacts, which is ``u'`` itself.

P_F is successes / N. It is not the Beta posterior mean (1 + S) / (2 + N) the paper's code
reported, which never reaches 0 or 1.

Precision: the noise and the noisy centres and axes are float32, Embree's own precision (about
1e-8 m on a 0.1 m part, against 5 mm of noise; float64 made the rotation maths three times
slower). Face normals and the sign, order and cone tests are float64.

Collision-aware robustness P_S (:func:`probability_success`)
------------------------------------------------------------
For a part resting in a stable pose, per sample, with ten float64 standard normals ``z`` per
sample in this order (the model of the physics check's execution noise,
:mod:`sim.perturbation`):

* object, in the table plane only (a tilt would push a resting part into the table):
  ``psi = sigma_object_rotation * z[0]`` about the table normal ``n`` through the centre of
  mass, and ``t_o = sigma_object_translation * (z[7] e_x + z[8] e_y)`` with ``e_x, e_y`` the
  table's x and y axes, all in the part frame (rows of ``T_table_part``);
* gripper, as in P_F: the whole frame ``R`` turned by ``exp(skew(sigma_gripper_rotation *
  z[1:4]))`` about the frame origin (the grasp centre, or for a grasp slid along the pads the
  point ``slide`` behind it, as the simulator turns ``T_part_gripper``), the origin moved by
  ``sigma_gripper_translation * z[4:7]``;
* friction: ``mu' = max(mu + sigma_mu * z[9], 0)``.

The robot holds the gripper where the plan put it while the part sits moved, so in the moved
part's frame the gripper is ``R' = Rz(-psi) exp(skew(xi_g)) R`` at ``o' = Rz(-psi) (o + t_g -
t_o)`` (``Rz`` about ``n``, ``o`` the nominal frame origin); the table plane is the same plane
in that frame (the object noise keeps heights). The jaws close on the gripper's contact line,
``slide`` ahead of the origin: ``c' = o' + slide R' e_z`` (``c' = o'`` for an unslid grasp).
A sample succeeds when the jaws close along ``u' = R' e_y`` from ``c'`` in
force closure on public surface (the P_F test above, at ``mu'``) AND the gripper at ``(R',
c')``, at the nominal jaw opening, passes :meth:`CollisionChecker.check
<planner.service.collision.CollisionChecker.check>` for the pose: approach from above, swept
boxes above the table and, grown by the clearance margin, free of the masked mesh. The
collision test runs only on the samples in force closure. :func:`probability_success` returns
both fractions of the same samples, so ``p_s <= p_f`` for every grasp by construction; with
every sigma 0 each sample is the nominal grasp exactly, so P_S is 1 or 0, the nominal check.
Given a characteristic length, :func:`probability_success` also returns the robust epsilon
E_S of the same samples: the mean over the samples of the Ferrari-Canny epsilon
(:mod:`planner.service.quality`) at each successful sample's own contacts, normals and
friction ``mu'``, with 0 for a sample that fails (Dex-Net 2.0's robust Ferrari-Canny, with
P_S's approach test); with every sigma 0 it is the nominal grasp's epsilon, or 0.
This P_F (in-plane object noise) differs from :func:`probability_force_closure` (the paper's
isotropic object noise, independent of the pose); a plan records which one it used
(``parameters.robustness.object_noise``).

Determinism: the standard normals are drawn from ``rng`` as float32 in grasp order, an array
(grasps, 10, samples) per batch in one ``standard_normal`` call; numpy's generator fills
consecutive calls from one stream, so grasp i always gets the same numbers whatever ``batch``
is. To run chunks of grasps in parallel, cut the grasps into chunks of a fixed size (not a size
derived from the worker count) and give chunk k its own generator, e.g.
``np.random.default_rng(np.random.SeedSequence(seed).spawn(n_chunks)[k])``; the results then do
not depend on the number of workers either.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from planner.errors import PpgpError
from planner.roles import ROLE_PUBLIC
from planner.service.params import BATCH_COLUMNS, RobustnessParams
from planner.service.quality import ferrari_canny
from planner.service.rays import RayScene

NOISE_PER_SAMPLE = 10  # xi_o (3), xi_g (3), combined translation (3), friction (1)
"""Standard normals per sample, for P_F and for P_S (whose order the module docstring gives)."""

PS_BATCH_COLUMNS = 1 << 15
"""Most noisy samples (grasps x samples) per vectorised step of P_S (its gripper frames and
collision boxes take about 1 kB per sample)."""

def _is_integer(value) -> bool:
    return isinstance(value, (int, np.integer)) and not isinstance(value, bool)


@dataclass(frozen=True)
class Closing:
    """The jaws closed on each grasp without noise.

    faces : (n, 2) int, the face each jaw hits first (-1 for a miss)
    contacts : (n, 2, 3) float, metres, part frame (nan where the jaw missed, or grazed its
        face edge-on)
    normals : (n, 2, 3) float, unit outward normals of the hit faces (nan where the jaw missed)
    """

    faces: np.ndarray
    contacts: np.ndarray
    normals: np.ndarray


def force_closure(c1: np.ndarray, c2: np.ndarray, n1: np.ndarray, n2: np.ndarray,
                  mu) -> np.ndarray:
    """Two-contact soft-finger force closure (the antipodal condition).

    c1, c2 : (k, 3) float, contact points; n1, n2 : (k, 3) float, outward surface normals (any
    length); mu : float or (k,) float, friction coefficients >= 0.
    returns (k,) bool: each inward normal lies within atan(mu) of the line to the other contact.
    Coincident contacts (no line) are not in force closure.
    """
    c1, c2, n1, n2 = (np.asarray(a, dtype=np.float64).reshape(-1, 3) for a in (c1, c2, n1, n2))
    line = c2 - c1
    length = np.linalg.norm(line, axis=1)
    cos_cone = 1.0 / np.sqrt(1.0 + np.square(np.asarray(mu, dtype=np.float64)))
    in1 = -np.einsum("ij,ij->i", n1, line) >= cos_cone * length * np.linalg.norm(n1, axis=1)
    in2 = np.einsum("ij,ij->i", n2, line) >= cos_cone * length * np.linalg.norm(n2, axis=1)
    return in1 & in2 & (length > 0)


def _check_grasps(centers, axes, max_opening) -> tuple[np.ndarray, np.ndarray]:
    """Validated float64 copies: centres (n, 3) and unit axes (n, 3)."""
    centers = np.asarray(centers, dtype=np.float64).reshape(-1, 3)
    axes = np.asarray(axes, dtype=np.float64).reshape(-1, 3)
    if centers.shape != axes.shape:
        raise PpgpError(f"grasp centres {centers.shape} and axes {axes.shape} differ in shape")
    if not (np.isfinite(centers).all() and np.isfinite(axes).all()):
        raise PpgpError("grasp centres and axes must be finite")
    length = np.linalg.norm(axes, axis=1)
    if (length < 1e-9).any():
        raise PpgpError("grasp axes must be non-zero vectors")
    if not (math.isfinite(max_opening) and max_opening > 0):
        raise PpgpError(f"gripper max opening must be a finite length > 0 m, got {max_opening!r}")
    return centers, axes / length[:, None]


def _rotate(w: np.ndarray, vectors: tuple[np.ndarray, ...]) -> tuple[np.ndarray, ...]:
    """Rotate each (3, m) array in ``vectors`` by the rotations exp(skew(w)), w (3, m) radians.

    Rodrigues in closed form, R v = cos(t) v + sin(t)/t (w x v) + (1 - cos(t))/t^2 (w . v) w
    with t = |w|, through the half angle h = t/2 (sin(t)/t = sinc(h) cos(h) and
    (1 - cos(t))/t^2 = sinc(h)^2 / 2), so that w = 0 gives exactly R = I.
    """
    theta2 = w[0] * w[0] + w[1] * w[1] + w[2] * w[2]
    half = np.maximum(0.5 * np.sqrt(theta2), 1e-30)  # sin(1e-30) / 1e-30 == 1 exactly
    sinc_half = np.sin(half) / half
    a = sinc_half * np.cos(half)          # sin(t) / t
    b = 0.5 * sinc_half * sinc_half       # (1 - cos(t)) / t^2
    c = 1.0 - theta2 * b                  # cos(t)
    rotated = []
    for v in vectors:
        k = b * (w[0] * v[0] + w[1] * v[1] + w[2] * v[2])
        r = np.empty_like(v)
        r[0] = c * v[0] + a * (w[1] * v[2] - w[2] * v[1]) + k * w[0]
        r[1] = c * v[1] + a * (w[2] * v[0] - w[0] * v[2]) + k * w[1]
        r[2] = c * v[2] + a * (w[0] * v[1] - w[1] * v[0]) + k * w[2]
        rotated.append(r)
    return tuple(rotated)


def _jaw(scene: RayScene, x: np.ndarray, u: np.ndarray, side: float, max_opening: float):
    """Close one jaw per column: it starts at ``x + side (w/2) u`` and moves along ``-side u``.

    x, u : (3, m) float32 or float64, centres (metres) and unit axes in the part frame
    side : -1.0 for jaw 1, +1.0 for jaw 2; max_opening : float, w, metres (the jaw's travel)
    returns f : (m,) int32, the face hit first (-1 for a miss); n : (3, m) its outward normal
    (zero for a miss); a : (m,) ``n . u``; q : (m,) metres, ``offset - n . x``, so that the
    contact is ``x + (q / a) u``.
    """
    centre = scene.centre.astype(x.dtype)[:, None]  # keeps float32 columns float32
    start = (x + side * 0.5 * max_opening * u - centre) * scene.scale
    origins = np.ascontiguousarray(start.T, dtype=np.float32)
    directions = np.ascontiguousarray((-side * u).T, dtype=np.float32)
    f = scene.cast(origins, directions, max_opening)
    t = scene.table[:, f]  # index -1 reads the all-zero miss column
    a = t[0] * u[0] + t[1] * u[1] + t[2] * u[2]
    q = t[3] - (t[0] * x[0] + t[1] * x[1] + t[2] * x[2])
    return f, t[:3], a, q


def _successes(scene: RayScene, public: np.ndarray, x: np.ndarray, u: np.ndarray,
               mu: np.ndarray, max_opening: float) -> np.ndarray:
    """(m,) bool: the sample test of the module docstring for columns of x, u (3, m), mu (m,).

    public : (F + 1,) bool, face is public, last entry False (the miss index -1). Jaw 1 is cast
    first and jaw 2 only where jaw 1 passed (about 40 % fewer jaw-2 rays). Without a division:
    contact order q1 / a1 <= q2 / a2 is q1 a2 - q2 a1 >= 0 when a1 < 0 < a2, and the cone
    |a| >= cos(atan(mu)) = 1 / sqrt(1 + mu^2) is a^2 (1 + mu^2) >= 1.
    """
    cone = 1.0 + mu * mu
    f1, _, a1, q1 = _jaw(scene, x, u, -1.0, max_opening)
    alive = np.flatnonzero(public[f1] & (a1 < 0) & (a1 * a1 * cone >= 1.0))
    f2, _, a2, q2 = _jaw(scene, x[:, alive], u[:, alive], 1.0, max_opening)
    success = np.zeros(x.shape[1], dtype=bool)
    success[alive] = (public[f2] & (a2 > 0) & (q1[alive] * a2 - q2 * a1[alive] >= 0)
                      & (a2 * a2 * cone[alive] >= 1.0))
    return success


def _public(scene: RayScene, roles) -> np.ndarray:
    roles = np.asarray(roles).reshape(-1)
    if len(roles) != len(scene.faces):
        raise PpgpError(f"{len(roles)} face roles for a mesh of {len(scene.faces)} faces")
    return np.append(roles == ROLE_PUBLIC, False)


def close_jaws(scene: RayScene, centers: np.ndarray, axes: np.ndarray,
               max_opening: float) -> Closing:
    """The nominal (noise-free) contacts and normals of each grasp.

    centers : (n, 3) float, metres; axes : (n, 3) float, unit (contact 1 to contact 2);
    max_opening : float, metres. Jaws close as in the module docstring, without noise.
    """
    centers, axes = _check_grasps(centers, axes, max_opening)
    x, u = centers.T, axes.T
    f1, n1, a1, q1 = _jaw(scene, x, u, -1.0, max_opening)
    f2, n2, a2, q2 = _jaw(scene, x, u, 1.0, max_opening)
    faces = np.stack([f1, f2], axis=1).astype(np.int64)
    with np.errstate(divide="ignore", invalid="ignore"):
        contacts = np.stack([(x + q1 / a1 * u).T, (x + q2 / a2 * u).T], axis=1)
    normals = np.stack([n1.T, n2.T], axis=1)
    contacts[faces < 0] = np.nan
    normals[faces < 0] = np.nan
    return Closing(faces=faces, contacts=contacts, normals=normals)


def probability_force_closure(scene: RayScene, roles: np.ndarray, centers: np.ndarray,
                              axes: np.ndarray, max_opening: float, params: RobustnessParams,
                              rng: np.random.Generator, batch: int = 1000,
                              only: np.ndarray | None = None) -> np.ndarray:
    """P_F of each grasp: the fraction of ``params.samples`` noisy closings in force closure.

    scene : RayScene of the masked mesh; roles : (F,) uint8 face roles (``planner.roles``)
    centers : (n, 3) float, metres; axes : (n, 3) float, unit (contact 1 to contact 2)
    max_opening : float, metres, the gripper's maximum jaw opening
    params : RobustnessParams; rng : numpy Generator, advanced by 10 * samples * n float32
        standard normals
    batch : int >= 1, grasps per vectorised step (500-2,000 is fastest; results do not
        depend on it, see the module docstring), lowered so that a step holds at most
        :data:`BATCH_COLUMNS` noisy closings
    only : optional (n,) bool, evaluate only these grasps (the others get NaN); the noise of
        every grasp is still drawn, so a grasp's P_F does not depend on which others are
        evaluated (the planner skips grasps that already failed the cheaper collision tests)
    returns (n,) float64 in [0, 1]: successes / samples (not the Beta posterior mean)
    """
    centers, axes = _check_grasps(centers, axes, max_opening)
    if not _is_integer(batch) or batch < 1:
        raise PpgpError(f"robustness batch must be an integer >= 1, got {batch!r}")
    public = _public(scene, roles)
    s = params.samples
    batch = max(1, min(batch, BATCH_COLUMNS // s))
    # Python floats, so that float32 arrays stay float32.
    sigma_t = math.hypot(params.sigma_object_translation, params.sigma_gripper_translation)
    sigma_o, sigma_g = float(params.sigma_object_rotation), float(params.sigma_gripper_rotation)
    mu0, sigma_mu = float(params.mu), float(params.sigma_mu)
    centers32, axes32 = centers.T.astype(np.float32), axes.T.astype(np.float32)
    wanted = np.ones(len(centers), bool) if only is None else np.asarray(only, bool).reshape(-1)
    if len(wanted) != len(centers):
        raise PpgpError(f"{len(wanted)} flags in 'only' for {len(centers)} grasps")
    result = np.full(len(centers), np.nan)
    for start in range(0, len(centers), batch):
        stop = min(start + batch, len(centers))
        # Grasp-major draw for every grasp of the batch, then the wanted grasps' noise,
        # component rows made contiguous: z[j] is (m,) for noise component j.
        z = rng.standard_normal((stop - start, NOISE_PER_SAMPLE, s), dtype=np.float32)
        keep = np.flatnonzero(wanted[start:stop])
        if len(keep) == 0:
            continue
        m = len(keep) * s
        z = np.ascontiguousarray(z[keep].transpose(1, 0, 2)).reshape(NOISE_PER_SAMPLE, m)
        x = np.repeat(centers32[:, start + keep], s, axis=1)
        u = np.repeat(axes32[:, start + keep], s, axis=1)
        (u,) = _rotate(sigma_g * z[3:6], (u,))
        x, u = _rotate(-sigma_o * z[0:3], (x, u))
        x += sigma_t * z[6:9]
        mu = np.maximum(mu0 + sigma_mu * z[9], 0.0)
        success = _successes(scene, public, x, u, mu, max_opening)
        result[start + keep] = success.reshape(-1, s).sum(axis=1) / s
    return result


def probability_success(scene: RayScene, roles: np.ndarray, checker, centers: np.ndarray,
                        axes: np.ndarray, widths: np.ndarray, T_table_part: np.ndarray,
                        params: RobustnessParams, rng: np.random.Generator,
                        only: np.ndarray | None = None,
                        length: float | None = None) -> tuple[np.ndarray, ...]:
    """P_F and P_S of each grasp in one stable pose, from the same in-plane noise samples
    (and, given ``length``, the robust epsilon E_S of the same samples).

    scene : RayScene of the masked mesh; roles : (F,) uint8 face roles (``planner.roles``)
    checker : :class:`planner.service.collision.CollisionChecker` of the same masked mesh (its
        gripper, back-off, jaw clearance and margin are the ones tested)
    centers : (n, 3) float, metres; axes : (n, 3) float, unit (contact 1 to contact 2);
    widths : (n,) float, metres, the grasp widths (the jaws open to the checker's opening)
    T_table_part : (4, 4) float, the stable pose; the nominal gripper poses are the
        planner's (:meth:`CollisionChecker.grasp_frames
        <planner.service.collision.CollisionChecker.grasp_frames>`, slid along the pads where
        the table needs it)
    params : RobustnessParams; rng : numpy Generator, advanced by 10 * samples float64
        standard normals per grasp up to the last one evaluated, grasp-major (grasp i gets the
        same numbers whatever ``only`` is)
    only : optional (n,) bool, evaluate only these grasps (the others get NaN)
    length : optional float > 0, the characteristic length L (m) of the epsilon's torques
        (:func:`planner.service.quality.characteristic_length`); the samples drawn are the same
        with it or without
    returns p_f, p_s : (n,) float64 in [0, 1], the fractions of ``params.samples`` samples in
        force closure, and in force closure with a collision-free gripper (module docstring,
        "Collision-aware robustness P_S"); ``p_s <= p_f``; with ``length`` also e_s : (n,)
        float64 >= 0, the robust epsilon (module docstring)
    """
    max_opening = checker.gripper.max_opening
    given_axes = np.asarray(axes, dtype=np.float64).reshape(-1, 3)
    centers, axes = _check_grasps(centers, axes, max_opening)
    widths = np.asarray(widths, dtype=np.float64).reshape(-1)
    if len(widths) != len(centers):
        raise PpgpError(f"{len(widths)} grasp widths for {len(centers)} grasps")
    wanted = np.ones(len(centers), bool) if only is None else np.asarray(only, bool).reshape(-1)
    if len(wanted) != len(centers):
        raise PpgpError(f"{len(wanted)} flags in 'only' for {len(centers)} grasps")
    T_table_part = np.asarray(T_table_part, dtype=np.float64)
    public = _public(scene, roles)
    s = params.samples
    batch = max(1, PS_BATCH_COLUMNS // s)
    # the nominal frames exactly as the planner builds them (from the axes as given), slid
    # along the pads where the table needs it: the jaws close on the line ``slide`` ahead of
    # the frame origin along the approach (the contacts' line of the nominal grasp); only for
    # the grasps evaluated, and the noise only up to the last of them (grasp i's numbers are
    # the same either way)
    picked = np.flatnonzero(wanted)
    frames, slide = np.zeros((len(centers), 4, 4)), np.zeros(len(centers))
    _, _, frames[picked], slide[picked] = checker.grasp_frames(
        centers[picked], given_axes[picked], widths[picked], T_table_part)
    end = picked[-1] + 1 if len(picked) else 0
    table_x, table_y, up = (T_table_part[i, :3, None] for i in range(3))
    sigma_o, sigma_g = params.sigma_object_rotation, params.sigma_gripper_rotation
    sigma_ot, sigma_gt = params.sigma_object_translation, params.sigma_gripper_translation
    p_f, p_s, e_s = (np.full(len(centers), np.nan) for _ in range(3))
    for start in range(0, end, batch):
        stop = min(start + batch, end)
        z = rng.standard_normal((stop - start, NOISE_PER_SAMPLE, s))
        rows = start + np.flatnonzero(wanted[start:stop])
        if len(rows) == 0:
            continue
        z = np.ascontiguousarray(z[rows - start].transpose(1, 0, 2)).reshape(NOISE_PER_SAMPLE, -1)
        y, w, o = (np.repeat(v.T, s, axis=1) for v in
                   (frames[rows, :3, 1], frames[rows, :3, 2], frames[rows, :3, 3]))
        y, w = _rotate(sigma_g * z[1:4], (y, w))
        o = o + sigma_gt * z[4:7] - sigma_ot * (table_x * z[7] + table_y * z[8])
        y, w, o = _rotate(-sigma_o * z[0] * up, (y, w, o))
        c = o.copy()  # the line the jaws close on: the origin, or ahead of it when slid
        slides = np.repeat(slide[rows], s)
        slid = np.flatnonzero(slides > 0)
        c[:, slid] += slides[slid] * w[:, slid]
        mu = np.maximum(params.mu + params.sigma_mu * z[9], 0.0)
        closed = _successes(scene, public, c, y, mu, max_opening)
        tried = np.flatnonzero(closed)
        T = np.zeros((len(tried), 4, 4))
        T[:, :3, 0] = np.cross(y[:, tried].T, w[:, tried].T)
        T[:, :3, 1], T[:, :3, 2], T[:, :3, 3] = y[:, tried].T, w[:, tried].T, o[:, tried].T
        T[:, 3, 3] = 1.0
        success = np.zeros_like(closed)
        success[tried] = checker.check(T, np.repeat(widths[rows], s)[tried], T_table_part).free
        p_f[rows] = closed.reshape(-1, s).sum(axis=1) / s
        p_s[rows] = success.reshape(-1, s).sum(axis=1) / s
        if length is not None:
            good = np.flatnonzero(success)
            epsilon = np.zeros(len(success))
            epsilon[good] = _sample_epsilon(scene, c[:, good], y[:, good], mu[good],
                                            max_opening, length)
            e_s[rows] = epsilon.reshape(-1, s).sum(axis=1) / s
    return (p_f, p_s) if length is None else (p_f, p_s, e_s)


VERDICTS = ("success", "no_closure", "collision_part", "collision_table")
"""The outcomes of P_S's test of one sample (:func:`sample_verdicts`), in code order."""


def sample_verdicts(scene: RayScene, roles: np.ndarray, checker, T_part_gripper: np.ndarray,
                    slides: np.ndarray, widths: np.ndarray, mu: np.ndarray,
                    T_table_part: np.ndarray) -> np.ndarray:
    """P_S's test of one sample (module docstring), at given gripper poses instead of drawn
    ones: what the planner's model says of each executed grasp of a physics trial.

    scene, roles, checker : as :func:`probability_success`
    T_part_gripper : (m, 4, 4) float, the gripper frames in the frame of the part where it
        rests (m; the frame origin ``slide`` behind the contact line, as grasps.json's)
    slides : (m,) float, m; widths : (m,) float, m (the jaws open to the checker's opening)
    mu : (m,) float, the friction coefficient of each
    T_table_part : (4, 4) float, the stable pose (the table plane in the part frame)
    returns (m,) int8 codes into :data:`VERDICTS`: 3 ``collision_table`` where the checker
        finds the swept boxes below the table or the approach from below it, 2
        ``collision_part`` where they (grown by its margin) hit the masked mesh or lie inside
        it, else 0 ``success`` where the jaws close in force closure on public surface, else 1
        ``no_closure``
    """
    T = np.asarray(T_part_gripper, dtype=np.float64).reshape(-1, 4, 4)
    y, w, o = (np.ascontiguousarray(T[:, :3, k].T) for k in (1, 2, 3))
    contact_line = o + np.asarray(slides, dtype=np.float64).reshape(-1) * w
    closed = _successes(scene, _public(scene, roles), contact_line, y,
                        np.asarray(mu, dtype=np.float64).reshape(-1), checker.gripper.max_opening)
    hit = checker.check(T, widths, T_table_part)
    table = hit.table_collision | hit.from_below
    part = hit.mesh_collision | hit.inside | hit.too_wide
    return np.select([table, part, closed], [3, 2, 0], default=1).astype(np.int8)


def _sample_epsilon(scene: RayScene, x: np.ndarray, u: np.ndarray, mu: np.ndarray,
                    max_opening: float, length: float) -> np.ndarray:
    """(m,) the Ferrari-Canny epsilon of samples that close in force closure: the jaws closed
    again along ``u`` (3, m) from ``x`` (3, m) (metres, part frame) for their contacts and
    outward normals, at the samples' friction ``mu`` (m,); ``length`` L (m)."""
    contacts, normals = [], []
    for side in (-1.0, 1.0):
        _, n, a, q = _jaw(scene, x, u, side, max_opening)
        contacts.append((x + q / a * u).T)
        normals.append(n.T)
    return ferrari_canny(np.stack(contacts, axis=1), np.stack(normals, axis=1), mu, length)
