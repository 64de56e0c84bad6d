"""Deterministic comparators of P_F and P_S, scored against the same calibration trials.

Per calibration grasp (the stratified set of :mod:`sim.evaluation.calibration_set`), from the
method's tau = 0 plan and its upload package (what the planner saw, never the true part),
:func:`grasp_scores` gives the first four scores of :data:`SCORES`:

- ``force_closure``: 1.0 when the planned contacts and normals (grasps.json ``contacts``,
  ``normals``) are in two-contact soft-finger force closure at the plan's mean friction
  (:func:`planner.service.robustness.force_closure`), else 0.0: the nominal test, no noise;
- ``epsilon``: the Ferrari-Canny quality of the same contacts (:func:`planner.service.quality.
  ferrari_canny`: soft fingers, cones of 8 edges, the torque divided by the package's largest
  distance from the centre of mass to a vertex);
- ``p_f``: the plan's P_F (the trial rows' ``p_f``);
- ``p_s``: the plan's P_S when it has one (metric ``ps``), else P_S computed here for the
  chosen grasps on the same package under the plan's noise model, samples, gripper and
  clearance margin (:func:`planner.service.robustness.probability_success`, with a generator
  seeded by (run seed, :data:`SCORE_STREAM`, pose, method): the same inputs give the same
  numbers);

and :func:`execution_scores` the three of :data:`EXECUTION_SCORES`, what a planner told the
execution noise would predict: ``p_f_exec``, ``p_s_exec`` and ``e_s_exec``, P_F, P_S and the
robust epsilon E_S (the mean Ferrari-Canny epsilon of the samples that P_S counts, 0 for the
others; :func:`planner.service.robustness.probability_success`) from the same
:data:`EXECUTION_SAMPLES` in-plane noise samples with the sigmas and friction the trials ran
with (the trial rows' ``noise``), on the same package, gripper and clearance margin, seeded by
(run seed, :data:`EXECUTION_STREAM`, pose, method).

:func:`trial_verdicts` gives each trial P_S's verdict on it: P_S's test of one sample at the
trial's own recorded noise (the executed gripper seen from where the part rests), on the same
package, and :func:`verdict_table` tabulates the verdicts against how the trials ended (one
:data:`TRIAL_VERDICTS` row per verdict, one :data:`PHYSICS` column per ending): what separates
the planner's model from the physics, trial by trial.

:func:`comparator_metrics` scores each against the trials (metrics.json
``calibration.comparators``): per score the AUC pooled, within part and per part, with the
cluster-bootstrap intervals of :func:`sim.evaluation.calibration.calibration_report` (the
ceiling only for the probabilities, Spearman for all), and the paired AUC gains of P_S over
P_F (:data:`GAINS`: at the plan's noise and at the execution's) and of E_S over P_S at the
execution's. Every score of a group is reported from a generator in the same state (the one
the P_F report of :func:`sim.evaluation.calibration_set.calibration_metrics` uses), so all of
them, and the paired gain, are computed on the same resamples.
"""

from __future__ import annotations

import numpy as np

from grippers import ParallelJawGripper
from planner.package import UploadPackage
from planner.service.collision import CollisionChecker
from planner.service.params import RobustnessParams
from planner.service.quality import characteristic_length, ferrari_canny
from planner.service.rays import RayScene
from planner.service.robustness import (VERDICTS, force_closure, probability_success,
                                        sample_verdicts)
from sim.evaluation.calibration import calibration_report, paired_auc_difference
from sim.evaluation.calibration_set import REPORT_STREAM, method_code
from sim.perturbation import PLAN_SIGMAS, Perturbation
from sim.stats import wilson_interval

EXECUTION_SCORES = ("p_f_exec", "p_s_exec", "e_s_exec")
"""P_F, P_S and the robust epsilon E_S at the execution noise (:func:`execution_scores`)."""
SCORES = ("force_closure", "epsilon", "p_f", "p_s", *EXECUTION_SCORES)
"""The scores compared, in report order."""
PROBABILITIES = ("p_f", "p_s", "p_f_exec", "p_s_exec")
"""The scores that are probabilities of success: only they get Brier scores and ceilings."""
GAINS = {"ps_minus_pf": ("p_f", "p_s"), "ps_minus_pf_exec": ("p_f_exec", "p_s_exec"),
         "es_minus_ps_exec": ("p_s_exec", "e_s_exec")}
