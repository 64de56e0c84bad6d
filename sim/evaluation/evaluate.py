"""``ppgp evaluate``: a campaign of parts through the whole chain, measured (paper Section VI).

Per part (:func:`evaluate_part`), on the owner's side with the TRUE part at hand:

1. Load the part and its label files (nested labels are checked to be nested), compute the
   stable poses (quasi-static) and place each with p >= ``min_prob`` on the table in the true
   part's physics body (the stage ``stands``, as ``ppgp mask`` does): the packages carry the
   stand flags and planning skips the poses that fall over; the top pose is the most
   probable one that stands (the paper's experiments use the most probable).
2. The unmasked package (empty label: the true mesh, every face public) and the executable set
   sample E on it (:mod:`sim.evaluation.executable`: Algorithm 1 at tau = 0 with
   ``executable_sample`` grasps per pose and its own seed).
3. For the unmasked baseline and each method (first label): mask, build the upload package,
   audit it (similarity, distortion), plan on the PACKAGE only (:func:`plan_grasps`, the
   service side), then measure against the truth: coverage alpha(Gamma, E at tau) per pose,
   the planned grasps of the top pose that collide with the exact true mesh (python-fcl,
   :mod:`sim.true_collision`), and the top ``sim_grasps`` grasps of the top pose simulated on
   the true part (:func:`sim.simulate.simulate`).
4. A nested part (several labels) also gets Figure 6: hull-masked plans for each label
   (alpha against gamma, the unmasked plan at gamma = 0), and the robustness curve of the
   first label's hull mask (alpha(Gamma_tau, E at tau = 0) for tau = 0, 0.05, ..., 1, each
   plan derived exactly from one tau = 0 plan, :func:`~sim.evaluation.executable.plan_at_tau`).

5. The calibration set (unless ``calibration_per_bin`` is 0), per method (the unmasked
   baseline included): the method's tau = 0 plan (``tau0.<method>.grasps.json``,
   ``executable_sample`` grasps per pose: for the unmasked part the executable set's own plan,
   for a mask one plan of the calibration poses, which Figure 6 sweeps too for hull), up to
   ``calibration_per_bin`` grasps drawn from every P_F bin of each calibration pose
   (:mod:`sim.evaluation.calibration_set`), simulated ``repeats`` times each under the
   campaign's ``noise``, ``noise_scale`` and ``tug_k`` into
   ``<method>.calibration.trials.jsonl`` (resumed); metrics.json ``calibration`` holds the
   statistics of P_F over these trials, per method and pooled, ``calibration.comparators``
   those of nominal force closure, the Ferrari-Canny epsilon, P_F and P_S side by side on the
   same trials (:mod:`sim.evaluation.comparators`), and ``calibration_grasps.csv`` the
   per-grasp rates and scores.

6. With ``sensitivity`` / ``convergence`` (``ppgp evaluate --sensitivity --convergence``),
   the calibration set of every method again at each point of the campaign's sensitivity
   grid and under each convergence variant, one change at a time, with the same seeds
   (:mod:`sim.evaluation.sensitivity`), into ``sensitivity/<method>.<variable>-<value>
   .trials.jsonl`` and ``convergence/<method>.<variant>-<value>.trials.jsonl`` (resumed);
   metrics.json ``sensitivity`` (per point: lift rate, P_F's statistics, failure causes and
   their change from the campaign's run) and ``convergence`` (per variant: the trials whose
   outcome flips).

Files under ``report/work/<part>/``: ``<method>.ppgp`` (the upload package),
``<method>.grasps.json`` (the plan; reused when it holds a plan of the same package, gripper
and parameters), ``<method>.trials.jsonl`` (the trial log, resumed), the stage results of
:mod:`sim.evaluation.stages` (``executable.json``, ``<method>.audit.json``) and, for a nested
part, ``nested-K.hull.grasps.json`` and ``tau0.hull.grasps.json``. A rerun into the same
folder redoes only what changed, so an interrupted campaign continues where it stopped.

:func:`evaluate` runs the parts on ``RunOptions.executor`` (:mod:`sim.executor`: here one
after the other, or on a Ray cluster one task per part, their trials tasks too, the output
folder and the coacd cache on storage every node sees), gathers them in campaign order and
writes ``metrics.json``
(``ppgp.metrics/1``, docs/evaluation.md), ``timings.json`` (``ppgp.timings/1``, the only file that differs
between runs), the figures and the report (:mod:`sim.evaluation.report`).
"""

from __future__ import annotations

import dataclasses
import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from grippers import ParallelJawGripper, load_gripper
from planner.coverage import mesh_diameter
from planner.errors import PpgpError
from planner.jsonio import write_bytes_atomic, write_json_atomic
from planner.owner.audit import audit_package
from planner.owner.client import ServiceClient
from planner.owner.labels import Labels
from planner.owner.masking import mask_part
from planner.owner.part import Part, load_part
from planner.owner.pose_file import PoseEstimate, wilson_interval
from planner.owner.stable_poses import part_stable_poses
from planner.owner.upload import build_package
from planner.package import UploadPackage, package_sha256, write_package
from planner.roles import ROLE_PUBLIC
from planner.service.plan import PlanParams, plan_grasps
from sim.evaluation.calibration_set import RATE_FIELDS, calibration_metrics, grasp_rate_rows, select
from sim.evaluation.calibration_figure import reliability_report_png
from sim.evaluation.campaign import QUASI_STATIC, Campaign, PartEntry, Settings
from sim.evaluation.comparators import (comparator_metrics, execution_scores, grasp_scores,
                                        trial_verdicts)
