"""The gripper as a PyBullet body, from the same :mod:`grippers` definition the planner used.

:class:`GripperBody` loads the URDF of :func:`grippers.urdf_string` (palm and finger boxes
identical to the planner's collision boxes) and drives it:

- Palm: a floating base held by a fixed constraint to the world, moved with
  ``changeConstraint`` (force limit ``palm_force``, 300 N). PyBullet's base frame is the palm's
  centre of mass, so the constraint's parent frame is ``-palm_com(gripper)``: the pivot is the
  gripper-frame origin and the constraint target is ``T_world_gripper`` itself. The palm
  trails a moving target by about 4 steps (8 mm at 0.5 m/s); a dwell lets it catch up.
- Fingers: joints 0 and 1 (positive opens, opening = q1 + q2), kept centred by a gear
  constraint (ratio -1, force limit ``gear_force``) between the two finger links.
- Closing onto the part: force-limited ``POSITION_CONTROL`` (force limit ``max_grip_force``,
  speed limit ``max_finger_speed``), :meth:`GripperBody.command_opening`.
- Gripping: :meth:`GripperBody.squeeze`, then :meth:`GripperBody.step` every step. PyBullet's
  position/velocity motor is a velocity constraint that a stalled finger never drives to its
  force limit (measured with 50 solver iterations: 5 N of a 70 N limit on a box; the solver
  adds about ``finger mass * target speed`` of impulse per iteration; a fast target reaches
  the limit but then drives the finger centimetres into the part). So while both fingers
  touch the part, each gets the grip force as a joint force (``TORQUE_CONTROL``, re-applied
  every step since PyBullet clears it), raised over a short ramp: the squeeze is then the
  grip force exactly (measured 70.0 N per finger). Otherwise (nothing between the fingers, or
  the part slipped out) the speed-limited velocity motor closes them.
- Drive mass: each finger link's mass is raised to :func:`drive_mass` (standing for the
  reflected inertia of motor and gearing) so that a finger whose part slips out during a
  squeezing step gains at most ``flight_speed`` (5 m/s: 2 cm in that step) rather than 24 m/s
  (a 12 g Franka finger under 70 N: 0.1 m, through the part and its joint limit). Much
  heavier fingers squeeze light parts badly (PyBullet's solver converges poorly across a
  large mass ratio). Measured on 40 planned grasps of a 22 g thin-walled part
  (gello_franka_l6): a 0.58 kg drive (0.5 m/s) lifted 18, 0.058 kg (5 m/s) 40, the bare 12 g
  finger 37 with fingers ending 0.12 m through each other. So the drive mass is capped at
  :data:`MAX_MASS_RATIO` times the part's mass (never below the finger's own), and a finger
  so lightened has its joint speed clamped at :data:`FINGER_SPEED_LIMIT`
  (``changeDynamics(maxJointVelocity=...)``), which keeps it from flying through; a part of
  29 g or more keeps the full drive and no clamp (its trials are those of before). A steel
  dowel pin (tm_dowel_pin, 5 mm, 2.2 g) under the 58 g drive lifted 1 of 24 grasps, the
  fingers closing through it; with the cap, 23 (docs/physics.md "Light parts").
- Friction: the fingers carry ``finger_friction`` from the URDF (1.0 in the presets), so the
  part's coefficient is the effective one.
- Contacts: loaded with :func:`sim.body.load_flags` (inertia from the URDF); boxes keep their
  exact size under PyBullet's collision margin (see "Contacts" in :mod:`sim.body`).

:func:`gripper_urdf_path` writes the URDF once per gripper to a content-addressed file.
"""

from __future__ import annotations

import hashlib
import math
from pathlib import Path

import numpy as np
from sim.quiet_pybullet import p

from grippers import ParallelJawGripper, box_masses, palm_com, urdf_string
from planner.jsonio import write_bytes_atomic
from sim.body import load_flags, matrix_to_quaternion, pose_matrix

DEFAULT_PALM_FORCE = 300.0
"""N: force limit of the constraint that carries the palm."""

DEFAULT_GEAR_FORCE = 1000.0
"""N: force limit of the gear constraint that keeps the fingers centred."""

DEFAULT_FLIGHT_SPEED = 5.0
"""m/s: the speed a finger may gain in one step under the full grip force alone; sets its
simulated drive mass (:func:`drive_mass`; module docstring for the trade-off)."""

_WRITTEN: dict[tuple[str, str], str] = {}


FINGER_SPEED_LIMIT = 5.0
"""m/s: the joint speed limit of a finger lightened below its drive mass (PyBullet's own is
100 m/s): the speed the full drive mass lets a finger gain in one step at the default
``flight_speed``; a speed, so the same at every time step and grip force."""

MAX_MASS_RATIO = 2.0
"""The simulated drive mass of a finger is at most this many times the part's mass (the
finger's own mass is the floor): the solver's mass-ratio limit (module docstring)."""