"""The paired AUC gains reported: name -> (the score subtracted, the score)."""
SCORE_STREAM = 13
"""Mixed into the seed of the P_S computed for a calibration set of a P_F plan."""
EXECUTION_STREAM = 14
"""Mixed into the seed of the execution-noise scores."""
EXECUTION_SAMPLES = 100
"""Noise samples per grasp of the execution-noise scores (the plan's 25 rank a calibration
set's few grasps coarsely; 100 cost about 20 ms per grasp)."""
KEPT = ("auc", "auc_within_part", "spearman")
"""The statistics of each score's report kept in metrics.json (with ``per_part``)."""


def plan_checker(package: UploadPackage, gripper: ParallelJawGripper, parameters: dict,
                 pose: dict) -> CollisionChecker:
    """The collision checker a plan used for one of its poses: on ``package`` with ``gripper``,
    the back-off and jaw clearance of the plan's ``parameters`` (grasps.json) and the pose's
    clearance margin (its ``clearance_margin``: the plan's, or 0 where the plan waived it)."""
    margin = pose.get("clearance_margin", parameters["clearance_margin"])
    return CollisionChecker(package.vertices, package.faces, gripper,
                            backoff=parameters["backoff"], clearance=parameters["clearance"],
                            margin=margin)


def grasp_scores(package: UploadPackage, gripper: ParallelJawGripper, plan: dict, grasps,
                 seed: int, method: str) -> dict[tuple[int, int], dict]:
    """``{(pose_id, grasp_id): {"force_closure", "epsilon", "p_s"}}`` of every grasp of
    ``grasps`` (a :class:`sim.simulate.GraspsFile`, the calibration subset of ``plan``, the
    grasps document planned on ``package`` with ``gripper``); module docstring. Floats;
    P_F is the grasps' own."""
    parameters = plan["parameters"]
    noise = {k: v for k, v in parameters["robustness"].items() if k != "object_noise"}
    robustness = RobustnessParams(**noise)
    length = characteristic_length(package.vertices)
    computed = parameters.get("metric", "pf") != "ps"
    if computed:
        scene = RayScene(package.vertices, package.faces)
    scores = {}
    for pose, chosen, stack in _chosen_poses(grasps):
        contacts, normals = stack("contacts"), stack("normals")
        closure = force_closure(contacts[:, 0], contacts[:, 1], normals[:, 0], normals[:, 1],
                                robustness.mu)
        epsilon = ferrari_canny(contacts, normals, robustness.mu, length)
        if computed:
            rng = np.random.default_rng([seed, SCORE_STREAM, pose["pose_id"], method_code(method)])
            _, p_s = _sampled(scene, package, gripper, parameters, pose, stack, robustness,
                              rng)
        else:
            p_s = stack("p_s")
        for k, g in enumerate(chosen):
            scores[(pose["pose_id"], g["id"])] = {"force_closure": float(closure[k]),
                                                  "epsilon": float(epsilon[k]),
                                                  "p_s": float(p_s[k])}
    return scores


def _chosen_poses(grasps):
    """(pose, its grasps, ``stack``) for each pose of ``grasps`` with grasps, ``stack(key)``
    the grasps' values of ``key`` as a float array (k, ...)."""
    for pose in grasps.poses:
        chosen = pose["grasps"]
        if chosen:
            yield pose, chosen, (lambda key, chosen=chosen:
                                 np.array([g[key] for g in chosen], dtype=np.float64))


def _sampled(scene: RayScene, package: UploadPackage, gripper: ParallelJawGripper,
             parameters: dict, pose: dict, stack, robustness: RobustnessParams,
             rng: np.random.Generator, length: float | None = None) -> tuple[np.ndarray, ...]:
    """(p_f, p_s), each (k,), of a pose's grasps (``stack`` of :func:`_chosen_poses`) from the
    same ``robustness`` samples, with the collision checker the plan used for the pose; and
    with ``length`` (m) their robust epsilon E_S (k,) too."""
    checker = plan_checker(package, gripper, parameters, pose)
    return probability_success(scene, package.roles, checker, stack("center"), stack("axis"),
                               stack("width"), pose["T_table_part"], robustness, rng,
                               length=length)