from sim.evaluation.executable import (
    GraspArrays,
    at_tau,
    coverage_against,
    e_seed,
    plan_at_tau,
    pose_arrays,
)
from sim.evaluation.stages import StageStore
from sim.evaluation.figures import (
    GraspView,
    grasp_views_png,
    privacy_coverage_png,
    reliability_png,
    robustness_coverage_png,
)
from sim.evaluation.calibration import calibration
from sim.evaluation.metrics import (
    PAPER_TABLE1,
    findings,
    method_summary,
    pose_model_comparison,
    pose_model_summary,
    pose_model_table,
    table1,
)
from sim.evaluation.report import write_csv_atomic, write_report
from sim.evaluation.sensitivity import (
    convergence_metrics,
    point_changes,
    sensitivity_metrics,
    study_name,
    variant_changes,
)
from sim.executor import LocalExecutor, RayExecutor, in_order
from sim.simulate import read_grasps, simulate, summary_of
from sim.true_collision import TrueCollision

METRICS_FORMAT = "ppgp.metrics/1"
TIMINGS_FORMAT = "ppgp.timings/1"
UNMASKED = "unmasked"
"""The baseline's method name: planned on the true part (an empty label)."""
TAUS = tuple(round(0.05 * k, 2) for k in range(21))
"""Robustness thresholds of the robustness-coverage curve (paper Fig. 6)."""
FIGURE7_GRASPS = 50
TAU0 = "tau0"
"""Prefix of the tau = 0 plans (``tau0.<method>.grasps.json``) the calibration set is drawn
from."""
MAX_FACES = 1_000_000
SENSITIVITY = "sensitivity"
CONVERGENCE = "convergence"
"""The two studies of step 6 (also their metrics.json keys and work folders)."""


def _quiet(message: str) -> None:
    """The default ``say``: no messages."""


@dataclass(frozen=True)
class RunOptions:
    """How to run (not what to measure): ``seed``, ``workers`` (processes for planning and
    simulation), ``cache_dir`` (coacd cache, None: the default), ``say`` (messages),
    ``progress`` (callback(done, total) of trials, for a progress bar), ``service`` (a
    :class:`~planner.owner.client.ServiceClient`: every plan is made on that planning
    service, from the upload package alone, as a factory would get it; None: here),
    ``executor`` (:mod:`sim.executor`: where the parts and their trials run; None:
    ``LocalExecutor(workers)``, the parts one after the other here). The results do not
    depend on ``workers`` or ``executor``."""

    seed: int = 0
    workers: int = 1
    cache_dir: str | None = None
    say: Callable[[str], None] = _quiet
    progress: Callable[[int, int], None] | None = None
    service: ServiceClient | None = None
    executor: LocalExecutor | RayExecutor | None = None


@dataclass
class PartRun:
    """What :func:`evaluate_part` returns: the part's ``metrics`` (its ``per_part`` entry),
    ``seconds`` per method and stage, ``trials`` (p_f, success) pairs of every simulated
    Table I trial, ``calibration_rows`` the calibration set's trial rows (each with
    ``method``; in method, pose, grasp, repeat order), the ``figure6`` series (None unless the part is nested), the two ``figure7``
    views and ``figure7_method``, the method whose package and plan the right view shows, and
    ``studies``, the rows of each sensitivity point and convergence variant run."""

    metrics: dict
    seconds: dict
    trials: list
    calibration_rows: list
    figure6: dict | None
    figure7: tuple
    figure7_method: str
    studies: dict = dataclasses.field(default_factory=dict)
    """(kind, variable, value) -> the rows of that sensitivity point or convergence variant
    (every method's, as ``calibration_rows``)."""


# --------------------------------------------------------------------------- helpers


def load_entry(entry: PartEntry) -> tuple[Part, list[Labels]]:
    """The part of a campaign entry and its labels (checked: made for this part, nested)."""
    part = load_part(entry.path, units=entry.units, max_faces=MAX_FACES)
    return part, entry.load_labels(part)


def _plan(folder: Path, name: str, package: UploadPackage, gripper: ParallelJawGripper,
          params: PlanParams, options: RunOptions) -> tuple[dict, Path, float]:
    """The plan of ``package`` in ``folder/name.grasps.json``, reused when that file holds a
    plan of the same package, gripper and parameters; made here with ``options.workers``, or
    on ``options.service`` (the same bytes). Returns (document, path, seconds)."""
    path = folder / f"{name}.grasps.json"
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
        if (doc.get("package_sha256") == package_sha256(package)
                and doc.get("parameters") == json.loads(json.dumps(params.to_dict()))
                and doc.get("gripper") == gripper.to_dict()):
            return doc, path, 0.0
    except (OSError, ValueError, AttributeError):
        pass
    start = time.perf_counter()
    if options.service is not None:
        write_bytes_atomic(path, options.service.plan_bytes(package, gripper, params))
    else:
        write_json_atomic(path, plan_grasps(package, gripper, params, workers=options.workers))
    return json.loads(path.read_text(encoding="utf-8")), path, time.perf_counter() - start


def _top_pose_grasps(doc: dict, pose_id: int) -> list[dict]:
    return next((p["grasps"] for p in doc["poses"] if p["pose_id"] == pose_id), [])


# --------------------------------------------------------------------------- one part


