"""Execution noise of a grasp trial: what is drawn from the trial's seed, and how it is applied.

A trial executes its grasp under one :class:`Perturbation`, drawn by :func:`draw` from the
noise sigmas of its :class:`sim.trial.TrialSettings` and the trial's own seed (so a pure
function of run seed, pose, grasp and repeat, :func:`sim.simulate.trial_seed`):

- the gripper: ``gripper_dx`` (3,) m and ``gripper_dr`` (3,) rad, a translation and a rotation
  vector in the part frame, applied to ``T_part_gripper`` about the grasp centre (the gripper
  frame's origin): ``R' = exp(skew(dr)) R``, ``t' = t + dx`` -- the planner's gripper noise in
  P_F (:mod:`planner.service.robustness`: the grasp axis rotated about the centre, the centre
  translated);
- the object, restricted to what a part resting in a stable pose can have: ``object_dx``,
  ``object_dy`` (m, table x and y) and ``object_dyaw`` (rad, about the table normal through
  the centre of mass). The part then rests at ``D @ T_rest`` while the gripper is carried by the
  nominal ``T_rest`` (the robot believes the part is where the plan put it). A tilt would push
  the part into the table or lift it off it: it is not drawn;
- the friction coefficient of the part, ``mu``: the settings' mean plus ``mu_sigma`` times a
  normal, clipped at :data:`MU_FLOOR`.

Ten standard normals are drawn in this fixed order (gripper dx 3, dr 3, object dx, dy, dyaw,
mu) whatever the sigmas, so each component is its sigma times the same normal: a sigma of 0
gives exactly 0 (and then the trial is exactly the nominal one), and scaling the noise scales
every drawn value.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.errors import PpgpError
from planner.rotations import rotation_matrix
from planner.validate import check_real

MU_FLOOR = 0.05
"""Smallest friction coefficient a perturbation gives the part (the normal's far tail would
otherwise reach 0 or below, a part no grip can hold)."""

NOISE_SIGMAS = ("gripper_translation_sigma", "gripper_rotation_sigma",
                "object_translation_sigma", "object_rotation_sigma", "mu_sigma")
"""The TrialSettings fields that are execution noise (standard deviations, m, rad, 1)."""


@dataclass(frozen=True)
class Perturbation:
    """The drawn execution noise of one trial (module docstring); all zero for the nominal one.

    gripper_dx : (3,) float, m; gripper_dr : (3,) float, rad (both part frame);
    object_dx, object_dy : float, m (table frame); object_dyaw : float, rad; mu : float
    """

    gripper_dx: tuple = (0.0, 0.0, 0.0)
    gripper_dr: tuple = (0.0, 0.0, 0.0)
    object_dx: float = 0.0
    object_dy: float = 0.0
    object_dyaw: float = 0.0
    mu: float = 0.5

    def row_fields(self) -> dict:
        """The drawn values as the trial row records them."""
        return {"gripper_dx": list(self.gripper_dx), "gripper_dr": list(self.gripper_dr),
                "object_dx": self.object_dx, "object_dy": self.object_dy,
                "object_dyaw": self.object_dyaw, "mu": self.mu}

    def gripper_pose(self, T_part_gripper: np.ndarray) -> np.ndarray:
        """(4, 4) the perturbed ``T_part_gripper`` (the same array if nothing is drawn)."""
        if not any(self.gripper_dx) and not any(self.gripper_dr):
            return T_part_gripper
        T = np.array(T_part_gripper, dtype=float)
        if any(self.gripper_dr):
            T[:3, :3] = rotation_matrix(self.gripper_dr) @ T[:3, :3]
        T[:3, 3] += np.asarray(self.gripper_dx, dtype=float)
        return T

    def object_pose(self, T_rest: np.ndarray) -> np.ndarray:
        """(4, 4) where the part rests: ``T_rest`` moved in the table plane and turned about
        the vertical through its centre of mass (the part frame's origin); its z-axis in the
        table frame is unchanged (the same array if nothing is drawn)."""
        if not (self.object_dx or self.object_dy or self.object_dyaw):
            return T_rest
        T = np.array(T_rest, dtype=float)
        c, s = np.cos(self.object_dyaw), np.sin(self.object_dyaw)
        T[:3, :3] = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ T[:3, :3]
        T[0, 3] += self.object_dx
        T[1, 3] += self.object_dy
        return T

    def executed(self, T_rest: np.ndarray,
                 T_part_gripper: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(T_part, T_grasp), each (4, 4) in the table frame: the part where it rests, at
        :meth:`object_pose` of ``T_rest``, and the grasp pose of the gripper, carried by the
        nominal ``T_rest`` at :meth:`gripper_pose` of ``T_part_gripper`` (the pre-grasp of
        :mod:`sim.trial`)."""
        T_rest = np.asarray(T_rest, dtype=float)
        return (self.object_pose(T_rest),
                T_rest @ self.gripper_pose(np.asarray(T_part_gripper, dtype=float)))

    def gripper_in_part(self, T_rest: np.ndarray, T_part_gripper: np.ndarray) -> np.ndarray:
        """(4, 4) the executed gripper (:meth:`executed`) in the frame of the part where it
        rests."""
        T_part, T_grasp = self.executed(T_rest, T_part_gripper)
        return np.linalg.solve(T_part, T_grasp)

    @classmethod
    def of_row(cls, row: dict) -> "Perturbation":
        """The perturbation a trial row records (:meth:`row_fields`)."""
        return cls(tuple(row["gripper_dx"]), tuple(row["gripper_dr"]), row["object_dx"],
                   row["object_dy"], row["object_dyaw"], row["mu"])


def draw(settings, seed: int) -> Perturbation:
    """The perturbation of the trial with ``seed`` under the noise sigmas of ``settings``
    (:data:`NOISE_SIGMAS`, mean friction ``settings.mu``); exactly nominal when every sigma
    is 0 (no generator is then made)."""
    if not any(getattr(settings, name) for name in NOISE_SIGMAS):
        return Perturbation(mu=float(settings.mu))
    z = np.random.default_rng(seed).standard_normal(10)
    t, r = settings.gripper_translation_sigma, settings.gripper_rotation_sigma
    mu = float(settings.mu)
    if settings.mu_sigma:
        mu = max(MU_FLOOR, mu + settings.mu_sigma * float(z[9]))
    return Perturbation(
        gripper_dx=tuple(float(v) for v in t * z[0:3]),
        gripper_dr=tuple(float(v) for v in r * z[3:6]),
        object_dx=float(settings.object_translation_sigma * z[6]),
        object_dy=float(settings.object_translation_sigma * z[7]),
        object_dyaw=float(settings.object_rotation_sigma * z[8]),
        mu=mu)


NOISE_MODES = ("none", "plan")

PLAN_SIGMAS = {"gripper_translation_sigma": "sigma_gripper_translation",
               "gripper_rotation_sigma": "sigma_gripper_rotation",
               "object_translation_sigma": "sigma_object_translation",
               "object_rotation_sigma": "sigma_object_rotation",
               "mu_sigma": "sigma_mu"}
"""TrialSettings sigma <- the plan's ``parameters.robustness`` field
(:class:`planner.service.params.RobustnessParams`)."""

OVERRIDE_OPTIONS = {"gripper_translation_sigma": "--gripper-sigma-t",
                    "gripper_rotation_sigma": "--gripper-sigma-r",
                    "object_translation_sigma": "--object-sigma-t",
                    "object_rotation_sigma": "--object-sigma-r",
                    "mu_sigma": "--mu-sigma"}
"""The command-line option that sets each sigma explicitly."""


def noise_settings(mode: str, robustness: dict | None, mu: float, scale: float | None = None,
                   overrides: dict | None = None) -> dict:
    """The execution noise of a run as TrialSettings fields: the five sigmas and ``mu``.

    mode : ``"none"`` (every sigma 0, friction ``mu``) or ``"plan"`` (the plan's sigmas times
        ``scale``, its mean friction)
    robustness : the plan's ``parameters.robustness`` (checked numbers, or None if absent)
    mu : float, the friction coefficient without a plan (the harness default)
    scale : float >= 0 or None (1), only with ``"plan"``
    overrides : sigma name (:data:`NOISE_SIGMAS`) -> value or None; a value replaces the sigma
        (unscaled), on either mode
    User mistakes raise PpgpError naming the option.
    """
    if mode not in NOISE_MODES:
        raise PpgpError(f"--noise {mode!r}: give none (the nominal grasp) or plan (the noise "
                        "model grasps.json records)")
    sigmas = dict.fromkeys(NOISE_SIGMAS, 0.0)
    if mode == "plan":
        if robustness is None:
            raise PpgpError("--noise plan: the grasps file records no parameters.robustness; "
                            "plan again with 'ppgp plan', or give --noise none and the sigmas")
        factor = 1.0 if scale is None else check_real(
            scale, "--noise-scale", "the factor on the plan's sigmas", 0.0, hint="e.g. 0.25")
        sigmas = {name: factor * float(robustness[field]) for name, field in PLAN_SIGMAS.items()}
        mu = float(robustness["mu"])
    elif scale is not None:
        raise PpgpError(f"--noise-scale {scale!r} scales the plan's noise: give it with "
                        "--noise plan")
    for name, value in (overrides or {}).items():
        if name not in OVERRIDE_OPTIONS:
            raise PpgpError(f"unknown execution noise {name!r}: give one of "
                            f"{', '.join(NOISE_SIGMAS)}")
        if value is not None:
            unit = "m" if "translation" in name else "rad" if "rotation" in name else ""
            sigmas[name] = check_real(value, OVERRIDE_OPTIONS[name],
                                      f"a standard deviation{' in ' + unit if unit else ''}", 0.0)
    return {**sigmas, "mu": mu}
