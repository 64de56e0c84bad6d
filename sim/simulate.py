"""``ppgp simulate``: the planned grasps of grasps.json tried on the TRUE part, one row per trial.

:func:`simulate` runs one physics trial per (stable pose, grasp) of a grasps file: the TRUE
part (the owner's mesh, never the masked one) resting in the pose, the gripper the plan was
made for executing the grasp. Rows go to a JSON Lines trial log (:mod:`sim.trial_log`, which
documents the row format and the resume rule) as trials finish.

Steps:

1. Read and check the grasps file (:func:`read_grasps`: format ``ppgp.grasps/1``, structure,
   finite numbers, rigid transforms) and refuse it unless its ``part_sha256`` is the part's
   (:func:`check_part`).
2. Tasks (:func:`select_tasks`): per pose, the ``max_grasps`` grasps of highest P_F (all by
   default; grasps.json is ranked already, ties keep file order), ``repeats`` tasks per grasp,
   one per ``(pose_id, grasp_id, repeat)``. Each task has its own seed,
   ``SeedSequence([seed, pose_id, grasp_id, repeat]).generate_state(1)[0]``
   (:func:`trial_seed`), and so its own perturbation, so an outcome depends on the task and
   ``--seed`` only, not on the number of workers or the order.
3. Open the trial log, skip the tasks it records (resume).
4. ``collides_true_part`` for every remaining grasp as planned, unperturbed
   (:mod:`sim.true_collision`, python-fcl on the true mesh, vectorised per pose), in the
   parent, before dispatch.
5. The true part body (:func:`sim.body.prepare_part_body`, coacd, cached on disk) is prepared
   in the parent, once; for an executor whose workers may be on other machines (Ray) its
   cache entry's files travel with the trials (:func:`sim.body.ship_body`) and land in each
   machine's cache before its first trial there. The trial settings are the defaults of :class:`sim.trial.TrialSettings`
   with ``shake`` and ``tug_k``, the approach distance and jaw clearance of the plan
   (grasps.json ``parameters.backoff`` and ``clearance``), so the physics approaches and opens
   the gripper exactly as the planner checked it, and the execution noise
   (:func:`sim.perturbation.noise_settings`: none, or the plan's ``parameters.robustness``
   sigmas times ``noise_scale`` and its mean friction, explicit sigmas replacing either). Each pose with trials to run is settled once, in the
   parent (:func:`sim.trial.settle_pose`, a pure function: its own fresh PyBullet scene), and
   every trial of the pose starts from that settled pose (``run_trial(..., settled=)``), so
   a row is the one a trial settling by itself would give.
6. Run the tasks on the ``executor`` (:mod:`sim.executor`): by default ``workers == 1`` in
   this process; otherwise a pool of ``workers`` processes started with ``spawn``
   (``OMP_NUM_THREADS=1`` and friends in each, at most ``2 * workers`` tasks in flight), or
   Ray tasks of a few trials each on a cluster; each trial makes its own PyBullet DIRECT
   client in :func:`sim.trial.run_trial`. A task is small and picklable (the PartBody of
   paths and hashes, the gripper dict, the grasp dict, a 4x4 pose, the settings, a seed, the
   settled pose), and the worker function :func:`run_trial_task` is a module-level pure
   function of it, so a row does not depend on where it ran.
7. Each result becomes a row (:func:`make_row`) appended, flushed and fsynced in the parent.

Everything PyBullet-specific is behind :class:`Physics` (``prepare_part_body``, the settings
type, ``settle_pose``, ``run_trial``), by default from :mod:`sim.body` and :mod:`sim.trial`, imported only when
a simulation runs (so other commands do not load PyBullet); tests pass their own.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections import Counter
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping

import numpy as np

from grippers import ParallelJawGripper
from grippers.errors import GripperError
from planner.errors import PpgpError
from planner.jsonio import dumps, loads_strict
from planner.service.plan import Plan
from planner.validate import (
    check_int,
    check_real,
    is_int as _is_int,
    is_real as _is_number,
    pool_size,
)
from sim.body import (
    DEFAULT_DENSITY,
    DEFAULT_MU,
    DEFAULT_THRESHOLD,
    DEFAULT_TUG_K,
    ShippedBody,
    landed_body,
    ship_body,
)
from sim.executor import LocalExecutor, RayExecutor, WorkerCrashed
from sim.perturbation import NOISE_SIGMAS, noise_settings
from sim.stats import wilson_interval
from sim.trial_log import FORMAT, OUTCOMES, TrialLog
from sim.true_collision import TrueCollision

GRASPS_FORMAT = "ppgp.grasps/1"
MAX_REPEATS = 10000
"""Most trials per grasp a run takes (--repeats)."""
MAX_TUG_K = 1000.0
"""Largest tug force a run takes, in weights of the part (--tug-k)."""
COLLISION_OUTCOMES = ("approach_collision_part", "approach_collision_table")

MAX_GRASPS_BYTES = 1 << 30
_GRASP_VECTORS = ("center", "axis", "approach")
_GRASP_PAIRS = ("contacts", "normals")


# ------------------------------------------------------------------------- the grasps file


@dataclass(frozen=True)
class GraspsFile:
    """A checked grasps file (``ppgp.grasps/1``, written by ``ppgp plan``).

    path : str, the file's path (``<plan>`` or ``<grasps document>`` for one read from memory);
    sha256 : str, of the file's bytes; part_sha256 : str, the part it was planned
    for; method : str, the masking method; gripper : ParallelJawGripper and gripper_dict, its
    JSON form as in the file; backoff, clearance : float (m), the plan's collision parameters;
    robustness : dict or None, the plan's ``parameters.robustness`` (P_F's noise model: ``mu``
    and the ``sigma_*`` of :class:`planner.service.params.RobustnessParams`), None if the
    file records none; metric : str, the plan's ``parameters.metric`` (``"pf"`` for a file
    that records none), which ranks its grasps; poses : tuple of dict ``{pose_id: int, T_table_part: (4, 4) float, grasps: list of the
    file's grasp dicts}`` in file order.
    """

    path: str
    sha256: str
    part_sha256: str
    method: str
    gripper: ParallelJawGripper
    gripper_dict: dict
    backoff: float
    clearance: float
    robustness: dict | None
    metric: str
    poses: tuple


def _show(value: Any) -> str:
    text = json.dumps(value) if isinstance(value, (str, int, float, bool, type(None))) else \
        type(value).__name__
    return text if len(text) <= 60 else text[:57] + "..."


def _array(value: Any, shape: tuple, where: str, fail) -> np.ndarray:
    """A finite float array of the given shape from nested JSON lists, or ``fail``."""
    def ok(v, dims):
        if not dims:
            return _is_number(v)
        return isinstance(v, list) and len(v) == dims[0] and all(ok(x, dims[1:]) for x in v)

    if not ok(value, shape):
        what = (f"a list of {shape[0]}" if len(shape) == 1
                else f"a {' x '.join(map(str, shape))} matrix of")
        fail(f"{where} must be {what} finite numbers")
    return np.asarray(value, dtype=float)


def _rigid(value: Any, where: str, fail) -> np.ndarray:
    T = _array(value, (4, 4), where, fail)
    R = T[:3, :3]
    if (not np.allclose(T[3], [0.0, 0.0, 0.0, 1.0], rtol=0, atol=1e-9)
            or not np.allclose(R @ R.T, np.eye(3), rtol=0, atol=1e-6)
            or np.linalg.det(R) < 0):
        fail(f"{where} must be a rigid transform (rotation and translation, last row 0 0 0 1)")
    return T


def read_grasps(source: str | os.PathLike | Mapping | Plan) -> GraspsFile:
    """Read and check a grasps document; any problem is one PpgpError line naming its source.

    source : the path of a grasps.json, a :class:`planner.service.plan.Plan`, or its document
        as a dict (``Plan.to_dict()``, or ``json.load`` of a grasps.json). A Plan or a dict
        is checked as the canonical text its file would hold (:func:`planner.jsonio.dumps`),
        so ``sha256`` is the hash of that file and the three give the same GraspsFile (up to
        ``path``: the file's path, else ``<plan>`` or ``<grasps document>``).

    Checks: strict JSON (no NaN or Infinity), ``format`` ``ppgp.grasps/1``, ``part_sha256``,
    ``method``, a valid ``gripper``, ``parameters.backoff`` and ``parameters.clearance`` in
    [0, 1] m, and ``poses``: each with an integer ``pose_id`` (unique), a rigid ``T_table_part``
    and ``grasps``, each with an integer ``id`` (unique in its pose), ``width`` >= 0, ``p_f``
    in [0, 1], 3-vectors ``center``, ``axis``, ``approach``, 2 x 3 ``contacts`` and ``normals``,
    and a rigid ``T_part_gripper``, all finite.
    """
    if isinstance(source, Plan):
        label, data = "<plan>", source.to_json().encode("utf-8")
    elif isinstance(source, Mapping):
        label, data = "<grasps document>", _document_bytes(source)
    else:
        label, data = str(source), _file_bytes(Path(source))

    def fail(message: str):
        raise PpgpError(f"grasps file {label}: {message}; make it with 'ppgp plan'")

    try:
        document = loads_strict(data)
    except UnicodeDecodeError:
        fail("it is not UTF-8 text (not a JSON file)")
    except ValueError as err:
        fail(f"it is not valid JSON ({err})")
    if not isinstance(document, dict):
        fail(f"it must hold a JSON object (got {type(document).__name__})")
    if document.get("format") != GRASPS_FORMAT:
        fail(f"'format' must be {GRASPS_FORMAT!r} (got {_show(document.get('format'))})")
    part_sha256 = document.get("part_sha256")
    if not (isinstance(part_sha256, str) and len(part_sha256) == 64
            and all(c in "0123456789abcdef" for c in part_sha256)):
        fail("'part_sha256' must be a 64-digit lower-case hex SHA-256")
    method = document.get("method")
    if not isinstance(method, str) or not method:
        fail("'method' must be the masking method's name")
    gripper_dict = document.get("gripper")
    try:
        gripper = ParallelJawGripper.from_dict(gripper_dict)
    except GripperError as err:
        fail(f"'gripper': {err}")
    parameters = document.get("parameters")
    if not isinstance(parameters, dict):
        fail("'parameters' must be an object (the plan's parameters)")
    for name in ("backoff", "clearance"):
        value = parameters.get(name)
        if not _is_number(value) or not 0.0 <= value <= 1.0:
            fail(f"'parameters.{name}' must be a distance in [0, 1] m (got {_show(value)})")
    robustness = _robustness(parameters.get("robustness"), fail)
    metric = parameters.get("metric", "pf")
    if metric not in ("pf", "ps"):
        fail(f"'parameters.metric' must be \"pf\" or \"ps\" (got {_show(metric)})")
    poses = document.get("poses")
    if not isinstance(poses, list) or not poses:
        fail("'poses' must be a non-empty list")
    checked = []
    seen_poses = set()
    for i, pose in enumerate(poses):
        where = f"poses[{i}]"
        if not isinstance(pose, dict):
            fail(f"{where} must be an object")
        pose_id = pose.get("pose_id")
        if not _is_int(pose_id) or pose_id < 0:
            fail(f"{where}.pose_id must be an integer >= 0 (got {_show(pose_id)})")
        if pose_id in seen_poses:
            fail(f"pose_id {pose_id} appears twice")
        seen_poses.add(pose_id)
        T_table_part = _rigid(pose.get("T_table_part"), f"{where}.T_table_part", fail)
        grasps = pose.get("grasps")
        if not isinstance(grasps, list):
            fail(f"{where}.grasps must be a list")
        seen_grasps = set()
        for j, grasp in enumerate(grasps):
            gwhere = f"pose {pose_id} grasps[{j}]"
            if not isinstance(grasp, dict):
                fail(f"{gwhere} must be an object")
            grasp_id = grasp.get("id")
            if not _is_int(grasp_id) or grasp_id < 0:
                fail(f"{gwhere}.id must be an integer >= 0 (got {_show(grasp_id)})")
            if grasp_id in seen_grasps:
                fail(f"pose {pose_id}: grasp id {grasp_id} appears twice")
            seen_grasps.add(grasp_id)
            width = grasp.get("width")
            if not _is_number(width) or width < 0:
                fail(f"{gwhere}.width must be a finite number >= 0 (got {_show(width)})")
            p_f = grasp.get("p_f")
            if not _is_number(p_f) or not 0.0 <= p_f <= 1.0:
                fail(f"{gwhere}.p_f must be a number in [0, 1] (got {_show(p_f)})")
            p_s = grasp.get("p_s")
            if (p_s is not None or metric == "ps") and (not _is_number(p_s)
                                                        or not 0.0 <= p_s <= 1.0):
                fail(f"{gwhere}.p_s must be a number in [0, 1]"
                     f"{'' if metric == 'ps' else ' or null'} (got {_show(p_s)})")
            if "theta" in grasp and not _is_number(grasp["theta"]):
                fail(f"{gwhere}.theta must be a finite number (got {_show(grasp['theta'])})")
            for name in _GRASP_VECTORS:
                _array(grasp.get(name), (3,), f"{gwhere}.{name}", fail)
            for name in _GRASP_PAIRS:
                _array(grasp.get(name), (2, 3), f"{gwhere}.{name}", fail)
            _rigid(grasp.get("T_part_gripper"), f"{gwhere}.T_part_gripper", fail)
        checked.append({"pose_id": pose_id, "T_table_part": T_table_part, "grasps": grasps})
    return GraspsFile(
        path=label,
        sha256=hashlib.sha256(data).hexdigest(),
        part_sha256=part_sha256,
        method=method,
        gripper=gripper,
        gripper_dict=gripper_dict,
        backoff=float(parameters["backoff"]),
        clearance=float(parameters["clearance"]),
        robustness=robustness,
        metric=metric,
        poses=tuple(checked),
    )


_ROBUSTNESS_NUMBERS = ("mu", "sigma_object_translation", "sigma_object_rotation",
                       "sigma_gripper_translation", "sigma_gripper_rotation", "sigma_mu")


def _robustness(value: Any, fail) -> dict | None:
    """The plan's noise model (``parameters.robustness``) as floats, None if absent."""
    if value is None:
        return None
    if not isinstance(value, dict):
        fail("'parameters.robustness' must be an object (the plan's noise model)")
    for name in _ROBUSTNESS_NUMBERS:
        if not _is_number(value.get(name)) or value[name] < 0:
            fail(f"'parameters.robustness.{name}' must be a finite number >= 0 "
                 f"(got {_show(value.get(name))})")
    return {name: float(value[name]) for name in _ROBUSTNESS_NUMBERS}


def _file_bytes(path: Path) -> bytes:
    """The bytes of a grasps file (PpgpError if it is missing, not a file or too large)."""
    if not path.exists():
        raise PpgpError(f"grasps file {path} not found: give the grasps.json 'ppgp plan' wrote")
    if not path.is_file():
        raise PpgpError(f"grasps file {path} is not a file")
    if path.stat().st_size > MAX_GRASPS_BYTES:
        raise PpgpError(f"grasps file {path}: it is larger than {MAX_GRASPS_BYTES} bytes; "
                        "make it with 'ppgp plan'")
    return path.read_bytes()


def _document_bytes(document: Mapping) -> bytes:
    """The canonical grasps.json bytes of a document given as a dict."""
    try:
        return dumps(document).encode("utf-8")
    except (TypeError, ValueError) as err:
        raise PpgpError(f"grasps document: it cannot be written as JSON ({err}); give the "
                        "document 'ppgp.plan_package' returned (Plan.to_dict())") from None


def check_part(grasps: GraspsFile, part) -> None:
    """Refuse a grasps file planned for another part (its ``part_sha256`` is not the part's)."""
    if grasps.part_sha256 != part.sha256:
        raise PpgpError(
            f"grasps file {grasps.path} was planned for another part (part_sha256 "
            f"{grasps.part_sha256[:12]}...), not for {part.source} (part_sha256 "
            f"{part.sha256[:12]}...): simulate the part the package was made from, with the "
            "same --units")


# ------------------------------------------------------------------------------- the tasks


def trial_seed(seed: int, pose_id: int, grasp_id: int, repeat: int = 0) -> int:
    """The seed of trial (pose_id, grasp_id, repeat) of a run with ``--seed seed``: uint32, as
    int, ``SeedSequence([seed, pose_id, grasp_id, repeat]).generate_state(1)[0]``. SeedSequence
    pads its entropy with zeros, so repeat 0 has the seed a trial had before repeats existed
    (``SeedSequence([seed, pose_id, grasp_id])``)."""
    return int(np.random.SeedSequence([seed, pose_id, grasp_id, repeat]).generate_state(1)[0])


@dataclass(frozen=True)
class TrialTask:
    """One trial to run: small and picklable.

    pose_id, grasp_id, repeat : int; p_f : float; p_s : float or None (the plan's P_S, None
    when it has none); seed : int (:func:`trial_seed`);
    T_table_part : (4, 4) float, the planned stable pose; grasp : dict, the grasp as in
    grasps.json (``T_part_gripper``, ``width``, ``contacts``, ...)
    """

    pose_id: int
    grasp_id: int
    repeat: int
    p_f: float
    p_s: float | None
    seed: int
    T_table_part: np.ndarray = field(repr=False)
    grasp: dict = field(repr=False)

    @property
    def key(self) -> tuple[int, int, int]:
        return (self.pose_id, self.grasp_id, self.repeat)


def select_tasks(grasps: GraspsFile, max_grasps: int | None = None,
                 seed: int = 0, repeats: int = 1) -> list[TrialTask]:
    """Per pose, the ``max_grasps`` grasps of highest metric (the plan's: P_F, or P_S for a
    ``ps`` plan; all if None), in pose and rank order, each ``repeats`` times (repeat 0, 1,
    ..., each with its own seed)."""
    if max_grasps is not None and (not _is_int(max_grasps) or max_grasps < 1):
        raise PpgpError(f"--max-grasps {max_grasps!r}: must be an integer >= 1")
    _check_seed(seed)
    check_int(repeats, "--repeats", "the trials per grasp", 1, MAX_REPEATS, hint="e.g. 5")
    tasks = []
    metric = "p_s" if grasps.metric == "ps" else "p_f"
    for pose in grasps.poses:
        ranked = sorted(pose["grasps"], key=lambda g: -g[metric])  # stable: ties keep file order
        for grasp in ranked[:max_grasps]:
            p_s = grasp.get("p_s")
            for repeat in range(repeats):
                tasks.append(TrialTask(pose["pose_id"], grasp["id"], repeat, float(grasp["p_f"]),
                                       None if p_s is None else float(p_s),
                                       trial_seed(seed, pose["pose_id"], grasp["id"], repeat),
                                       pose["T_table_part"], grasp))
    return tasks


def _check_seed(seed) -> None:
    if not _is_int(seed) or seed < 0:
        raise PpgpError(f"--seed {seed!r}: the seed must be an integer >= 0")


def true_collision_flags(part, grasps: GraspsFile,
                         tasks: Iterable[TrialTask]) -> dict[tuple[int, int], bool]:
    """``collides_true_part`` of each task's planned (unperturbed) grasp, by
    ``(pose_id, grasp_id)``, checked per pose in one vectorised call."""
    checker = TrueCollision.for_part(part, grasps.gripper, grasps.backoff, grasps.clearance)
    by_pose: dict[int, dict[int, dict]] = {}
    for task in tasks:
        by_pose.setdefault(task.pose_id, {})[task.grasp_id] = task.grasp
    flags = {}
    for pose_id, pose_grasps in by_pose.items():
        frames = np.array([g["T_part_gripper"] for g in pose_grasps.values()], dtype=float)
        widths = np.array([g["width"] for g in pose_grasps.values()], dtype=float)
        collides = checker.collides(frames, widths)
        flags.update({(pose_id, grasp_id): bool(c)
                      for grasp_id, c in zip(pose_grasps, collides)})
    return flags


# ----------------------------------------------------------------------------- the physics


@dataclass(frozen=True)
class Physics:
    """The physics a simulation runs (module-level callables, so they pickle by reference).

    prepare_part_body : (part, cache_dir=, density=, threshold=) -> PartBody (small,
        picklable; ``threshold`` is the coacd concavity threshold)
    settings : (shake=, approach_distance=, clearance=, tug_k=, mu=, and the five noise
        sigmas of :data:`sim.perturbation.NOISE_SIGMAS`) -> TrialSettings; the approach
        distance and jaw clearance are the plan's ``backoff`` and ``clearance``
    settle_pose : (body, T_table_part, settings) -> settled pose (small, picklable)
    run_trial : (body, gripper, pose_id, T_table_part, grasp, settings, seed, settled=)
        -> dict row
    """

    prepare_part_body: Callable
    settings: Callable
    settle_pose: Callable
    run_trial: Callable


def default_physics() -> Physics:
    """The PyBullet harness of :mod:`sim.body` and :mod:`sim.trial` (imported on first use)."""
    from sim.body import prepare_part_body
    from sim.trial import TrialSettings, run_trial, settle_pose

    return Physics(prepare_part_body, TrialSettings, settle_pose, run_trial)


def run_trial_task(run_trial: Callable, body, gripper: dict, settings, task: TrialTask,
                   settled) -> dict:
    """What a worker runs for one task: the physics trial's row (a pure function of its inputs).

    body : the PartBody, or a :class:`sim.body.ShippedBody` (an executor whose workers may be
        on other machines: landed in this machine's cache first)
    settled : the task's pose settled by ``Physics.settle_pose``
    """
    if isinstance(body, ShippedBody):  # on a machine whose cache may lack it
        body = landed_body(body)
    return run_trial(body, gripper, task.pose_id, task.T_table_part, task.grasp, settings,
                     task.seed, settled=settled)


# ------------------------------------------------------------------------------ the rows


def make_row(part, grasps: GraspsFile, task: TrialTask, collides: bool, result: dict,
             run: dict) -> dict:
    """The trial log row of one trial (keys: :mod:`sim.trial_log`).

    result : the physics trial's dict (must have a valid ``outcome``); run : ``run_seed``,
    ``shake``, ``density``, ``coacd_threshold``, ``noise``, ``repeats``, ``tug_k``.
    """
    if not isinstance(result, dict) or result.get("outcome") not in OUTCOMES:
        outcome = result.get("outcome") if isinstance(result, dict) else result
        raise RuntimeError(f"run_trial returned no valid outcome for trial {task.key}: "
                           f"{outcome!r} (expected one of {', '.join(OUTCOMES)})")
    row = {
        "format": FORMAT,
        "part": part.name,
        "part_sha256": part.sha256,
        "grasps_sha256": grasps.sha256,
        "method": grasps.method,
        "pose_id": task.pose_id,
        "grasp_id": task.grasp_id,
        "repeat": task.repeat,
        "p_f": task.p_f,
        **({} if task.p_s is None else {"p_s": task.p_s}),
        "outcome": result["outcome"],
        "collides_true_part": bool(collides),
    }
    reserved = set(row) | {"seed"} | set(run)
    row.update({k: v for k, v in result.items() if k not in reserved})
    row["seed"] = task.seed
    row.update(run)
    return row


@dataclass
class SimulationRun:
    """What :func:`simulate` did.

    output : Path; rows : list of dict, every row now in the log (file order); tasks : int,
    trials selected; resumed : int, of those already in the log; recorded : int, rows written
    now; dropped_bytes : int, of a torn last line removed (0 if none)
    """

    output: Path
    rows: list
    tasks: int
    resumed: int
    recorded: int
    dropped_bytes: int


def _settle_or_none(physics: Physics, body, T_table_part, settings) -> dict | None:
    """The pose settled once for all its trials, or None if the physics failed: each trial
    then settles for itself inside its own guard and records ``sim_error``, as a trial does."""
    try:
        return physics.settle_pose(body, T_table_part, settings)
    except PpgpError:
        raise
    except Exception:  # noqa: BLE001  (the trials record the failure, one row each)
        return None


def simulate(part, grasps: GraspsFile | Plan | Mapping | str | os.PathLike,
             output: str | os.PathLike, *,
             max_grasps: int | None = None, shake: bool = False, workers: int = 1,
             seed: int = 0, cache_dir: str | os.PathLike | None = None,
             density: float = DEFAULT_DENSITY, physics: Physics | None = None,
             progress: Callable[[int, int], None] | None = None,
             say: Callable[[str], None] | None = None,
             coacd_threshold: float = DEFAULT_THRESHOLD, noise: str = "none",
             noise_scale: float | None = None, sigmas: Mapping | None = None,
             repeats: int = 1, tug_k: float = DEFAULT_TUG_K, mu: float | None = None,
             grip_force: float | None = None,
             settings_changes: Mapping | None = None,
             executor: LocalExecutor | RayExecutor | None = None) -> SimulationRun:
    """Simulate the grasps of ``grasps`` on the TRUE ``part``, appending rows to ``output``.

    part : planner.owner.part.Part, the true part (its sha256 must be the grasps file's)
    grasps : GraspsFile, or anything :func:`read_grasps` reads (a path, a Plan, a document)
    output : the trial log (resumed if it exists, see :mod:`sim.trial_log`)
    max_grasps : int >= 1 or None, top grasps per pose by the plan's metric (None: all)
    shake : the optional shake tier of each trial
    workers : int >= 1, processes (1: in this process); rows do not depend on it
    seed : int >= 0, the run seed every trial seed derives from
    cache_dir, density : the part body's coacd cache folder and density (kg/m^3)
    physics : Physics (default :func:`default_physics`)
    progress : optional callback(trials_done_now, trials_to_do), called with 0 first
    say : optional callback for messages to the user
    coacd_threshold : the part body's coacd concavity threshold in (0, 1]
        (:data:`sim.body.DEFAULT_THRESHOLD`); recorded in every row and part of the run's
        identity, like ``density``
    noise : ``"none"`` (each trial executes the planned grasp exactly) or ``"plan"`` (under
        the noise model grasps.json records, ``parameters.robustness``: gripper pose, friction,
        and the resting part's in-plane pose; :mod:`sim.perturbation`)
    noise_scale : float >= 0 multiplying the plan's sigmas (only with ``"plan"``; None: 1)
    sigmas : optional explicit sigmas replacing the mode's (keys of
        :data:`sim.perturbation.NOISE_SIGMAS`, values in m, rad, or 1 for ``mu_sigma``)
    repeats : int >= 1, trials per grasp, each with its own seed and perturbation
    tug_k : float >= 0, the tug force in part weights after the hold (0: no tugs)
    mu : float > 0 or None, the part's mean friction coefficient, replacing the noise mode's
        (the plan's ``mu`` with ``"plan"``, :data:`sim.body.DEFAULT_MU` with ``"none"``)
    grip_force : float > 0 or None, N: the ``max_grip_force`` of the gripper that executes
        the grasps (None: the plan's gripper as it is)
    settings_changes : optional :class:`sim.trial.TrialSettings` fields replacing the harness
        defaults (e.g. ``time_step``, ``solver_iterations``); not those set by the options
        above (``shake``, ``tug_k``, ``mu``, the noise sigmas) nor by the plan
        (``approach_distance``, ``clearance``)
    executor : where the trials run (:mod:`sim.executor`; None: ``LocalExecutor(workers)``,
        and ``workers`` is ignored when one is given); rows do not depend on it

    The run's identity (a resumed log must share it) is the part, the grasps file, ``seed``,
    ``shake``, ``density``, ``coacd_threshold``, the resolved noise (``noise`` in every row:
    the five sigmas and the mean friction), ``repeats`` and ``tug_k``, and when given
    ``grip_force`` and ``settings_changes`` (rows then record them as ``grip_force`` and
    ``settings``; rows of a run without them have neither key).

    With ``workers > 1`` the pool uses the spawn start method, which imports the caller's
    main module again in each worker: a script calling this must do so under
    ``if __name__ == "__main__":``.

    Raises PpgpError for a user mistake (another part's grasps, a log of another run, bad
    options) and WorkerCrashed if a worker process died (the rows written are kept).
    """
    say = say or (lambda message: None)
    if not isinstance(grasps, GraspsFile):
        grasps = read_grasps(grasps)
    pool_size(workers, 1)  # refuse a bad count before the work
    check_real(density, "--density", "the density in kg/m^3", 0.0, low_open=True,
               hint=f"e.g. {DEFAULT_DENSITY:g}")
    check_real(coacd_threshold, "--coacd-threshold", "the coacd threshold", 0.0, 1.0,
               low_open=True, hint=f"e.g. {DEFAULT_THRESHOLD:g}")
    check_real(tug_k, "--tug-k", "the tug force in weights of the part", 0.0, MAX_TUG_K,
               hint="0 for no tugs, e.g. 2")
    noise_fields = noise_settings(noise, grasps.robustness, DEFAULT_MU, noise_scale,
                                  dict(sigmas or {}))
    if mu is not None:
        noise_fields["mu"] = check_real(mu, "--mu", "the mean friction coefficient", 0.0,
                                        low_open=True, hint="e.g. 0.5")
    changes = _settings_changes(settings_changes)
    gripper_dict = grasps.gripper_dict
    if grip_force is not None:
        gripper_dict = {**gripper_dict, "max_grip_force": check_real(
            grip_force, "--grip-force", "the grip force per finger in N", 0.0, low_open=True)}
        try:  # within the gripper model's limits
            ParallelJawGripper.from_dict(gripper_dict)
        except GripperError as err:
            raise PpgpError(f"--grip-force {grip_force!r}: {err}") from None
    check_part(grasps, part)
    tasks = select_tasks(grasps, max_grasps, seed, repeats)
    run = {"run_seed": seed, "shake": bool(shake), "density": float(density),
           "coacd_threshold": float(coacd_threshold), "noise": noise_fields,
           "repeats": int(repeats), "tug_k": float(tug_k)}
    if grip_force is not None:
        run["grip_force"] = float(gripper_dict["max_grip_force"])
    if changes:
        run["settings"] = changes
    identity = {"part_sha256": part.sha256, "grasps_sha256": grasps.sha256, **run}
    with TrialLog(output, identity, say=say) as log:
        todo = [t for t in tasks if t.key not in log.keys]
        resumed = len(tasks) - len(todo)
        if resumed:
            say(f"{output}: {resumed} of {len(tasks)} trials already recorded, "
                f"{len(todo)} to run")
        if progress:
            progress(0, len(todo))
        if todo:
            physics = physics or default_physics()
            flags = true_collision_flags(part, grasps, todo)
            body = physics.prepare_part_body(part, cache_dir=cache_dir, density=float(density),
                                             threshold=float(coacd_threshold))
            settings = physics.settings(shake=bool(shake), approach_distance=grasps.backoff,
                                        clearance=grasps.clearance, tug_k=float(tug_k),
                                        **noise_fields, **changes)
            settled = {pose_id: _settle_or_none(physics, body, T_table_part, settings)
                       for pose_id, T_table_part in
                       {t.pose_id: t.T_table_part for t in todo}.items()}
            executor = executor or LocalExecutor(workers)
            args = (physics.run_trial, ship_body(body) if executor.ships else body,
                    gripper_dict, settings)
            items = [(task, settled[task.pose_id]) for task in todo]
            try:
                for index, result in executor.map(run_trial_task, args, items):
                    task = todo[index]
                    log.append(make_row(part, grasps, task, flags[task.key[:2]], result, run))
                    if progress:
                        progress(1, len(todo))
            except WorkerCrashed as err:
                lost = sorted(todo[i].key for i in err.lost or ())
                shown = ", ".join(f"(pose {p}, grasp {g}, repeat {r})" for p, g, r in lost[:4])
                raise WorkerCrashed(
                    f"{err} while running one of the trials {shown}"
                    f"{' ...' if len(lost) > 4 else ''}", err.lost) from None
        return SimulationRun(Path(output), list(log.rows), len(tasks), resumed, len(todo),
                             log.dropped_bytes)


SET_BY_OPTIONS = ("shake", "tug_k", "mu", "approach_distance", "clearance",
                  *NOISE_SIGMAS)
"""TrialSettings fields :func:`simulate` sets from its options and the plan, which
``settings_changes`` may not name."""


def _settings_changes(changes: Mapping | None) -> dict:
    """``settings_changes`` checked (field names of TrialSettings, not :data:`SET_BY_OPTIONS`,
    numbers; the values themselves are checked by TrialSettings), in name order."""
    from sim.trial import TrialSettings  # imported on use: the module loads PyBullet

    known = {f.name for f in fields(TrialSettings)} - set(SET_BY_OPTIONS)
    checked = {}
    for name in sorted(changes or {}):
        value = changes[name]
        if name not in known:
            raise PpgpError(f"trial setting {name!r} cannot be changed here: give one of "
                            f"{', '.join(sorted(known))}")
        if not (_is_int(value) or _is_number(value)):
            raise PpgpError(f"trial setting {name} = {_show(value)}: give a number")
        checked[name] = value
    TrialSettings(**checked)  # each value in its range (one line naming it)
    return checked


# ----------------------------------------------------------------------------- summary


def summary_of(rows: Iterable[dict]) -> dict:
    """Counts over some rows: ``trials``, ``success``, ``success_rate``,
    ``approach_collision_part``, ``approach_collision_table``, ``collides_true_part`` and
    ``outcomes`` (count per outcome that occurred, in :data:`OUTCOMES` order)."""
    rows = list(rows)
    outcomes = Counter(r["outcome"] for r in rows)
    return {
        "trials": len(rows),
        "success": outcomes["success"],
        "success_rate": outcomes["success"] / len(rows) if rows else 0.0,
        "approach_collision_part": outcomes["approach_collision_part"],
        "approach_collision_table": outcomes["approach_collision_table"],
        "collides_true_part": sum(bool(r.get("collides_true_part")) for r in rows),
        "outcomes": {name: outcomes[name] for name in OUTCOMES if outcomes[name]},
    }


def summarize(rows: Iterable[dict]) -> list[dict]:
    """Per pose, in pose_id order: ``{"pose_id": ..., **summary_of(the pose's rows)}``."""
    by_pose: dict[int, list[dict]] = {}
    for row in rows:
        by_pose.setdefault(row["pose_id"], []).append(row)
    return [{"pose_id": pose_id, **summary_of(by_pose[pose_id])} for pose_id in sorted(by_pose)]


def grasp_rates(rows: Iterable[dict]) -> list[dict]:
    """Per grasp, in (pose_id, grasp_id) order: ``pose_id``, ``grasp_id``, ``p_f``, ``trials``
    (its rows but ``sim_error``), ``successes``, ``rate`` (successes / trials, None if no
    trials) and ``low``, ``high``: its Wilson 95 % interval (:func:`sim.stats.wilson_interval`;
    None if no trials)."""
    by_grasp: dict[tuple[int, int], list[dict]] = {}
    for row in rows:
        by_grasp.setdefault((row["pose_id"], row["grasp_id"]), []).append(row)
    rates = []
    for (pose_id, grasp_id), grasp_rows in sorted(by_grasp.items()):
        counted = [r for r in grasp_rows if r["outcome"] != "sim_error"]
        k = sum(r["outcome"] == "success" for r in counted)
        low, high = (float(v) for v in wilson_interval(k, len(counted))) if counted else (None,
                                                                                        None)
        rates.append({"pose_id": pose_id, "grasp_id": grasp_id, "p_f": grasp_rows[0]["p_f"],
                      "trials": len(counted), "successes": k,
                      "rate": k / len(counted) if counted else None, "low": low, "high": high})
    return rates