class _PartEvaluation:
    """The measurements of one part (the steps of the module docstring)."""

    def __init__(self, entry: PartEntry, loaded: tuple[Part, list[Labels]], settings: Settings,
                 folder: Path, gripper: ParallelJawGripper, options: RunOptions) -> None:
        self.entry, self.settings, self.folder = entry, settings, folder
        self.gripper, self.options = gripper, options
        self.store = StageStore(folder)
        self.part, self.labels = loaded
        self.poses = part_stable_poses(self.part)
        self.lam = 1.0 / mesh_diameter(self.part.mesh.vertices)
        self.seconds: dict[str, dict[str, float]] = {}
        self.placed = self._placed_poses()
        """The ``ppgp.poses/1`` document of the quasi-static poses with p >= min_prob, each
        placed in physics (the packages carry its stand flags; planning skips fallen poses)."""
        self.top_pose = next(r["id"] for r in self.placed["poses"] if r["stands"] is not False)
        """The most probable pose that stands (the paper's experiments use the most probable)."""
        self.trials: list[tuple[float, bool]] = []
        self._packages: dict[tuple[str, int], UploadPackage] = {}
        self._plans: dict[str, dict] = {}
        """The grasps document of each method evaluated so far."""
        self._chosen: dict = {}
        """The calibration set (a GraspsFile) of each method drawn so far."""
        self._scores: dict[str, dict] = {}
        """The comparator scores of each method's calibration grasps, by (pose_id, grasp_id)."""
        self._tau0_plans: dict[str, dict] = {}
        """The tau = 0 plan each method's calibration set was drawn from."""
        self.estimates = self._pose_estimates()
        """Pose model -> its PoseEstimate of the part's poses (none unless the campaign
        reports more than the quasi-static model)."""
        self.model_tops = {name: self.top_pose if e.counts is None else int(np.argmax(e.counts))
                           for name, e in self.estimates.items()}
        """Pose model -> its most probable pose (drops: most drops, ties to the lower id)."""
        self.model_rows: dict[str, dict[str, dict]] = {name: {} for name in self.estimates}
        """Pose model -> method -> its row under the model (:func:`pose_model_summary`)."""
        self.executable = self._executable_set()

    def say(self, message: str) -> None:
        self.options.say(f"{self.entry.name}: {message}")

    def _placed_poses(self) -> dict:
        """The poses document with every pose of p >= min_prob placed on the table in the
        TRUE part's physics body (:func:`planner.owner.pose_physics.standing_poses`, as
        ``ppgp mask`` does by default), the stage ``stands``. Raises PpgpError when every such
        pose falls over."""
        from planner.owner.pose_physics import standing_poses

        s = self.settings

        def compute():
            return standing_poses(self.part, self._body(), s.min_prob,
                                  PoseEstimate.quasi_static(self.poses))

        document = self.store.run("stands", {**self._body_inputs(), "min_prob": s.min_prob},
                                  compute)
        self.seconds.setdefault(UNMASKED, {})["stands"] = self.store.seconds["stands"]
        fallen = [r["id"] for r in document["poses"] if r["stands"] is False]
        if len(fallen) == len(document["poses"]):
            raise PpgpError(f"campaign part {self.entry.name!r}: every stable pose with p >= "
                            f"{s.min_prob:g} falls over when placed in physics: nothing to plan")
        if fallen:
            self.say(f"poses {', '.join(map(str, fallen))} fall over when placed: not planned")
        return document

    @property
    def density(self) -> float:
        """kg/m^3 of the simulated body: the part's own, else the campaign's."""
        return self.settings.density if self.entry.density is None else self.entry.density

    def _body(self):
        """The TRUE part's physics body (sim.body.PartBody; coacd, cached) at the campaign's
        coacd threshold and the part's density, as its trials load it."""
        from sim.body import prepare_part_body

        return prepare_part_body(self.part, cache_dir=self.options.cache_dir,
                                 density=self.density, threshold=self.settings.coacd_threshold)

    def _body_inputs(self) -> dict:
        """What a stage run on :meth:`_body` with the default drop settings depends on."""
        from sim.drop import DropSettings

        return {"part": self.part.sha256, "density": self.density,
                "coacd_threshold": self.settings.coacd_threshold,
                "settings": DropSettings().record()}

    def params(self, **changes) -> PlanParams:
        s = self.settings
        base = PlanParams(n=s.n, tau=s.tau, min_prob=s.min_prob, seed=self.options.seed,
                          metric=s.metric, clearance_margin=s.clearance_margin)
        return dataclasses.replace(base, **changes)

    def package(self, method: str, labels: Labels | None) -> UploadPackage:
        """The upload package of ``method`` with ``labels`` (None: the unmasked part), built
        once per part (a nested part's first hull package serves Table I and Figure 6)."""
        key = (method if labels is not None else UNMASKED, id(labels))
        if key not in self._packages:
            private = (labels.private if labels is not None
                       else np.zeros(len(self.part.mesh.faces), dtype=bool))
            masked = mask_part(self.part, private, "delete" if labels is None else method)
            self._packages[key] = build_package(self.part, masked, self.placed,
                                                self.settings.min_prob)
        return self._packages[key]

    def tau0_params(self, method: str) -> PlanParams:
        """The tau = 0 plan of ``method`` (``executable_sample`` grasps per pose): for the
        unmasked part the executable set's plan (every pose, its own seed); for a mask the
        plan of the poses a calibration set is drawn on (:meth:`calibration_poses`), which is
        also the plan Figure 6 sweeps for hull (its top pose). A candidate's P_F depends on
        the seed only, so leaving poses out changes nothing on the poses planned."""
        if method == UNMASKED:
            return self.params(n=self.settings.executable_sample, tau=0.0,
                               seed=e_seed(self.options.seed))
        top = max(p.probability for p in self.package(UNMASKED, None).poses)
        low = top if self.settings.calibration_min_prob is None else min(
            top, self.settings.calibration_min_prob)
        low = max(self.settings.min_prob, low) if low < 1.0 else self.settings.min_prob
        return self.params(tau=0.0, n=self.settings.executable_sample, min_prob=low)

    def _pose_estimates(self) -> dict[str, PoseEstimate]:
        """The PoseEstimate of each of the campaign's pose models, when it reports more than
        the quasi-static one: the drops model from ``drops_n`` drops of the TRUE part
        (:func:`planner.owner.pose_physics.drop_estimate`, the stage ``drops``, reused when
        its inputs are unchanged)."""
        s = self.settings
        if s.pose_models == (QUASI_STATIC,):
            return {}
        estimates = {QUASI_STATIC: PoseEstimate.quasi_static(self.poses)}
        if "drops" in s.pose_models:
            from planner.owner.pose_physics import drop_estimate

            n, seed, height = s.drops
            inputs = {**self._body_inputs(), "n": n, "seed": seed, "height": height}
            self.say(f"drops model: {n} drops from {height * 100:g} cm")

            def compute():
                e = drop_estimate(self.part, self._body(), self.poses, n, seed, height,
                                  workers=self.options.workers, density=self.density,
                                  progress=False)
                return {"model": e.model, "counts": e.counts, "unmatched": e.unmatched,
                        "unsettled": e.unsettled}

            r = self.store.run("drops", inputs, compute)
            self.seconds.setdefault(UNMASKED, {})["drops"] = self.store.seconds["drops"]
            counts = np.array(r["counts"], dtype=np.int64)
            estimates["drops"] = PoseEstimate(self.poses, counts / float(n), r["model"], counts,
                                              r["unmatched"], r["unsettled"])
        return estimates

    def pose_models(self, methods: dict) -> dict:
        """The part's ``pose_models`` of metrics.json: per model its parameters (``model``),
        most probable pose (``top_pose``, ``top_pose_planned``), the probabilities of the
        poses planned or observed (``poses``: ``pose_id``, ``probability``, ``count`` and its
        95 % Wilson ``interval`` (drops; null for quasi-static), ``planned``), the drops that
        matched no pose (``unmatched``, drops; null for quasi-static) and per method its row
        (:func:`pose_model_summary`)."""
        planned = {p["pose_id"] for p in methods[UNMASKED]["coverage_poses"]}
        out = {}
        for name, e in self.estimates.items():
            drops = e.counts is not None
            ids = sorted(planned | (set(np.flatnonzero(e.counts).tolist()) if drops else set()))
            interval = wilson_interval(e.counts, e.n) if drops else None
            out[name] = {
                "model": e.model,
                "top_pose": self.model_tops[name],
                "top_pose_planned": self.model_tops[name] in planned,
                "poses": [{"pose_id": k, "probability": float(e.probability[k]),
                           "count": int(e.counts[k]) if drops else None,
                           "interval": interval[k].tolist() if drops else None,
                           "planned": k in planned} for k in ids],
                "unmatched": {"count": e.unmatched, "unsettled": e.unsettled} if drops else None,
                "methods": self.model_rows[name],
            }
        return out

    def _executable_set(self) -> dict[int, GraspArrays]:
        package = self.package(UNMASKED, None)
        params = self.tau0_params(UNMASKED)
        inputs = {"package": package_sha256(package), "gripper": self.gripper.to_dict(),
                  "parameters": params.to_dict()}
        self.say(f"executable set sample (up to {params.n} grasps per pose, tau = 0)")

        def compute():  # the plan is kept: the unmasked calibration set is drawn from it
            doc, _, _ = _plan(self.folder, f"{TAU0}.{UNMASKED}", package, self.gripper, params,
                              self.options)
            return {str(k): v.to_dict() for k, v in pose_arrays(doc).items()}

        result = self.store.run("executable", inputs, compute)
        self.seconds.setdefault(UNMASKED, {})["executable"] = self.store.seconds["executable"]
        return {int(k): GraspArrays.from_dict(v) for k, v in result.items()}

    # ----------------------------------------------------------------- one method

    def method(self, method: str, labels: Labels | None) -> dict:
        """The per-method metrics (``per_part[i].methods[method]`` of metrics.json)."""
        seconds = self.seconds.setdefault(method, {})
        start = time.perf_counter()
        package = self.package(method, labels)
        seconds["mask"] = time.perf_counter() - start
        write_package(self.folder / f"{method}.ppgp", package)
        audit = None
        if labels is not None:
            audit = self.store.run(
                f"{method}.audit", {"package": package_sha256(package), "seed": 0},
                lambda: audit_package(package, self.part, labels.private))
            seconds["audit"] = self.store.seconds[f"{method}.audit"]
        doc, path, seconds["plan"] = _plan(self.folder, method, package, self.gripper,
                                           self.params(), self.options)
        self._plans[method] = doc
        planned = pose_arrays(doc)
        poses = []
        for pose in doc["poses"]:
            e = at_tau(self.executable.get(pose["pose_id"], _empty()), self.settings.tau)
            c = coverage_against(planned[pose["pose_id"]], e, self.lam)
            poses.append({"pose_id": pose["pose_id"], "probability": pose["probability"], **c})
        tops = sorted({self.top_pose, *self.model_tops.values()})
        start = time.perf_counter()
        rows = self._simulate(method, path, tops)
        seconds["simulate"] = time.perf_counter() - start
        # per pose that is most probable under some model: (grasps, collisions, coverage, trials)
        at = {}
        for pose_id in tops:
            grasps = _top_pose_grasps(doc, pose_id)
            coverage = next((p for p in poses if p["pose_id"] == pose_id), None)
            at[pose_id] = (len(grasps), int(self._collides_true(doc, grasps).sum()), coverage,
                           summary_of([r for r in rows if r["pose_id"] == pose_id]))
        grasps, collisions, top_coverage, trials = at[self.top_pose]
        result = method_summary(
            grasps=grasps, collision_true=collisions,
            coverage_top_pose=None if top_coverage is None else top_coverage["coverage"],
            coverage_poses=poses, trials=trials, audit=audit,
            package_faces=None if labels is None else len(package.faces))
        result["coverage_top_pose_half_sample"] = (
            None if top_coverage is None else top_coverage["coverage_half_sample"])
        for name, e in self.estimates.items():
            grasps, collisions, coverage, trials = at[self.model_tops[name]]
            self.model_rows[name][method] = pose_model_summary(
                grasps=grasps, collision_true=collisions,
                coverage_top_pose=None if coverage is None else coverage["coverage"],
                coverage_poses=result["coverage_poses"],
                probability=dict(enumerate(e.probability.tolist())), trials=trials)
        return result

    def _collides_true(self, doc: dict, grasps: list[dict]) -> np.ndarray:
        checker = TrueCollision.for_part(self.part, self.gripper,
                                         doc["parameters"]["backoff"],
                                         doc["parameters"]["clearance"])
        frames = np.array([g["T_part_gripper"] for g in grasps], dtype=float).reshape(-1, 4, 4)
        widths = np.array([g["width"] for g in grasps], dtype=float)
        return checker.collides(frames, widths)

    def _execution(self, noisy: bool) -> dict:
        """The simulate() options of a run: the campaign's noise, repeats and tugs, or
        (``noisy`` False) the nominal lift-and-hold test of one trial per grasp."""
        s = self.settings
        common = {"shake": s.shake, "executor": self.options.executor,
                  "seed": self.options.seed, "cache_dir": self.options.cache_dir,
                  "density": self.density, "coacd_threshold": s.coacd_threshold,
                  "progress": self.options.progress}
        if not noisy:
            return {**common, "tug_k": 0.0}
        return {**common, "noise": s.noise, "repeats": s.repeats, "tug_k": s.tug_k,
                "noise_scale": s.noise_scale if s.noise == "plan" else None}

    def _simulate(self, method: str, grasps_path: Path, pose_ids: list[int]) -> list[dict]:
        """The trial rows of the top ``sim_grasps`` grasps of each pose in ``pose_ids`` (the
        most probable pose under each pose model) in ``<method>.trials.jsonl`` (resumed), in
        pose, grasp, repeat order; the top pose's rows join :attr:`trials`."""
        grasps = read_grasps(grasps_path)
        top = dataclasses.replace(grasps, poses=tuple(
            p for p in grasps.poses if p["pose_id"] in pose_ids))
        run = simulate(self.part, top, self.folder / f"{method}.trials.jsonl",
                       max_grasps=self.settings.sim_grasps,
                       **self._execution(self.settings.sim_noise))
        # the log is in completion order, which varies with the workers: sort, so that sums
        # over trials (the calibration) come out the same to the last bit; a log of a run with
        # other pose models may hold other poses' rows
        rows = sorted((r for r in run.rows if r["pose_id"] in pose_ids),
                      key=lambda r: (r["pose_id"], r["grasp_id"], r["repeat"]))
        self.trials.extend((float(r["p_f"]), r["outcome"] == "success") for r in rows
                           if r["outcome"] != "sim_error" and r["pose_id"] == self.top_pose)
        return rows

    # ----------------------------------------------------------------- calibration set

    def calibration_poses(self, doc: dict) -> set[int]:
        """The poses of a plan that get a calibration set: the most probable one and every
        pose with probability >= ``calibration_min_prob`` (if given)."""
        low = self.settings.calibration_min_prob
        return {p["pose_id"] for p in doc["poses"]
                if p["pose_id"] == self.top_pose or (low is not None and p["probability"] >= low)}

    def calibration_package(self, method: str) -> UploadPackage:
        """The package a calibration set of ``method`` is planned and scored on: the first
        label's (the unmasked part's for the baseline)."""
        return self.package(method, None if method == UNMASKED else self.labels[0])

    def calibration_set(self, method: str) -> list[dict]:
        """The calibration set's trial rows of ``method`` (module docstring, step 5), each with
        ``method`` and the comparator scores ``force_closure``, ``epsilon``, ``p_s``
        (:func:`sim.evaluation.comparators.grasp_scores`), ``p_f_exec``, ``p_s_exec`` and
        ``e_s_exec`` (:func:`~sim.evaluation.comparators.execution_scores`) and ``model``, P_S's
        verdict on the trial (:func:`~sim.evaluation.comparators.trial_verdicts`), in pose,
        grasp, repeat order;
        simulated into ``<method>.calibration.trials.jsonl`` (resumed)."""
        s = self.settings
        package = self.calibration_package(method)
        doc, path, seconds = _plan(self.folder, f"{TAU0}.{method}", package, self.gripper,
                                   self.tau0_params(method), self.options)
        timing = self.seconds.setdefault(method, {})
        timing["calibration_plan"] = seconds
        self._chosen[method] = select(read_grasps(path), self.calibration_poses(doc),
                                      s.calibration_per_bin, s.calibration_bins,
                                      self.options.seed, method)
        self._tau0_plans[method] = doc
        self._scores[method] = grasp_scores(package, self.gripper, doc, self._chosen[method],
                                            self.options.seed, method)
        start = time.perf_counter()
        rows = self._set_rows(method, self.folder / f"{method}.calibration.trials.jsonl", {})
        timing["calibration_simulate"] = time.perf_counter() - start
        return rows

    def _set_rows(self, method: str, log: Path, changes: dict) -> list[dict]:
        """The calibration set of ``method`` (:meth:`calibration_set` drew it) simulated into
        ``log`` (resumed) under the campaign's execution with ``changes`` (simulate()
        keywords); its rows, each with ``part``, ``method`` and the comparator scores, in
        pose, grasp, repeat order."""
        chosen = self._chosen[method]
        run = simulate(self.part, chosen, log, **{**self._execution(True), **changes})
        wanted = {(p["pose_id"], g["id"]) for p in chosen.poses for g in p["grasps"]}
        rows = [r for r in run.rows if (r["pose_id"], r["grasp_id"]) in wanted]
        rows.sort(key=lambda r: (r["pose_id"], r["grasp_id"], r["repeat"]))
        scores = self._scores[method]
        executed = self._execution_scores(method, rows)
        verdicts = trial_verdicts(self.calibration_package(method), self.gripper,
                                  self._tau0_plans[method], chosen, rows)
        return [{**r, "part": self.entry.name, "method": method,
                 **scores[(r["pose_id"], r["grasp_id"])],
                 **executed[(r["pose_id"], r["grasp_id"])], "model": verdict}
                for r, verdict in zip(rows, verdicts)]

    def _execution_scores(self, method: str, rows: list[dict]) -> dict:
        """P_F and P_S of the calibration set of ``method`` at the noise its trials ``rows``
        ran with (:func:`sim.evaluation.comparators.execution_scores`; one noise per
        execution), or nothing when there are no rows."""
        if not rows:
            return {}
        return execution_scores(self.calibration_package(method), self.gripper,
                                self._tau0_plans[method], self._chosen[method],
                                rows[0]["noise"], self.options.seed, method)

    def study(self, kind: str, method: str, name: str, changes: dict) -> list[dict]:
        """The calibration set of ``method`` rerun under ``changes`` (a sensitivity point or
        a convergence variant, :mod:`sim.evaluation.sensitivity`) into
        ``<kind>/<method>.<name>.trials.jsonl``; its rows as :meth:`_set_rows`."""
        start = time.perf_counter()
        rows = self._set_rows(method, self.folder / kind / f"{method}.{name}.trials.jsonl",
                              changes)
        timing = self.seconds.setdefault(method, {})
        timing[kind] = timing.get(kind, 0.0) + time.perf_counter() - start
        return rows

    # ----------------------------------------------------------------- Figure 6

    def figure6(self, baseline: dict) -> dict:
        """The privacy-coverage and robustness-coverage series of a nested part (hull)."""
        privacy = [{"gamma": 0.0, "coverage": baseline["coverage_top_pose"]}]
        e = at_tau(self.executable.get(self.top_pose, _empty()), self.settings.tau)
        for k, labels in enumerate(self.labels):
            package = self.package("hull", labels)
            name = "hull" if k == 0 else f"nested-{k + 1}.hull"  # the first is the hull plan
            doc, _, _ = _plan(self.folder, name, package, self.gripper, self.params(),
                              self.options)
            c = coverage_against(pose_arrays(doc).get(self.top_pose, _empty()), e, self.lam)
            privacy.append({"gamma": labels.gamma, "coverage": c["coverage"]})
        package = self.package("hull", self.labels[0])
        doc, _, _ = _plan(self.folder, f"{TAU0}.hull", package, self.gripper,
                          self.tau0_params("hull"), self.options)
        swept = pose_arrays(doc).get(self.top_pose, _empty())
        e0 = self.executable.get(self.top_pose, _empty())
        robustness = []
        for tau in TAUS:
            gamma_tau, exact = plan_at_tau(swept, tau, self.settings.n)
            robustness.append({"tau": tau, "coverage":
                               coverage_against(gamma_tau, e0, self.lam)["coverage"],
                               "exact": exact})
        return {"privacy_coverage": {"part": self.entry.name, "method": "hull",
                                     "points": privacy},
                "robustness_coverage": {"part": self.entry.name, "method": "hull",
                                        "points": robustness}}

    def figure7(self, method: str, coverage: float | None) -> tuple[GraspView, GraspView]:
        """Figure 7 panels, in the top pose on its table: the true part (private faces blue)
        with the top grasps of the unmasked plan, beside the ``method`` package (mask surface
        blue) with the top grasps planned on it."""
        unmasked, planned = self._plans[UNMASKED], self._plans[method]
        package = self.package(method, self.labels[0])
        T = next(p["T_table_part"] for p in planned["poses"] if p["pose_id"] == self.top_pose)
        alpha = "-" if coverage is None else f"{coverage:.2f}"
        left = GraspView.from_grasps(
            self.part.mesh.vertices, self.part.mesh.faces, self.labels[0].private,
            _top_pose_grasps(unmasked, self.top_pose)[:FIGURE7_GRASPS],
            "true part, unmasked plan")
        right = GraspView.from_grasps(
            package.vertices, package.faces, package.roles != ROLE_PUBLIC,
            _top_pose_grasps(planned, self.top_pose)[:FIGURE7_GRASPS],
            f"{method} package, {method} plan, alpha = {alpha}")
        return left.transformed(T), right.transformed(T)