def execution_scores(package: UploadPackage, gripper: ParallelJawGripper, plan: dict, grasps,
                     noise: dict, seed: int, method: str,
                     samples: int = EXECUTION_SAMPLES) -> dict[tuple[int, int], dict]:
    """``{(pose_id, grasp_id): {"p_f_exec", "p_s_exec", "e_s_exec"}}`` of every grasp of
    ``grasps`` (as :func:`grasp_scores`) under the execution noise ``noise`` (a trial row's
    ``noise``, its sigmas in m and rad, named as :data:`sim.perturbation.PLAN_SIGMAS` maps
    them, and ``mu``): P_F, P_S and E_S from the same ``samples`` in-plane samples (module
    docstring). Floats."""
    robustness = RobustnessParams(samples=samples, mu=noise["mu"],
                                  **{field: noise[name] for name, field in PLAN_SIGMAS.items()})
    scene = RayScene(package.vertices, package.faces)
    length = characteristic_length(package.vertices)
    scores = {}
    for pose, chosen, stack in _chosen_poses(grasps):
        rng = np.random.default_rng([seed, EXECUTION_STREAM, pose["pose_id"],
                                     method_code(method)])
        p_f, p_s, e_s = _sampled(scene, package, gripper, plan["parameters"], pose, stack,
                                 robustness, rng, length)
        for k, g in enumerate(chosen):
            scores[(pose["pose_id"], g["id"])] = {"p_f_exec": float(p_f[k]),
                                                  "p_s_exec": float(p_s[k]),
                                                  "e_s_exec": float(e_s[k])}
    return scores


PHYSICS = ("lifted", "approach_collision_part", "approach_collision_table", "other_failure")
"""How a trial ended, as the verdicts are tabulated against it: lifted (``success``), the two
approach collisions, and any other failure (missed, slipped, dropped, an unstable pose)."""


TRIAL_VERDICTS = ("success", "no_closure", "within_margin", "collision_part",
                  "collision_table")
"""P_S's verdicts on a trial (:func:`trial_verdicts`): those of
:data:`planner.service.robustness.VERDICTS`, with ``within_margin`` for a part collision that
only the clearance margin makes (free at margin 0)."""


