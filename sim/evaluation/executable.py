"""The executable grasp set E on the TRUE part, coverage against it, and plans derived by tau.

E(R, S_i, tau) (paper Section III-G) is every grasp of the true part that is collision-free
for gripper R in stable pose S_i and has P_F > tau. Its candidates are millions of contact
pairs on large parts, so E is represented by a seeded sample: Algorithm 1 itself run on the
unmasked package (the true mesh, every face public) with ``tau = 0`` and ``n = sample``
(:func:`executable_sample`): it walks the seeded random order of all candidates and keeps the
first ``sample`` executable ones, so the sample is uniform over E(tau = 0), and E at any higher
tau is the sample's subset with P_F > tau (:func:`at_tau`). The sample uses its own seed,
``SeedSequence([seed, 1])``, so a plan with the campaign seed is not a subset of it by
construction. :func:`coverage_against` reports alpha on the whole sample and on its first half
(also a uniform sample): their difference shows whether the sample is large enough.

Plans at several tau from one plan (:func:`plan_at_tau`): the planner walks the same candidate
order whatever tau is and keeps, in that order, the first n candidates that are collision-free,
robust (P_F > tau) and touch public faces; so the plan at tau is the first n grasps of a
``tau = 0`` plan with P_F > tau, in candidate order (each grasp records its ``candidate``
position). That is exact when the ``tau = 0`` plan holds at least n such grasps, or when it
walked every candidate (it accepted fewer than its n).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.coverage import coverage

E_SEED_STREAM = 1
"""The executable-set sample's seed is ``SeedSequence([seed, E_SEED_STREAM])``."""


@dataclass(frozen=True)
class GraspArrays:
    """Grasps of one pose in candidate order.

    centers : (k, 3) float, m; axes : (k, 3) float, unit; p_f : (k,) float;
    candidate : (k,) int, position in the plan's candidate order; exhausted : bool, the plan
    walked every candidate (it accepted fewer grasps than it was asked for)
    """

    centers: np.ndarray
    axes: np.ndarray
    p_f: np.ndarray
    candidate: np.ndarray
    exhausted: bool

    def __len__(self) -> int:
        return len(self.p_f)

    def take(self, keep: np.ndarray) -> GraspArrays:
        return GraspArrays(self.centers[keep], self.axes[keep], self.p_f[keep],
                           self.candidate[keep], self.exhausted)

    def to_dict(self) -> dict:
        return {"centers": self.centers, "axes": self.axes, "p_f": self.p_f,
                "candidate": self.candidate, "exhausted": self.exhausted}

    @classmethod
    def from_dict(cls, doc: dict) -> GraspArrays:
        return cls(np.asarray(doc["centers"], dtype=float).reshape(-1, 3),
                   np.asarray(doc["axes"], dtype=float).reshape(-1, 3),
                   np.asarray(doc["p_f"], dtype=float).reshape(-1),
                   np.asarray(doc["candidate"], dtype=np.int64).reshape(-1),
                   bool(doc["exhausted"]))


def e_seed(seed: int) -> int:
    """The seed of the executable-set sample of a campaign run with ``seed``."""
    return int(np.random.SeedSequence([seed, E_SEED_STREAM]).generate_state(1)[0])


def pose_arrays(grasps_doc: dict) -> dict[int, GraspArrays]:
    """Per pose_id, a grasps document's grasps in candidate order (:class:`GraspArrays`)."""
    n = grasps_doc["parameters"]["n"]
    result = {}
    for pose in grasps_doc["poses"]:
        grasps = sorted(pose["grasps"], key=lambda g: g["candidate"])
        k = len(grasps)
        result[pose["pose_id"]] = GraspArrays(
            np.array([g["center"] for g in grasps], dtype=float).reshape(k, 3),
            np.array([g["axis"] for g in grasps], dtype=float).reshape(k, 3),
            np.array([g["p_f"] for g in grasps], dtype=float).reshape(k),
            np.array([g["candidate"] for g in grasps], dtype=np.int64).reshape(k),
            k < n)
    return result


def at_tau(grasps: GraspArrays, tau: float) -> GraspArrays:
    """The grasps with P_F > tau (E at tau from a sample of E at a lower tau)."""
    return grasps.take(grasps.p_f > tau)


def plan_at_tau(grasps: GraspArrays, tau: float, n: int) -> tuple[GraspArrays, bool]:
    """The plan at ``tau`` with ``n`` grasps derived from a lower-tau plan, and whether the
    derivation is exact (module docstring)."""
    robust = np.flatnonzero(grasps.p_f > tau)
    exact = len(robust) >= n or grasps.exhausted
    return grasps.take(robust[:n]), bool(exact)


def coverage_against(planned: GraspArrays, executable: GraspArrays, lam: float) -> dict:
    """alpha(Gamma, E) and the same against the first half of the E sample.

    planned, executable : GraspArrays; lam : 1 / the true part's diameter (1/m)

    Returns ``{"coverage": float, "coverage_half_sample": float, "grasps": |Gamma|,
    "executable": |E|}``; conventions of :mod:`planner.coverage` for empty sets.
    """
    half = executable.take(np.arange(len(executable)) < (len(executable) + 1) // 2)
    return {
        "coverage": coverage(planned.centers, planned.axes, executable.centers,
                             executable.axes, lam),
        "coverage_half_sample": coverage(planned.centers, planned.axes, half.centers,
                                         half.axes, lam),
        "grasps": len(planned),
        "executable": len(executable),
    }