def _empty() -> GraspArrays:
    return GraspArrays(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0), np.zeros(0, np.int64),
                       True)


def evaluate_part(entry: PartEntry, loaded: tuple[Part, list[Labels]], settings: Settings,
                  folder: Path, gripper: ParallelJawGripper, options: RunOptions,
                  studies: tuple = ()) -> PartRun:
    """Every measurement of one campaign part (module docstring), into ``folder``;
    ``loaded`` is :func:`load_entry` of it; ``studies`` the (kind, variable, value, changes)
    of the sensitivity points and convergence variants to run (module docstring, step 6;
    ``changes`` their simulate() keywords)."""
    run = _PartEvaluation(entry, loaded, settings, folder, gripper, options)
    methods = {}
    run.say("unmasked baseline")
    methods[UNMASKED] = run.method(UNMASKED, None)
    for method in settings.methods:
        run.say(f"{method} (gamma = {run.labels[0].gamma:.3f})")
        methods[method] = run.method(method, run.labels[0])
    metrics = {
        "name": entry.name, "file": entry.file, "units": run.part.units,
        **({} if entry.density is None else {"density": entry.density}),
        "gamma": run.labels[0].gamma, "faces": len(run.part.mesh.faces),
        "top_pose": run.top_pose,
        "executable_sample_stability": max(
            (abs(m["coverage_top_pose"] - m["coverage_top_pose_half_sample"])
             for m in methods.values() if m["coverage_top_pose"] is not None), default=0.0),
        "methods": methods,
    }
    if run.estimates:
        metrics["pose_models"] = run.pose_models(methods)
    figure6 = None
    if entry.nested:
        run.say(f"nested study: {len(run.labels)} labels, tau sweep")
        figure6 = run.figure6(methods[UNMASKED])
    calibration_rows = []
    if settings.calibration_per_bin:
        run.say(f"calibration set: {settings.calibration_per_bin} grasps per P_F bin, "
                f"{settings.repeats} trials each")
        for method in (UNMASKED, *settings.methods):
            calibration_rows += run.calibration_set(method)
    study_rows = {}
    for kind, variable, value, changes in studies:
        run.say(f"{kind}: {variable} = {value:g}")
        study_rows[kind, variable, value] = [
            row for method in (UNMASKED, *settings.methods)
            for row in run.study(kind, method, study_name(variable, value), changes)]
    shown = "hull" if "hull" in settings.methods else settings.methods[-1]
    return PartRun(metrics, run.seconds, run.trials, calibration_rows, figure6,
                   run.figure7(shown, methods[shown]["coverage_top_pose"]), shown, study_rows)


