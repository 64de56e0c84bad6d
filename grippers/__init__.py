"""Parallel-jaw gripper models: parameters, collision geometry and URDF (imports nothing of ours).

The gripper frame
-----------------
Every piece of ppgp that places a gripper (planner, collision checks, the PyBullet harness)
uses this one frame, written ``G``; a grasp's gripper pose is ``T_part_gripper`` (4x4, maps
G coordinates to part coordinates).

- Origin: the grasp centre, the midpoint between the two finger pads. It sits
  ``grasp_depth`` metres behind the fingertips, in the middle of the pads (``pad_length``
  along z). A grasp whose contacts sit nearer the fingertips (the planner's ``slide``, at
  most ``pad_length / 2``) has them on the line ``z = slide`` of this frame.
- +y: the closing axis, from contact 1 to contact 2. Finger 1 is on the -y side, finger 2 on
  the +y side; at opening ``w`` their inner (gripping) faces are the planes y = -w/2 and
  y = +w/2.
- +z: the approach direction, from the palm towards the object and out through the
  fingertips. The fingertips are the plane z = grasp_depth; the palm is behind the fingers
  (z < grasp_depth - finger_length).
- +x = y cross z (right-handed); the finger width is measured along x.

The geometry is three boxes, always in this order (:data:`BOX_NAMES`): palm, finger 1,
finger 2. :func:`collision_boxes` gives them at any opening (for python-fcl and table tests)
and :func:`urdf_string` builds the PyBullet model from the very same boxes.
"""

from grippers.collision import fcl_collision_objects, place_fcl_objects
from grippers.errors import GripperError
from grippers.geometry import BOX_NAMES, box_corners, box_masses, collision_boxes
from grippers.model import GRIPPER_FORMAT, ParallelJawGripper
from grippers.presets import PRESET_DIR, list_presets, load_gripper
from grippers.urdf import FINGER_JOINT_NAMES, palm_com, urdf_string

__all__ = [
    "BOX_NAMES",
    "FINGER_JOINT_NAMES",
    "GRIPPER_FORMAT",
    "PRESET_DIR",
    "GripperError",
    "ParallelJawGripper",
    "box_corners",
    "box_masses",
    "collision_boxes",
    "fcl_collision_objects",
    "list_presets",
    "load_gripper",
    "palm_com",
    "place_fcl_objects",
    "urdf_string",
]