def drive_mass(gripper: ParallelJawGripper, time_step: float,
               flight_speed: float = DEFAULT_FLIGHT_SPEED, part_mass: float = math.inf) -> float:
    """Simulated mass of each finger (kg): its own, or more, standing for the drive.

    ``max(finger mass, min(max_grip_force * time_step / flight_speed, MAX_MASS_RATIO *
    part_mass))``, part_mass in kg: at 240 Hz and 5 m/s and a part of 29 g or more, 0.058 kg
    for the Franka hand (70 N, fingers of 12 g), 0.196 kg for the Robotiq 2F-85 (235 N, parts
    of 98 g or more), 0.017 kg for the YuMi (20 N, fingers of 5 g).
    Only the closing motion notices it: the fingers are otherwise rigid on the palm, whose
    constraint carries the extra weight.
    """
    own = float(np.min(box_masses(gripper)[1:]))
    drive = gripper.max_grip_force * float(time_step) / float(flight_speed)
    return max(own, min(drive, MAX_MASS_RATIO * float(part_mass)))


def finger_drive(gripper: ParallelJawGripper, time_step: float, flight_speed: float,
                 part_mass: float) -> tuple[float, float | None]:
    """``(finger_mass, speed_limit)`` for :class:`GripperBody` on a part of ``part_mass`` kg:
    the :func:`drive_mass`, and :data:`FINGER_SPEED_LIMIT` when the part's mass capped it
    (None otherwise: PyBullet's own limit, the trials of before)."""
    mass = drive_mass(gripper, time_step, flight_speed, part_mass)
    capped = mass < drive_mass(gripper, time_step, flight_speed)
    return mass, FINGER_SPEED_LIMIT if capped else None


def gripper_urdf_path(gripper: ParallelJawGripper, folder: str | Path) -> str:
    """Path of the gripper's URDF under ``folder`` (written once, named by its content hash)."""
    text = urdf_string(gripper)
    digest = hashlib.sha256(text.encode()).hexdigest()[:16]
    key = (str(folder), digest)
    if key not in _WRITTEN:
        path = Path(folder) / f"{gripper.name}-{digest}.urdf"
        if not path.exists() or path.read_text(encoding="utf-8") != text:
            write_bytes_atomic(path, text.encode("utf-8"))
        _WRITTEN[key] = str(path)
    return _WRITTEN[key]