def _part_task(say: Callable[[str], None], progress: Callable[[int, int], None] | None,
               settings: Settings, gripper: ParallelJawGripper, options: RunOptions,
               studies: tuple, index: int, count: int, entry: PartEntry,
               loaded: tuple[Part, list[Labels]], folder: Path) -> PartRun:
    """The unit of work of a campaign: part ``index`` of ``count`` (:func:`evaluate_part`),
    with the executor's ``say`` and ``progress`` (:meth:`sim.executor.LocalExecutor.each`)."""
    say(f"[{index + 1}/{count}] {entry.name} ({entry.file})")
    return evaluate_part(entry, loaded, settings, folder, gripper,
                         dataclasses.replace(options, say=say, progress=progress), studies)


# --------------------------------------------------------------------------- the campaign


def _campaign_record(campaign: Campaign, seed: int) -> dict:
    s = campaign.settings
    return {"name": campaign.name, "seed": seed, "n": s.n, "sim_grasps": s.sim_grasps,
            "tau": s.tau, "min_prob": s.min_prob, "metric": s.metric,
            "clearance_margin": s.clearance_margin, "methods": list(s.methods),
            "gripper": s.gripper, "executable_sample": s.executable_sample,
            "shake": s.shake, "density": s.density, "coacd_threshold": s.coacd_threshold,
            "parts": len(campaign.parts)}


