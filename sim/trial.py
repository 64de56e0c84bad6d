"""One simulated grasp trial on the TRUE part, and the stable-pose placement it starts from.

:func:`run_trial` is a pure function of (part body, gripper, pose, grasp, settings, seed) to
one JSON-ready row. Every call rebuilds the scene from scratch (``resetSimulation`` on this
process's :class:`sim.world.World`, then plane, part, gripper) and never uses
saveState/restoreState, so the same inputs give the same row (bitwise, every key but
``wall_time``) in any process and in any order of trials. Keeping the bodies loaded and
resetting their poses, velocities, joints, friction and contacts, or restoring a state saved
after the build, was measured not to: a reset part keeps rigid-body state that PyBullet's reset
calls do not set, and 78 of 80 rows changed (docs/benchmarks.md, "Trials"). The
settling (step 1) depends on the pose only: :func:`settle_pose` computes it in a scene of its
own, a runner does so once per pose and passes it to every trial of the pose (``settled=``),
and a trial given none settles first itself, with the same result.

Trial, in order
---------------
1. Settle (:func:`settle_pose`). The part (coacd URDF, :mod:`sim.body`) is placed at
   ``T_table_part`` on the static plane z = 0, shifted along z so that it just touches the
   plane (coacd's pieces and PyBullet's collision margin differ from the mesh by about a
   millimetre), and stepped until at rest: speed < ``rest_speed`` and spin < ``rest_spin`` for
   ``rest_time`` in a row, after at least ``settle_min_time``, within ``settle_time``.
   ``moved`` is how far the centre of mass went from the touching placement, ``turned`` the
   rotation angle between the two. Rule:

   - never at rest within ``settle_time`` (it rolls or rocks on): outcome ``unstable_pose``,
     the grasp is not run;
   - at rest, but ``moved > unstable_moved`` (1 cm) or ``turned > unstable_turned``
     (10 degrees): ``unstable = True`` and the grasp runs from the settled pose, its outcome
     the normal one;
   - otherwise ``unstable = False``.

2. Carry the grasp by the settled pose: ``T_world_gripper = T_rest @ T_part_gripper``, under
   the trial's perturbation (:mod:`sim.perturbation`, drawn from the seed with the settings'
   noise sigmas; none by default): ``T_part_gripper`` perturbed (gripper dx, dr), the part
   resting at ``T_rest`` moved in the table plane and turned about the table normal (object
   dx, dy, dyaw; never tilted) while the gripper is still carried by ``T_rest``, and the part's
   friction coefficient drawn (``mu``). :func:`pregrasp_scene` builds this scene.
3. Pre-grasp: the gripper (:mod:`sim.gripper_body`) is loaded ``approach_distance`` (0.10 m,
   the planner's collision back-off) behind the grasp pose along -approach, in a fresh scene
   with the part at its settled pose (at rest), the fingers open at
   ``min(width + clearance, max_opening)`` (the planner's opening, clearance 0.01 m).
   ``penetration_pregrasp`` is the deepest gripper-part or gripper-table penetration there
   (``getClosestPoints``: a what-if query, negative distance = penetration); deeper than
   ``collision_depth`` is an approach collision at once (with the deeper body).
4. Approach: the palm target moves in a straight line to the grasp pose at
   ``approach_speed`` (0.5 m/s), then ``approach_dwell`` (0.05 s) lets the palm catch up.
   The stretch of the line where the gripper stays farther than ``approach_lead`` (0.02 m)
   from part and table (their closest distance at the pre-grasp pose, less the distance
   travelled) is not stepped: nothing can touch there, so the gripper is put where the target
   is at its end, moving at the approach speed, and the steps start from there.
   After every step the gripper's contact points with the part and with the table are read
   (``getContactPoints``, refreshed by the step; PyBullet may list points that do not touch
   yet, so only a point deeper than ``collision_depth`` (0.5 mm) or pushing with more than
   ``collision_force`` (5 N) counts: a graze is not a collision, a shove is). The first
   counted contact ends the trial: ``approach_collision_part`` or ``approach_collision_table``
   (both in one step: the deeper). An approach that leaves the part moved by more than
   ``approach_nudge`` (2 mm) or turned by more than ``approach_nudge_angle`` (2 degrees) from
   its settled pose is ``approach_collision_part`` too.
5. Close: the fingers close at ``max_finger_speed`` (position control) until both touch the
   part, or they stall (``stall_speed``, ``stall_steps``), or ``close_time`` (0.6 s) passes; then they squeeze with the gripper's
   ``max_grip_force`` per finger (a joint force while both touch, raised over
   ``squeeze_ramp`` 0.1 s) for ``squeeze_time`` (0.2 s). ``missed`` if a finger then has no
   contact with the part (``contact_distance``, 0.2 mm).
6. Lift ``lift_distance`` (0.10 m) in ``lift_time`` (0.4 s, smooth-step profile), hold
   ``hold_time`` (1 s), then if ``shake``: the palm target offset by
   ``shake_amplitude * sin(2 pi shake_frequency t)`` (0.02 m, 2 Hz) along world x and z at
   once for ``shake_time`` (1 s; peak acceleration 3.2 m/s^2 per axis). While the bounding
   boxes of the part and of the gripper's links are all more than ``table_clearance``
   (0.01 m) above the table, the table is taken out of the world (and put back, the same,
   when one comes lower): PyBullet otherwise tests every coacd piece against the infinite
   plane in every step, and nothing within reach of one step is lost (1 cm in a step is
   2.4 m/s). The table is removed as a body, which keeps the finger-part contacts and their
   friction anchors. Every ``check_every`` (12) steps the finger-part contacts are read;
   none at ``lost_checks`` (2) checks in a row ends the trial early as dropped.
7. Tugs (GraspDataGen's test; when ``tug_k > 0``, default 2): if the part is held (both
   fingers touch it and it rose by ``success_fraction`` of the lift), a force of
   ``tug_k * m * g`` pulls its centre of mass for ``tug_time`` (0.5 s) in each of
   :func:`tug_directions` (+z, then ``tug_angle`` 30 degrees off +z toward +x, -x, +y, -y of
   the world), one after the other, gravity still on and the palm target still; the contact
   checks go on.
8. Outcome: held at the end (both fingers touch the part and its centre of mass rose by at
   least ``success_fraction`` (0.5) of the lift; a part that swings or slides in the grasp but
   stays held is lifted) and, with tugs, its centre of mass moved at most ``slip_limit``
   (5 mm) in the gripper frame from the end of the lift to the end (``slip_hold``):
   ``success``; held but moved more: ``slipped``; not held: ``dropped_in_tug`` if it was
   lost while tugged, else ``dropped_in_lift`` (lift, hold or shake). With ``tug_k`` 0 there
   are no tugs and no slip test: the trial is step for step the lift-and-hold test of before
   (``dropped_in_lift`` is what was ``dropped``). ``sim_error`` if PyBullet raised or
   returned a non-finite state (``error`` holds the message).

Row (JSON-ready; the runner adds part, pose and grasp identifiers of its own)
-------------------------------------------------------------------------------
``pose_id``, ``grasp_id`` (the grasp's ``id``), ``seed``, ``outcome`` (one of
:data:`OUTCOMES`), ``unstable`` (bool), ``settle_moved`` (m), ``settle_turned`` (rad),
``penetration_pregrasp`` (m), ``approach_depth`` (m, deepest approach penetration seen, 0 if
none), ``approach_force`` (N, largest approach contact force seen), ``closed_opening`` (m,
after squeezing; None if not reached), ``final_opening`` (m, at the end), ``lift_height`` (m
the part's centre of mass rose from the settled pose to the end), ``slip`` (m, how far the
part's centre of mass moved in the gripper frame from the squeeze to the end; None if not
lifted), ``contacts_end`` (finger-part contact points at the end), ``steps`` (simulation steps),
``error`` (None or a message), the drawn perturbation (``gripper_dx`` (3,) m, ``gripper_dr``
(3,) rad, part frame; ``object_dx``, ``object_dy`` m, ``object_dyaw`` rad; ``mu``, the part's
friction in this trial), ``slip_hold`` (m, from the end of the lift to the end; None if the
lift was not completed), ``wall_time`` (s; the only key that differs between identical runs).

Clients: each process's one PyBullet world (:func:`sim.world.process_world`, a DIRECT client
created on first use inside the process), emptied at every trial. Nothing is created at
import, so spawn-started workers are safe; the inputs (:class:`~sim.body.PartBody`, gripper
dict, grasp dict, settings) are small and picklable.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import asdict, dataclass

import numpy as np

from grippers import ParallelJawGripper
from planner.errors import PpgpError
from planner.validate import check_bool, check_int, check_real
from sim.body import DEFAULT_MU, DEFAULT_TUG_K, PartBody, matrix_to_quaternion
from sim.gripper_body import (
    DEFAULT_FLIGHT_SPEED,
    DEFAULT_GEAR_FORCE,
    DEFAULT_PALM_FORCE,
    GripperBody,
    finger_drive,
    gripper_urdf_path,
)
from sim.perturbation import Perturbation, draw
from sim.world import World, process_world

TUG_DIRECTIONS = 5
"""Tugs per trial: +z, then tilted toward +x, -x, +y, -y (:func:`tug_directions`)."""

@dataclass(frozen=True)
class TrialSettings:
    """Settings of a trial (SI units); the defaults are the documented harness settings.

    Physics: ``time_step`` 1/240 s, ``solver_iterations`` 50, ``mu`` 0.5 (the part's
    coefficient; fingers and table carry 1.0, so it is the effective one), ``table_friction``
    1.0, ``table_rolling`` 0.001 m (rolling resistance of the part on the table, set on the
    table only since Bullet combines rolling friction as ``rf_a * mu_b + mu_a * rf_b``, so the
    finger contacts get none; without it a shaft's hull, its edges rounded by PyBullet's 1 mm
    collision margin, rolls off its stable facet and never stops).

    Settling: ``settle_time`` 2.0 s (limit), ``settle_min_time`` 0.1 s, at rest when speed <
    ``rest_speed`` 0.005 m/s and spin < ``rest_spin`` 0.05 rad/s for ``rest_time`` 0.05 s;
    unstable when ``moved > unstable_moved`` 0.01 m or ``turned > unstable_turned`` 10 deg.

    Approach: ``approach_distance`` 0.10 m (the planner's back-off), ``approach_speed``
    0.5 m/s, ``approach_dwell`` 0.05 s, ``approach_lead`` 0.02 m (the last stretch of free
    travel that is stepped), ``clearance`` 0.01 m (jaw opening beyond the width, as
    the planner), a contact is a collision when deeper than ``collision_depth`` 0.0005 m or
    pushing with more than ``collision_force`` 5.0 N (grazing contacts measured 1.0-1.6 N,
    shoves 100-500 N); so is an approach that left the part moved by more than
    ``approach_nudge`` 0.002 m or turned by more than ``approach_nudge_angle`` 2 degrees.

    Grasp: ``close_time`` 0.6 s (limit of the closing motion), ``squeeze_time`` 0.2 s,
    ``squeeze_ramp`` 0.1 s, ``contact_distance`` 0.0002 m (a finger-part point counts as
    touching up to this distance); ``lift_distance`` 0.10 m in ``lift_time`` 0.4 s,
    ``hold_time`` 1.0 s; ``shake`` False (``shake_amplitude`` 0.02 m, ``shake_frequency``
    2 Hz, ``shake_time`` 1.0 s); ``table_clearance`` 0.01 m (with part and gripper
    above it during lift and hold, the table is out of the world); ``success_fraction`` 0.5; ``check_every`` 12 steps.

    Gripper drive: ``palm_force`` 300 N, ``gear_force`` 1000 N, ``flight_speed`` 5 m/s
    (sets the fingers' drive mass, :func:`sim.gripper_body.drive_mass`).

    Execution noise (:mod:`sim.perturbation`, drawn from the trial's seed):
    ``gripper_translation_sigma`` m and ``gripper_rotation_sigma`` rad on ``T_part_gripper``,
    ``object_translation_sigma`` m (table x and y) and ``object_rotation_sigma`` rad (about the
    table normal) on the resting part, ``mu_sigma`` on the part's friction ``mu``; all 0 by
    default (the nominal grasp; the seed then changes nothing).

    Tug test (after the hold, and the shake if on): ``tug_k`` (2) times the part's weight
    pulls its centre of mass for ``tug_time`` 0.5 s in each of five world directions, +z and
    ``tug_angle`` 30 degrees off +z toward +x, -x, +y and -y, the gripper holding still; a part
    whose centre of mass moved more than ``slip_limit`` 0.005 m in the gripper frame from the
    end of the lift to the end is ``slipped``. ``tug_k`` 0: no tugs and no slip test.

    World and stopping rules: ``gravity`` 9.81 m/s^2 along -z; the closing motion stalls when
    both fingers move slower than ``stall_speed`` (0.1) times ``max_finger_speed`` for
    ``stall_steps`` (3) steps in a row (and at least that many steps after it began); the
    lift ends early as ``dropped`` after ``lost_checks`` (2) finger-part checks in a row find
    no contact.
    """

    time_step: float = 1.0 / 240.0
    solver_iterations: int = 50
    mu: float = DEFAULT_MU
    table_friction: float = 1.0
    table_rolling: float = 0.001
    settle_time: float = 2.0
    settle_min_time: float = 0.1
    rest_speed: float = 0.005
    rest_spin: float = 0.05
    rest_time: float = 0.05
    unstable_moved: float = 0.01
    unstable_turned: float = math.radians(10.0)
    approach_distance: float = 0.10
    approach_speed: float = 0.5
    approach_dwell: float = 0.05
    approach_lead: float = 0.02
    clearance: float = 0.01
    collision_depth: float = 0.0005
    collision_force: float = 5.0
    approach_nudge: float = 0.002
    approach_nudge_angle: float = math.radians(2.0)
    close_time: float = 0.6
    squeeze_time: float = 0.2
    squeeze_ramp: float = 0.1
    contact_distance: float = 0.0002
    lift_distance: float = 0.10
    lift_time: float = 0.4
    hold_time: float = 1.0
    shake: bool = False
    shake_amplitude: float = 0.02
    shake_frequency: float = 2.0
    shake_time: float = 1.0
    table_clearance: float = 0.01
    success_fraction: float = 0.5
    check_every: int = 12
    palm_force: float = DEFAULT_PALM_FORCE
    gear_force: float = DEFAULT_GEAR_FORCE
    flight_speed: float = DEFAULT_FLIGHT_SPEED
    gripper_translation_sigma: float = 0.0
    gripper_rotation_sigma: float = 0.0
    object_translation_sigma: float = 0.0
    object_rotation_sigma: float = 0.0
    mu_sigma: float = 0.0
    tug_k: float = DEFAULT_TUG_K
    tug_time: float = 0.5
    tug_angle: float = math.radians(30.0)
    slip_limit: float = 0.005
    gravity: float = 9.81
    stall_speed: float = 0.1
    stall_steps: int = 3
    lost_checks: int = 2

    def __post_init__(self) -> None:
        for name, value in asdict(self).items():
            option = f"trial setting {name}"
            if name == "shake":
                check_bool(value, "--shake")
            elif name in _INTEGER_SETTINGS:
                check_int(value, option, "a count", low=1)
            elif name == "success_fraction":
                check_real(value, option, "a fraction", 0.0, 1.0, low_open=True)
            elif name in _POSITIVE_SETTINGS:
                check_real(value, option, "a value", 0.0, low_open=True)
            else:
                check_real(value, option, "a value", 0.0)

    def to_dict(self) -> dict:
        """The settings as a JSON-ready dict (to record next to trial rows)."""
        return asdict(self)

    def steps(self, seconds: float) -> int:
        """Number of time steps covering ``seconds`` (at least 1)."""
        return max(1, math.ceil(seconds / self.time_step - 1e-9))


_INTEGER_SETTINGS = ("solver_iterations", "check_every", "stall_steps", "lost_checks")
_POSITIVE_SETTINGS = ("time_step", "mu", "settle_time", "approach_speed", "close_time",
                      "lift_time", "palm_force", "gear_force", "flight_speed", "gravity",
                      "stall_speed", "tug_time", "slip_limit")


# ------------------------------------------------------------------------------ the scene

def _new_scene(settings: TrialSettings) -> tuple[World, int]:
    """This process's world, emptied, with the table; (world, plane id)."""
    world = process_world()
    world.reset(settings.time_step, settings.solver_iterations, settings.gravity)
    return world, _add_table(world, settings)


def _add_table(world: World, settings: TrialSettings, mu: float | None = None) -> int:
    """The static plane z = 0 with the table's friction; its body id. ``mu``: the part's
    friction coefficient in this scene (default ``settings.mu``)."""
    # Bullet combines rolling friction as rf_a * mu_b + mu_a * rf_b: set on the table only, the
    # part-table pair gets table_rolling and the finger-part pairs none
    mu = settings.mu if mu is None else mu
    rolling = settings.table_rolling / mu if mu > 0 else 0.0
    return world.add_plane(settings.table_friction, rolling)


def tug_directions(angle: float) -> np.ndarray:
    """(5, 3) unit world directions of the tugs: +z, then ``angle`` rad off +z toward +x, -x,
    +y and -y."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[0.0, 0.0, 1.0], [s, 0.0, c], [-s, 0.0, c], [0.0, s, c], [0.0, -s, c]])


def _angle_between(Ra: np.ndarray, Rb: np.ndarray) -> float:
    cos = (np.trace(Ra.T @ Rb) - 1.0) / 2.0
    return float(math.acos(min(1.0, max(-1.0, cos))))


# ------------------------------------------------------------------------------- settling


def settle_pose(body: PartBody, T_table_part, settings: TrialSettings | None = None) -> dict:
    """Place the part in a stable pose on the plane z = 0 and let it settle (module docstring).

    Returns ``{"T_table_part": settled 4x4 list, "moved": m, "turned": rad, "rested": bool,
    "unstable": bool, "steps": int}``: small and picklable, a pure function of its inputs
    (its own fresh scene), and what :func:`run_trial` starts from (``settled=``).
    """
    settings = settings or TrialSettings()
    T = np.array(T_table_part, dtype=float)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise PpgpError("T_table_part must be a finite 4x4 transform")
    world, plane = _new_scene(settings)
    part = world.load_part(body, T, settings.mu, friction_anchor=True)
    gap = world.min_distance(part, plane, 1.0)
    if math.isfinite(gap):
        T[2, 3] -= gap
        world.set_pose(part, T[:3, 3].tolist(), matrix_to_quaternion(T[:3, :3]))
    placed = world.pose(part)
    need = settings.steps(settings.rest_time)
    least = settings.steps(settings.settle_min_time)
    limit = settings.steps(settings.settle_time)
    calm, steps, rested = 0, 0, False
    while steps < limit:
        world.step()
        steps += 1
        v, w = world.velocity(part)
        if math.hypot(*v) < settings.rest_speed and math.hypot(*w) < settings.rest_spin:
            calm += 1
        else:
            calm = 0
        if calm >= need and steps >= least:
            rested = True
            break
    settled = world.pose(part)
    moved = float(np.linalg.norm(settled[:3, 3] - placed[:3, 3]))
    turned = _angle_between(placed[:3, :3], settled[:3, :3])
    unstable = (not rested) or moved > settings.unstable_moved or turned > settings.unstable_turned
    return {"T_table_part": settled.tolist(), "moved": moved, "turned": turned,
            "rested": rested, "unstable": unstable, "steps": steps}


# ------------------------------------------------------------------------------ one trial


def _grasp_pose(grasp: dict) -> np.ndarray:
    T = np.array(grasp["T_part_gripper"], dtype=float)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise PpgpError(f"grasp {grasp.get('id')!r}: T_part_gripper must be a finite 4x4 "
                        "transform")
    return T


def _smoothstep(s: float) -> float:
    return s * s * (3.0 - 2.0 * s)


_FLOAT_KEYS = ("settle_moved", "settle_turned", "penetration_pregrasp", "approach_depth",
               "approach_force", "closed_opening", "final_opening", "lift_height", "slip",
               "slip_hold")


def run_trial(body: PartBody, gripper: dict, pose_id: int, T_table_part, grasp: dict,
              settings: TrialSettings, seed: int, settled: dict | None = None) -> dict:
    """Simulate one planned grasp on the TRUE part (module docstring); one JSON-ready row.

    body : PartBody from :func:`sim.body.prepare_part_body`
    gripper : ``ParallelJawGripper.to_dict()``
    pose_id : int, recorded in the row
    T_table_part : (4, 4) stable pose (nested lists or array), table frame z = 0
    grasp : one grasp record of grasps.json (uses ``id``, ``width`` and ``T_part_gripper``,
        part frame, metres)
    settings : TrialSettings
    seed : int, recorded; drives only the execution noise (:func:`sim.perturbation.draw`
        with the settings' sigmas; none by default)
    settled : :func:`settle_pose` of ``(body, T_table_part, settings)``, computed here if None
        (a runner settles each pose once and passes it to all its grasps; the row is the same)

    Malformed inputs raise PpgpError; a PyBullet failure is the outcome ``sim_error``.
    """
    start = time.perf_counter()
    g = ParallelJawGripper.from_dict(gripper)
    width = float(grasp["width"])
    if not math.isfinite(width) or width < 0:
        raise PpgpError(f"grasp {grasp.get('id')!r}: width must be a length >= 0 (got {width})")
    T_part_gripper = _grasp_pose(grasp)
    perturbation = draw(settings, seed)
    grasp_id = grasp.get("id")
    row = {"pose_id": int(pose_id), "grasp_id": None if grasp_id is None else int(grasp_id),
           "seed": int(seed), "outcome": None, "unstable": False, "settle_moved": 0.0,
           "settle_turned": 0.0, "penetration_pregrasp": 0.0, "approach_depth": 0.0,
           "approach_force": 0.0, "closed_opening": None, "final_opening": None,
           "lift_height": 0.0, "slip": None, "contacts_end": 0, "steps": 0, "error": None,
           **perturbation.row_fields(), "slip_hold": None}
    try:
        if settled is None:
            settled = settle_pose(body, T_table_part, settings)
        _simulate(row, body, g, settled, T_part_gripper, perturbation, width, settings)
    except PpgpError:
        raise
    except Exception as err:  # noqa: BLE001  (any failure of the physics is recorded)
        row["outcome"] = "sim_error"
        row["error"] = f"{type(err).__name__}: {err}"
    for key in _FLOAT_KEYS:
        value = row[key]
        if value is not None:
            value = float(value)
            if not math.isfinite(value):
                row["outcome"], row["error"], value = "sim_error", f"non-finite {key}", None
            row[key] = value
    row["wall_time"] = time.perf_counter() - start
    return row


def _gripper_folder(body: PartBody) -> str:
    """``<cache>/grippers``: beside the part cache (the body's URDF is <cache>/coacd/<key>/)."""
    entry = os.path.dirname(os.path.abspath(body.urdf_path))
    return os.path.join(os.path.dirname(os.path.dirname(entry)), "grippers")


def _in_gripper(hand: GripperBody, world: World, part: int) -> np.ndarray:
    """The part's centre of mass in the gripper frame (3,)."""
    T = hand.pose()
    return T[:3, :3].T @ (world.pose(part)[:3, 3] - T[:3, 3])


@dataclass
class Pregrasp:
    """A trial's scene at the pre-grasp (:func:`pregrasp_scene`), before anything is stepped.

    world : World; plane, part : body ids; hand : GripperBody at the pre-grasp pose;
    T_rest : (4, 4) the settled pose the gripper is carried by; T_part : (4, 4) where the part
    rests (``T_rest`` under the object perturbation); T_grasp : (4, 4) the executed gripper
    pose at the grasp, ``T_rest @ perturbed T_part_gripper``; mu : the part's friction
    """

    world: World
    plane: int
    part: int
    hand: GripperBody
    T_rest: np.ndarray
    T_part: np.ndarray
    T_grasp: np.ndarray
    mu: float


def pregrasp_scene(body: PartBody, g: ParallelJawGripper, settled: dict,
                   T_part_gripper: np.ndarray, perturbation: Perturbation, width: float,
                   s: TrialSettings) -> Pregrasp:
    """This process's world emptied and set for step 3 of a trial (module docstring): the
    table, the part at its settled pose moved by the object perturbation (with the perturbed
    friction), and the gripper ``approach_distance`` behind the perturbed grasp pose, open."""
    T_rest = np.array(settled["T_table_part"], dtype=float)
    if T_rest.shape != (4, 4) or not np.all(np.isfinite(T_rest)):
        raise PpgpError("settled T_table_part must be a finite 4x4 transform")
    world = process_world()
    world.reset(s.time_step, s.solver_iterations, s.gravity)
    plane = _add_table(world, s, perturbation.mu)
    T_part, T_grasp = perturbation.executed(T_rest, T_part_gripper)
    part = world.load_part(body, T_part, perturbation.mu, friction_anchor=True)
    T_pre = T_grasp.copy()
    T_pre[:3, 3] -= s.approach_distance * T_grasp[:3, 2]
    opening = min(width + s.clearance, g.max_opening)
    mass, speed_limit = finger_drive(g, s.time_step, s.flight_speed, body.mass)
    hand = GripperBody(world.client, g, gripper_urdf_path(g, _gripper_folder(body)), T_pre, opening,
                       palm_force=s.palm_force, gear_force=s.gear_force,
                       finger_mass=mass, speed_limit=speed_limit)
    return Pregrasp(world, plane, part, hand, T_rest, T_part, T_grasp, perturbation.mu)


def _simulate(row: dict, body: PartBody, g: ParallelJawGripper, settled: dict,
              T_part_gripper: np.ndarray, perturbation: Perturbation, width: float,
              s: TrialSettings) -> None:
    row.update(unstable=bool(settled["unstable"]), settle_moved=settled["moved"],
               settle_turned=settled["turned"])
    steps = int(settled["steps"])

    def done(outcome: str) -> None:
        row["outcome"] = outcome
        row["steps"] = steps

    if not settled["rested"]:
        return done("unstable_pose")
    scene = pregrasp_scene(body, g, settled, T_part_gripper, perturbation, width, s)
    world, plane, part, hand = scene.world, scene.plane, scene.part, scene.hand
    T_rest, T_part, T_grasp = scene.T_rest, scene.T_part, scene.T_grasp
    approach = T_grasp[:3, 2]

    # pre-grasp: one query per body gives both the penetration here and the free stretch of
    # the approach
    reach = s.approach_distance + s.approach_lead
    d_part = world.min_distance(hand.uid, part, reach)
    d_table = world.min_distance(hand.uid, plane, reach)
    row["penetration_pregrasp"] = max(0.0, -min(d_part, d_table))
    if row["penetration_pregrasp"] > s.collision_depth:
        return done("approach_collision_part" if d_part <= d_table else "approach_collision_table")

    # approach: the free stretch (farther from part and table than approach_lead) is not
    # stepped, the gripper starts where it would be then, at the approach speed
    quat = matrix_to_quaternion(T_grasp[:3, :3])
    n = s.steps(s.approach_distance / s.approach_speed)
    free = min(d_part, d_table, reach) - s.approach_lead
    first = min(n, int(math.floor(free / s.approach_distance * n))) if free > 0 else 0
    if first > 0:
        T_start = T_grasp.copy()
        T_start[:3, 3] -= (1.0 - first / n) * s.approach_distance * approach
        hand.teleport(T_start, s.approach_speed * approach)
    for k in range(first + 1, n + s.steps(s.approach_dwell) + 1):
        target = T_grasp[:3, 3] - max(0.0, 1.0 - k / n) * s.approach_distance * approach
        hand.move_position(target.tolist(), quat)
        hand.step()
        steps += 1
        dp, fp = world.worst_contact(hand.uid, part)
        dt, ft = world.worst_contact(hand.uid, plane)
        row["approach_depth"] = max(row["approach_depth"], dp, dt)
        row["approach_force"] = max(row["approach_force"], fp, ft)
        hit_part = dp > s.collision_depth or fp > s.collision_force
        hit_table = dt > s.collision_depth or ft > s.collision_force
        if hit_part or hit_table:
            row["final_opening"] = hand.opening()
            table = hit_table and (not hit_part or dt > dp)
            return done("approach_collision_table" if table else "approach_collision_part")

    now = world.pose(part)
    if (np.linalg.norm(now[:3, 3] - T_part[:3, 3]) > s.approach_nudge
            or _angle_between(now[:3, :3], T_part[:3, :3])
            > s.approach_nudge_angle):
        row["final_opening"] = hand.opening()
        return done("approach_collision_part")

    # close at the speed limit until both fingers touch or they stall, then squeeze
    hand.command_opening(0.0)
    still = 0
    for k in range(s.steps(s.close_time)):
        hand.step()
        steps += 1
        if min(hand.touching(part, s.contact_distance)) > 0:
            break
        slow = max(map(abs, hand.finger_speeds())) < s.stall_speed * g.max_finger_speed
        still = still + 1 if slow else 0
        if still >= s.stall_steps and k >= s.stall_steps:
            break
    hand.squeeze(part, s.contact_distance, ramp_steps=s.steps(s.squeeze_ramp))
    for _ in range(s.steps(s.squeeze_time)):
        hand.step()
        steps += 1
    row["closed_opening"] = hand.opening()
    touching = hand.touching(part, s.contact_distance)
    if min(touching) == 0:
        row["final_opening"] = row["closed_opening"]
        row["contacts_end"] = sum(touching)
        return done("missed")
    grasped_at = _in_gripper(hand, world, part)

    # lift, hold, shake, then the tugs (phases end at these step counts)
    lift_end = s.steps(s.lift_time)
    hold_end = lift_end + s.steps(s.hold_time)
    shake_end = hold_end + (s.steps(s.shake_time) if s.shake else 0)
    tug_steps = s.steps(s.tug_time) if s.tug_k > 0 else 0
    total = shake_end + TUG_DIRECTIONS * tug_steps
    pulls = (s.tug_k * body.mass * s.gravity) * tug_directions(s.tug_angle)
    base = T_grasp[:3, 3]
    omega = 2.0 * math.pi * s.shake_frequency
    lost, dropped_at, table, held_at = 0, 0, plane, None
    for k in range(1, total + 1):
        target = base.copy()
        target[2] += s.lift_distance * _smoothstep(min(1.0, k / lift_end))
        if hold_end < k <= shake_end:
            a = s.shake_amplitude * math.sin(omega * (k - hold_end) * s.time_step)
            target[0] += a
            target[2] += a
        hand.move_position(target.tolist(), quat)
        if k > shake_end:
            world.push(part, pulls[(k - shake_end - 1) // tug_steps])
        hand.step()
        steps += 1
        if k == lift_end:
            held_at = _in_gripper(hand, world, part)
        low = min(world.lowest_z(part), hand.lowest_z())
        if table is not None and low > s.table_clearance:  # the table only while in reach
            world.remove(table)
            table = None
        elif table is None and low <= s.table_clearance:
            table = _add_table(world, s, scene.mu)
        if k % s.check_every == 0:
            lost = lost + 1 if min(hand.held) == 0 else 0
            if lost >= s.lost_checks:
                dropped_at = k
                break
        if k == shake_end and tug_steps and not _lifted(world, part, hand, T_rest, s):
            dropped_at = k  # not held when the tugs would begin
            break

    end = world.pose(part)
    if not np.all(np.isfinite(end)):
        row["error"] = "non-finite part pose"
        return done("sim_error")
    row["lift_height"] = float(end[2, 3] - T_rest[2, 3])
    row["final_opening"] = hand.opening()
    in_gripper = _in_gripper(hand, world, part)
    row["slip"] = float(np.linalg.norm(in_gripper - grasped_at))
    if held_at is not None:
        row["slip_hold"] = float(np.linalg.norm(in_gripper - held_at))
    touching = hand.touching(part, s.contact_distance)
    row["contacts_end"] = sum(touching)
    if dropped_at or not _lifted(world, part, hand, T_rest, s):
        in_tug = tug_steps > 0 and (dropped_at or total) > shake_end
        return done("dropped_in_tug" if in_tug else "dropped_in_lift")
    if tug_steps and row["slip_hold"] > s.slip_limit:
        return done("slipped")
    done("success")


def _lifted(world: World, part: int, hand: GripperBody, T_rest: np.ndarray,
            s: TrialSettings) -> bool:
    """Both fingers touch the part and its centre of mass rose by ``success_fraction`` of the
    lift (as of the last step)."""
    rose = world.pose(part)[2, 3] - T_rest[2, 3] >= s.success_fraction * s.lift_distance
    return bool(rose and min(hand.touching(part, s.contact_distance)) > 0)