class GripperBody:
    """A loaded gripper in one PyBullet client; poses are gripper-frame 4x4 transforms.

    client : PyBullet client id
    gripper : ParallelJawGripper
    urdf_path : its URDF (:func:`gripper_urdf_path`)
    T_world_gripper : (4, 4) initial pose (also the palm constraint's first target)
    opening : initial jaw opening (m)
    palm_force, gear_force : constraint force limits (N)
    finger_mass : simulated mass of each finger link (kg), None keeps the URDF's
    speed_limit : each finger joint's speed limit (m/s), None keeps PyBullet's (100 m/s)
    """

    def __init__(self, client: int, gripper: ParallelJawGripper, urdf_path: str,
                 T_world_gripper, opening: float, palm_force: float = DEFAULT_PALM_FORCE,
                 gear_force: float = DEFAULT_GEAR_FORCE,
                 finger_mass: float | None = None, speed_limit: float | None = None) -> None:
        self.client = client
        self.gripper = gripper
        self.palm_force = float(palm_force)
        self._com = palm_com(gripper)
        T = np.asarray(T_world_gripper, dtype=float)
        quat = matrix_to_quaternion(T[:3, :3])
        self.uid = p.loadURDF(urdf_path, T[:3, 3].tolist(), quat, flags=load_flags(),
                              physicsClientId=client)
        if finger_mass is not None:
            for j in (0, 1):
                info = p.getDynamicsInfo(self.uid, j, physicsClientId=client)
                scale = float(finger_mass) / info[0]
                p.changeDynamics(self.uid, j, mass=float(finger_mass),
                                 localInertiaDiagonal=[v * scale for v in info[2]],
                                 physicsClientId=client)
        for j in (0, 1):
            if speed_limit is not None:
                p.changeDynamics(self.uid, j, maxJointVelocity=float(speed_limit),
                                 physicsClientId=client)
            p.resetJointState(self.uid, j, float(opening) / 2.0, physicsClientId=client)
        self.hold = p.createConstraint(
            self.uid, -1, -1, -1, p.JOINT_FIXED, [0, 0, 0],
            parentFramePosition=(-self._com).tolist(), childFramePosition=T[:3, 3].tolist(),
            childFrameOrientation=quat, physicsClientId=client)
        p.changeConstraint(self.hold, maxForce=self.palm_force, physicsClientId=client)
        self.gear = p.createConstraint(self.uid, 0, self.uid, 1, p.JOINT_GEAR, [0, 1, 0],
                                       [0, 0, 0], [0, 0, 0], physicsClientId=client)
        p.changeConstraint(self.gear, gearRatio=-1, maxForce=float(gear_force),
                           physicsClientId=client)
        self._squeeze = 0.0
        self._part: int | None = None
        self._within = 0.0
        self._mode: bool | None = None
        self.held = (0, 0)
        """Finger 1 and finger 2 contact points with the part before the last squeezing step."""
        self.command_opening(opening)

    # ------------------------------------------------------------------------------ palm

    def move_to(self, T_world_gripper) -> None:
        """Set the palm constraint's target to the gripper pose ``T_world_gripper`` (4x4)."""
        T = np.asarray(T_world_gripper, dtype=float)
        self.move_position(T[:3, 3].tolist(), matrix_to_quaternion(T[:3, :3]))

    def move_position(self, position, quaternion) -> None:
        """Like :meth:`move_to` with a position (3,) and quaternion [x, y, z, w]."""
        p.changeConstraint(self.hold, jointChildPivot=position,
                           jointChildFrameOrientation=quaternion, maxForce=self.palm_force,
                           physicsClientId=self.client)

    def teleport(self, T_world_gripper, velocity) -> None:
        """Put the gripper at ``T_world_gripper`` (4x4) moving at ``velocity`` (3,), m/s, with
        the palm constraint's target there (for a stretch of free motion not stepped)."""
        T = np.asarray(T_world_gripper, dtype=float)
        quat = matrix_to_quaternion(T[:3, :3])
        p.resetBasePositionAndOrientation(self.uid, (T[:3, 3] + T[:3, :3] @ self._com).tolist(),
                                          quat, physicsClientId=self.client)
        p.resetBaseVelocity(self.uid, [float(v) for v in velocity], [0.0, 0.0, 0.0],
                            physicsClientId=self.client)
        self.move_position(T[:3, 3].tolist(), quat)

    def pose(self) -> np.ndarray:
        """The gripper frame's actual pose ``T_world_gripper`` (4x4)."""
        pos, quat = p.getBasePositionAndOrientation(self.uid, physicsClientId=self.client)
        T = pose_matrix(pos, quat)
        T[:3, 3] -= T[:3, :3] @ self._com
        return T

    # --------------------------------------------------------------------------- fingers

    def command_opening(self, opening: float) -> None:
        """Drive both fingers towards ``opening`` (m): force limit max_grip_force, speed limit
        max_finger_speed; ends a squeeze."""
        g = self.gripper
        q = float(np.clip(opening, 0.0, g.max_opening)) / 2.0
        self._squeeze = 0.0
        for j in (0, 1):
            p.setJointMotorControl2(self.uid, j, p.POSITION_CONTROL, targetPosition=q,
                                    force=g.max_grip_force, maxVelocity=g.max_finger_speed,
                                    physicsClientId=self.client)

    def squeeze(self, part: int, within: float, ramp_steps: int = 12) -> None:
        """Grip ``part`` from the next :meth:`step` on (module docstring): each finger pushes
        closed with max_grip_force, raised linearly over ``ramp_steps`` steps, while both
        fingers have contact points with ``part`` at distance <= ``within`` (m)."""
        self._squeeze = self.gripper.max_grip_force
        self._part, self._within = part, float(within)
        self._ramp = max(1, int(ramp_steps))
        self._squeezed = 0
        self._mode = None

    def touching(self, other: int, within: float) -> tuple[int, int]:
        """Contact points of finger 1 and finger 2 with body ``other`` at distance <= within,
        as of the last step."""
        n = [0, 0]
        for q in p.getContactPoints(self.uid, other, physicsClientId=self.client):
            if q[3] in (0, 1) and q[8] <= within:
                n[q[3]] += 1
        return n[0], n[1]

    def lowest_z(self) -> float:
        """Lowest world z of the palm and both fingers (their axis-aligned boxes), m."""
        return min(p.getAABB(self.uid, link, physicsClientId=self.client)[0][2]
                   for link in (-1, 0, 1))

    def step(self) -> None:
        """One simulation step, with the squeezing drive chosen first when squeezing."""
        if self._squeeze:
            c, uid = self.client, self.uid
            self._squeezed += 1
            f = self._squeeze * min(1.0, self._squeezed / self._ramp)
            self.held = self.touching(self._part, self._within)
            grip = min(self.held) > 0
            if grip:
                if self._mode is not True:  # switch the velocity motor off
                    p.setJointMotorControlArray(uid, [0, 1], p.VELOCITY_CONTROL,
                                                forces=[0.0, 0.0], physicsClientId=c)
                p.setJointMotorControlArray(uid, [0, 1], p.TORQUE_CONTROL, forces=[-f, -f],
                                            physicsClientId=c)
            elif self._mode is not False:  # closing on nothing: the speed-limited motor
                for j in (0, 1):
                    p.setJointMotorControl2(uid, j, p.POSITION_CONTROL, targetPosition=0.0,
                                            force=self._squeeze,
                                            maxVelocity=self.gripper.max_finger_speed,
                                            physicsClientId=c)
            self._mode = grip
        p.stepSimulation(physicsClientId=self.client)

    def opening(self) -> float:
        """Current opening q1 + q2 (m)."""
        s = p.getJointStates(self.uid, [0, 1], physicsClientId=self.client)
        return float(s[0][0] + s[1][0])

    def finger_speeds(self) -> tuple[float, float]:
        """Joint velocities of the two fingers (m/s, positive opens)."""
        s = p.getJointStates(self.uid, [0, 1], physicsClientId=self.client)
        return float(s[0][1]), float(s[1][1])