def _calibration_record(s: Settings) -> dict:
    """The calibration set's parameters, as metrics.json ``calibration.set`` records them."""
    return {"per_bin": s.calibration_per_bin, "bins": s.calibration_bins,
            "min_prob": s.calibration_min_prob, "noise": s.noise,
            "noise_scale": s.noise_scale if s.noise == "plan" else None,
            "repeats": s.repeats, "tug_k": s.tug_k, "sim_noise": s.sim_noise}


def _sample_check(per_part: list[dict], methods: list[str], settings: Settings) -> dict:
    """Is the executable-set sample large enough? Table I's mean coverage against the first
    half of every E sample beside the one against the whole sample, and the largest
    per-part difference (top pose)."""
    def mean(method: str, key: str) -> float | None:
        values = [p["methods"][method][key] for p in per_part
                  if p["methods"][method][key] is not None]
        return sum(values) / len(values) if values else None

    return {
        "sample": settings.executable_sample,
        "max_abs_difference": max((p["executable_sample_stability"] for p in per_part),
                                  default=0.0),
        "mean_coverage": {m: mean(m, "coverage_top_pose") for m in methods},
        "mean_coverage_half_sample": {m: mean(m, "coverage_top_pose_half_sample")
                                      for m in methods},
    }


def _pose_model_metrics(per_part: list[dict], methods: list[str], settings: Settings) -> dict:
    """metrics.json ``pose_models`` (nothing unless the campaign reports more than the
    quasi-static model): ``models`` (each model's campaign parameters), ``tables`` (Table I
    under each, :func:`pose_model_table`) and ``comparison`` (drops against quasi-static,
    :func:`pose_model_comparison`)."""
    if settings.pose_models == (QUASI_STATIC,):
        return {}
    n, seed, height = settings.drops
    models = {name: {"name": name} if name == QUASI_STATIC else
              {"name": name, "n": n, "seed": seed, "height": height}
              for name in settings.pose_models}
    tables = {name: pose_model_table(per_part, name, methods) for name in models}
    return {"pose_models": {
        "models": models, "tables": tables,
        "comparison": pose_model_comparison(tables, per_part, QUASI_STATIC, "drops",
                                            methods[1:], UNMASKED)}}