def executed_grippers(grasps, rows) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The gripper each trial of ``rows`` executed, from its recorded perturbation
    (:meth:`sim.perturbation.Perturbation.gripper_in_part`, the plan's stable pose for the
    resting pose): frames (m, 4, 4) in the frame of the part where it rests, and the grasps'
    slides and widths (m,), metres (``grasps`` a :class:`sim.simulate.GraspsFile` holding
    the rows' grasps)."""
    index = {(pose["pose_id"], g["id"]): (pose, g) for pose in grasps.poses
             for g in pose["grasps"]}
    chosen = [index[(r["pose_id"], r["grasp_id"])] for r in rows]
    frames = np.array([Perturbation.of_row(r).gripper_in_part(pose["T_table_part"],
                                                             g["T_part_gripper"])
                       for r, (pose, g) in zip(rows, chosen)]).reshape(-1, 4, 4)
    return (frames, np.array([g.get("slide", 0.0) for _, g in chosen]),
            np.array([g["width"] for _, g in chosen]))


def trial_verdicts(package: UploadPackage, gripper: ParallelJawGripper, plan: dict, grasps,
                   rows) -> list[str]:
    """What P_S's test of one sample says of each physics trial of ``rows`` (calibration rows
    of the grasps of ``grasps``, planned by ``plan`` on ``package``), at the trial's own drawn
    execution noise: one of :data:`TRIAL_VERDICTS` per row, in row order (``within_margin``
    where the swept boxes hit the masked mesh at the pose's clearance margin and not at 0).

    A trial's gripper in the frame of the part where it rests is the simulator's own
    (:meth:`sim.perturbation.Perturbation.gripper_in_part` of the row's recorded
    perturbation), with the plan's stable pose for ``T_rest`` (the settled pose differs from
    it by a fraction of a degree). The poses are built per trial (a few 4 x 4 products,
    microseconds each, by the simulator's own functions, so that the model sees what the
    physics executed) and tested together per stable pose
    (:func:`planner.service.robustness.sample_verdicts`), with the checker the plan used for
    the pose (its clearance margin) and the trial's friction."""
    poses = {pose["pose_id"]: pose for pose in grasps.poses}
    scene = RayScene(package.vertices, package.faces)
    verdicts = [""] * len(rows)
    for pose_id in sorted({r["pose_id"] for r in rows}):
        pose = poses[pose_id]
        T_rest = np.asarray(pose["T_table_part"], dtype=np.float64)
        which = [k for k, r in enumerate(rows) if r["pose_id"] == pose_id]
        frames, slides, widths = executed_grippers(grasps, [rows[k] for k in which])
        mu = np.array([rows[k]["mu"] for k in which])
        checker = plan_checker(package, gripper, plan["parameters"], pose)
        names = np.array(VERDICTS, dtype=object)[sample_verdicts(
            scene, package.roles, checker, frames, slides, widths, mu, T_rest)]
        near = np.flatnonzero(names == "collision_part")
        if checker.margin > 0 and len(near):  # does the part itself stop it, or the margin?
            exact = plan_checker(package, gripper, plan["parameters"],
                                 {**pose, "clearance_margin": 0.0})
            again = sample_verdicts(scene, package.roles, exact, frames[near], slides[near],
                                    widths[near], mu[near], T_rest)
            names[near[again != VERDICTS.index("collision_part")]] = "within_margin"
        for j, k in enumerate(which):
            verdicts[k] = str(names[j])
    return verdicts


def _physics(outcome: str) -> str:
    """The :data:`PHYSICS` column of a trial outcome."""
    if outcome == "success":
        return "lifted"
    return outcome if outcome in PHYSICS else "other_failure"


def verdict_table(rows) -> dict | None:
    """metrics.json ``verdicts`` of a comparator group: ``{"counts": {verdict: {physics:
    trials}}, "agreed": trials, "trials", "agreement": {"value", "lo", "hi"}}`` over rows with
    a ``model`` verdict (:func:`trial_verdicts`; :data:`TRIAL_VERDICTS` x :data:`PHYSICS`); the
    model agrees with a trial when it says ``success`` and the part lifted, or anything else
    and it did not (Wilson 95 % interval over trials). None when no row has a verdict."""
    judged = [r for r in rows if r.get("model")]
    if not judged:
        return None
    counts = {v: {o: 0 for o in PHYSICS} for v in TRIAL_VERDICTS}
    for r in judged:
        counts[r["model"]][_physics(r["outcome"])] += 1
    agreed = counts["success"]["lifted"] + sum(
        n for v in TRIAL_VERDICTS[1:] for o, n in counts[v].items() if o != "lifted")
    lo, hi = wilson_interval(agreed, len(judged))
    return {"counts": counts, "agreed": agreed, "trials": len(judged),
            "agreement": {"value": agreed / len(judged), "lo": float(lo), "hi": float(hi)}}


def _score_report(report: dict) -> dict:
    return {**{key: report[key] for key in KEPT},
            "per_part": [{"part": p["part"], "auc": p["auc"]} for p in report["per_part"]]}


def _group(rows, seed: int, stream: int) -> dict:
    counted = [r for r in rows if r["outcome"] != "sim_error"]
    outcome = np.array([r["outcome"] == "success" for r in counted], dtype=bool)
    part = np.array([r["part"] for r in counted], dtype=object)
    grasp = np.array([f"{r['method']}/{r['pose_id']}/{r['grasp_id']}" for r in counted],
                     dtype=object)
    values = {name: np.array([float(r[name]) for r in counted]) for name in SCORES}

    def rng():  # the same state for every score: the same resamples
        return np.random.default_rng([seed, REPORT_STREAM, stream])

    scores = {name: _score_report(calibration_report(values[name], outcome, part, grasp, rng(),
                                                     probability=name in PROBABILITIES))
              for name in SCORES}
    verdicts = verdict_table(counted)
    return {"trials": len(counted), "successes": int(outcome.sum()), "scores": scores,
            **{gain: paired_auc_difference(values[base], values[score], outcome, part, grasp,
                                           rng())
               for gain, (base, score) in GAINS.items()},
            **({} if verdicts is None else {"verdicts": verdicts})}


def comparator_metrics(rows, methods, seed: int) -> dict:
    """metrics.json ``calibration.comparators``: ``{"scores": SCORES, "pooled": group,
    "methods": {method: group}}`` over the calibration trials ``rows`` (each with the keys of
    :func:`sim.evaluation.calibration_set.calibration_metrics` and the seven :data:`SCORES`;
    ``sim_error`` trials left out). A group is ``{"trials", "successes", "scores": {name:
    {"auc", "auc_within_part", "spearman": {"value", "lo", "hi"[, "ceiling"]}, "per_part":
    [{"part", "auc"}]}}, "ps_minus_pf": paired_auc_difference(p_f, p_s), "ps_minus_pf_exec":
    the same of p_f_exec and p_s_exec, "es_minus_ps_exec": of p_s_exec and e_s_exec,
    "verdicts": :func:`verdict_table` (where the rows have verdicts)}``; the ceiling (a perfect
    predictor's value on the same set) only for the probabilities."""
    return {"scores": list(SCORES), "pooled": _group(rows, seed, 0),
            "methods": {m: _group([r for r in rows if r["method"] == m], seed, k + 1)
                        for k, m in enumerate(methods)}}
