"""A PyBullet-ready URDF of a gripper, built from the boxes of :func:`grippers.collision_boxes`.

Links and joints
----------------
- ``palm``: the base link. Its URDF link frame IS the gripper frame of :mod:`grippers`.
- ``finger_1`` (the -y side) and ``finger_2`` (the +y side), children of the palm through the
  prismatic joints ``finger_1_joint`` (axis -y) and ``finger_2_joint`` (axis +y), in that
  order (PyBullet joint indices 0 and 1; a finger's link index equals its joint index).
- Joint convention: a positive joint value opens. Joint value q puts a finger's inner face at
  y = -q (finger 1) or y = +q (finger 2), so the opening is q1 + q2, and
  ``collision_boxes(gripper, q1 + q2)`` is the geometry when q1 = q2. Limits are
  [0, max_opening / 2]; effort = max_grip_force (N), velocity = max_finger_speed (m/s). Keep
  the fingers centred (q1 = q2) with ``createConstraint(body, 0, body, 1, JOINT_GEAR,
  [0, 1, 0], [0, 0, 0], [0, 0, 0])`` and ``changeConstraint(c, gearRatio=-1, maxForce=...)``.
- Collision and visual shapes are exactly the boxes of :func:`grippers.collision_boxes` at
  opening 0 (a finger link frame coincides with the gripper frame at q = 0).
- The fingers carry ``<contact><lateral_friction>`` = finger_friction (PyBullet multiplies it
  with the part's coefficient); the palm keeps PyBullet's default.
- Inertials: the mass split of :func:`grippers.box_masses` with the solid-box inertia of each
  box about its centre. Load with ``flags=pybullet.URDF_USE_INERTIA_FROM_FILE``, or PyBullet
  replaces the inertia with its own guess.

PyBullet's base frame is not the URDF link frame
------------------------------------------------
``loadURDF(basePosition, baseOrientation)`` places the URDF link frame (the gripper frame),
but ``getBasePositionAndOrientation``, ``resetBasePositionAndOrientation`` and the parent frame
of a ``createConstraint`` on link -1 all use the base's inertial frame, which sits at
:func:`palm_com` in the gripper frame (same axes). With a fixed constraint, pass
``parentFramePosition=-palm_com(gripper)`` so the constraint pivot is the gripper origin.
"""

from __future__ import annotations

import numpy as np

from grippers.geometry import BOX_NAMES, box_masses, collision_boxes
from grippers.model import ParallelJawGripper

FINGER_JOINT_NAMES = ("finger_1_joint", "finger_2_joint")
"""Prismatic joints of finger 1 (axis -y) and finger 2 (axis +y); PyBullet indices 0 and 1."""

_FINGER_AXES = ("0 -1 0", "0 1 0")
_COLOURS = {
    "palm": "0.35 0.35 0.38 1", "finger_1": "0.75 0.45 0.1 1", "finger_2": "0.75 0.45 0.1 1"
}


def palm_com(gripper: ParallelJawGripper) -> np.ndarray:
    """Position of the palm's centre of mass (PyBullet's base frame) in the gripper frame.

    Returns
    -------
    com : (3,) float
        Metres; the base inertial frame has the gripper frame's axes.
    """
    _, transforms = collision_boxes(gripper, 0.0)
    return transforms[0, :3, 3].copy()


def urdf_string(gripper: ParallelJawGripper) -> str:
    """The gripper as URDF text (deterministic: the same gripper gives the same bytes)."""
    extents, transforms = collision_boxes(gripper, 0.0)
    masses = box_masses(gripper)
    links = [
        _link(name, extents[i], transforms[i, :3, 3], masses[i],
              None if name == "palm" else gripper.finger_friction)
        for i, name in enumerate(BOX_NAMES)
    ]
    limit = (
        f'<limit lower="0" upper="{_num(gripper.max_opening / 2.0)}" '
        f'effort="{_num(gripper.max_grip_force)}" velocity="{_num(gripper.max_finger_speed)}"/>'
    )
    joints = [
        f'  <joint name="{joint}" type="prismatic">\n'
        f'    <parent link="palm"/>\n'
        f'    <child link="{child}"/>\n'
        f'    <origin xyz="0 0 0" rpy="0 0 0"/>\n'
        f'    <axis xyz="{axis}"/>\n'
        f'    {limit}\n'
        f'  </joint>\n'
        for joint, child, axis in zip(FINGER_JOINT_NAMES, BOX_NAMES[1:], _FINGER_AXES, strict=True)
    ]
    return (
        '<?xml version="1.0"?>\n'
        f'<!-- ppgp gripper {gripper.name}: palm frame = gripper frame (y closes, z approaches);'
        ' positive joint values open, opening = q1 + q2 -->\n'
        f'<robot name="{gripper.name}">\n'
        + "".join(links) + "".join(joints)
        + "</robot>\n"
    )


def _link(name: str, size: np.ndarray, centre: np.ndarray, mass: float,
          friction: float | None) -> str:
    """One URDF ``<link>`` holding a single box of ``size`` (3,) at ``centre`` (3,)."""
    ixx, iyy, izz = mass / 12.0 * (np.sum(size**2) - size**2)
    origin = f'<origin xyz="{_vec(centre)}" rpy="0 0 0"/>'
    box = f'<geometry><box size="{_vec(size)}"/></geometry>'
    contact = (
        "" if friction is None
        else f'    <contact><lateral_friction value="{_num(friction)}"/></contact>\n'
    )
    return (
        f'  <link name="{name}">\n'
        + contact
        + f'    <inertial>\n'
        f'      {origin}\n'
        f'      <mass value="{_num(mass)}"/>\n'
        f'      <inertia ixx="{_num(ixx)}" ixy="0" ixz="0" iyy="{_num(iyy)}" iyz="0" '
        f'izz="{_num(izz)}"/>\n'
        f'    </inertial>\n'
        f'    <visual>\n'
        f'      {origin}\n'
        f'      {box}\n'
        f'      <material name="{name}_colour"><color rgba="{_COLOURS[name]}"/></material>\n'
        f'    </visual>\n'
        f'    <collision>\n'
        f'      {origin}\n'
        f'      {box}\n'
        f'    </collision>\n'
        f'  </link>\n'
    )


def _num(x: float) -> str:
    """Shortest round-trip text of a float (negative zero written as 0)."""
    return repr(float(x) + 0.0)


def _vec(v: np.ndarray) -> str:
    return " ".join(_num(x) for x in v)