def _studies(campaign: Campaign, gripper: ParallelJawGripper, sensitivity: bool,
             convergence: bool) -> tuple:
    """The (kind, variable, value, changes) of the studies asked for, in grid order;
    ``changes`` their simulate() keywords."""
    if (sensitivity or convergence) and not campaign.settings.calibration_per_bin:
        option = "--sensitivity" if sensitivity else "--convergence"
        raise PpgpError(f"{option} reruns the calibration set, and calibration_per_bin is 0: "
                        "give --calibration-per-bin N (N >= 1)")
    points = tuple((SENSITIVITY, v, x, point_changes(v, x, gripper.max_grip_force))
                   for v, x in campaign.sensitivity_grid() if sensitivity)
    return points + tuple((CONVERGENCE, v, x, variant_changes(v, x))
                          for v, x in campaign.convergence_variants() if convergence)


def _study_metrics(campaign: Campaign, gripper: ParallelJawGripper, studies: tuple,
                   baseline: list, rows: dict, seed: int) -> dict:
    """metrics.json ``sensitivity`` and ``convergence`` (None for a study not run)."""
    s = campaign.settings
    methods = [UNMASKED, *s.methods]

    def runs(kind: str) -> list:
        return [(v, x, changes, rows[k, v, x]) for k, v, x, changes in studies if k == kind]

    points, variants = runs(SENSITIVITY), runs(CONVERGENCE)
    return {
        SENSITIVITY: sensitivity_metrics(
            baseline, points, methods, seed, s.calibration_bins,
            {"grip_force": 1.0, "grip_force_n": gripper.max_grip_force,
             "mu": baseline[0]["noise"]["mu"] if baseline else None,  # the plans' mean
             "noise_scale": s.noise_scale if s.noise == "plan" else None}) if points else None,
        CONVERGENCE: convergence_metrics(baseline, variants, methods, seed,
                                         s.calibration_bins) if variants else None}


