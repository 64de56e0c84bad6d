"""``collides_true_part``: does a planned gripper pose collide with the exact TRUE mesh?

The paper's "% collision" column: a grasp planned on a masked part may put a finger or the
palm through private geometry the planner never saw. This is checked here with python-fcl on
the TRUE part's mesh, independently of the physics (a physics trial may or may not notice a
collision, depending on how the approach goes).

It is :class:`planner.service.collision.CollisionChecker` built on the true mesh
(``part.mesh.vertices``, ``part.mesh.faces``) with the gripper, ``backoff`` and ``clearance``
the plan used (grasps.json ``gripper`` and ``parameters``), so with an empty label (the
package is the true part) planner and truth agree by construction. The gripper stands at
``min(width + clearance, max_opening)`` and its boxes are swept back along the approach by
``backoff``, exactly as when planning.

``collides = mesh_collision | inside``: a swept box takes in more than :data:`TOLERANCE`
(0.1 mm) of the true surface, or a box centre lies inside the true solid. The tolerance is
there because masking itself moves public faces by micrometres where they meet the mask (the
replacement solids are grown 10 um and the seams merged): on koch_gripper_moving, two hull-plan
grasps of 1000 touched the true surface 4-6 um inside a finger box where the masked surface
they were planned on is free. Such a graze is no collision for a real gripper (PyBullet's own
contact margin is 1 mm); a finger through hidden geometry goes millimetres deep. The table is not the part, so the checker runs without a table
(``T_table_part=None``: no table and no from-below test). A grasp wider than the gripper opens (which a planner
never returns either) is checked at the full opening: its fingers then stand inside the
part's width.
"""

from __future__ import annotations

import numpy as np

from grippers import ParallelJawGripper
from planner.service.collision import CollisionChecker
from planner.service.params import DEFAULT_BACKOFF, DEFAULT_CLEARANCE

TOLERANCE = 1e-4
"""m: how far the true surface may reach into a gripper box before it is a collision."""

class TrueCollision:
    """Collision of planned gripper poses with the TRUE part (see the module docstring).

    vertices : (V, 3) float, the true mesh in the part frame (m); faces : (F, 3) int
    gripper : ParallelJawGripper, the one the grasps were planned for
    backoff, clearance : float (m), the plan's parameters
    """

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, gripper: ParallelJawGripper,
                 backoff: float = DEFAULT_BACKOFF, clearance: float = DEFAULT_CLEARANCE) -> None:
        self.gripper = gripper
        self._checker = CollisionChecker(vertices, faces, gripper, backoff=backoff,
                                         clearance=clearance, box_margin=TOLERANCE)

    @classmethod
    def for_part(cls, part, gripper: ParallelJawGripper, backoff: float = DEFAULT_BACKOFF,
                 clearance: float = DEFAULT_CLEARANCE) -> TrueCollision:
        """Built on a loaded part's mesh (planner.owner.part.Part)."""
        return cls(part.mesh.vertices, part.mesh.faces, gripper, backoff, clearance)

    def collides(self, T_part_gripper: np.ndarray, widths: np.ndarray) -> np.ndarray:
        """Which gripper poses collide with the true part.

        T_part_gripper : (n, 4, 4) float, planned gripper poses in the part frame (m)
        widths : (n,) float, grasp widths (m), >= 0

        Returns collides : (n,) bool.
        """
        T = np.asarray(T_part_gripper, dtype=float).reshape(-1, 4, 4)
        widths = np.minimum(np.asarray(widths, dtype=float).reshape(-1),
                            self.gripper.max_opening)
        if len(T) == 0:
            return np.zeros(0, dtype=bool)
        result = self._checker.check(T, widths, None)
        return result.mesh_collision | result.inside