def evaluate(campaign: Campaign, folder: str | Path, options: RunOptions,
             sensitivity: bool = False, convergence: bool = False) -> dict:
    """Run ``campaign`` into ``folder`` (module docstring); returns the metrics document.
    ``sensitivity`` / ``convergence``: also rerun the calibration set over the campaign's
    sensitivity grid / convergence variants (step 6)."""
    folder = Path(folder)
    settings = campaign.settings
    gripper = load_gripper(settings.gripper)
    studies = _studies(campaign, gripper, sensitivity, convergence)
    # every part and label is checked before any work, so a mistake in the last one does
    # not surface an hour into the campaign
    loaded = [load_entry(entry) for entry in campaign.parts]
    for entry, (part, _) in zip(campaign.parts, loaded):
        for note in part.notes:
            options.say(f"{entry.name}: {note}")
    per_part, timings, trials, calibration_rows = [], [], [], []
    study_rows: dict[tuple, list] = {key[:3]: [] for key in studies}
    privacy, robustness, figure7 = [], [], []
    executor = options.executor or LocalExecutor(options.workers)
    shipped = dataclasses.replace(options, say=_quiet, progress=None, executor=executor,
                                  workers=executor.inner_workers)
    items = [(i, len(campaign.parts), entry, loaded[i], folder / "work" / entry.name)
             for i, entry in enumerate(campaign.parts)]
    runs = in_order(executor.each(_part_task, (settings, gripper, shipped, studies), items,
                                  options.say, options.progress))
    for entry, run in zip(campaign.parts, runs):
        for key, rows in run.studies.items():
            study_rows[key] += rows
        per_part.append(run.metrics)
        timings.append({"name": entry.name, "methods": run.seconds})
        trials.extend(run.trials)
        calibration_rows.extend(run.calibration_rows)
        if run.figure6 is not None:
            privacy.append(run.figure6["privacy_coverage"])
            robustness.append(run.figure6["robustness_coverage"])
        name = f"figure7_{entry.name}.png"
        grasp_views_png(*run.figure7, folder / name, title=entry.name)
        left, right = run.figure7
        figure7.append({"part": entry.name, "file": name, "method": run.figure7_method,
                        "grasps_original": len(left.p_f), "grasps_masked": len(right.p_f)})
    methods = [UNMASKED, *settings.methods]
    table = table1(per_part, methods)
    p_f = np.array([t[0] for t in trials], dtype=float)
    success = np.array([t[1] for t in trials], dtype=bool)
    figures = {"calibration": "calibration.png", "figure7": figure7}
    metrics = {
        "format": METRICS_FORMAT,
        "campaign": _campaign_record(campaign, options.seed),
        "paper_table1": PAPER_TABLE1,
        "table1": table,
        "findings": findings(table),
        "per_part": per_part,
        "figure6": {"privacy_coverage": privacy, "robustness_coverage": robustness},
        "calibration": {"set": _calibration_record(settings), "top_k": calibration(p_f, success),
                        **({"pooled": None, "methods": {}} if not calibration_rows else
                           {**calibration_metrics(calibration_rows, methods, options.seed,
                                                  settings.calibration_bins),
                            "comparators": comparator_metrics(calibration_rows, methods,
                                                              options.seed)})},
        "executable_sample_check": _sample_check(per_part, methods, settings),
        **_pose_model_metrics(per_part, methods, settings),
        **_study_metrics(campaign, gripper, studies, calibration_rows, study_rows,
                         options.seed),
        "figures": figures,
    }
    if calibration_rows:
        reliability_report_png(metrics["calibration"]["pooled"], folder / "calibration.png")
        write_csv_atomic(folder / "calibration_grasps.csv", list(RATE_FIELDS),
                         grasp_rate_rows(calibration_rows))
    else:
        (folder / "calibration_grasps.csv").unlink(missing_ok=True)  # of an earlier run
        reliability_png(metrics["calibration"]["top_k"], folder / "calibration.png")
    if privacy:
        privacy_coverage_png(privacy, folder / "figure6_privacy.png")
        robustness_coverage_png(robustness, folder / "figure6_robustness.png")
        figures.update(figure6_privacy="figure6_privacy.png",
                       figure6_robustness="figure6_robustness.png")
    timing_doc = {"format": TIMINGS_FORMAT, "per_part": timings}
    write_json_atomic(folder / "metrics.json", metrics)
    write_json_atomic(folder / "timings.json", timing_doc)
    write_report(folder, json.loads((folder / "metrics.json").read_text()), timing_doc)
    return metrics
