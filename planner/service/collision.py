"""Collision checks of gripper poses against a masked part and the table (paper III-D, VI).

A grasp is reachable when the open gripper, at its grasp pose and along its whole approach,
touches neither the masked part nor the table. :class:`CollisionChecker` is built once per
masked mesh and checks many gripper poses at once.

What is checked
---------------
- Opening: the jaws stand at ``min(width + clearance, max_opening)``, so with the default
  ``clearance`` of 0.01 m each finger stands 5 mm off the contact it is about to touch and
  the contact surface itself is not a collision. A grasp wider than ``max_opening`` is
  ``too_wide``. A width within ``clearance`` of ``max_opening`` leaves less standoff; at
  exactly ``max_opening`` the finger faces are flush with the contacts and rounding decides
  (fcl reports exact touching as free, any penetration as a collision).
- Approach: each gripper box is stretched back along -z by ``backoff`` (default 0.10 m,
  :func:`grippers.collision_boxes` with ``sweep``): the exact volume swept by the gripper
  translating along its approach axis from ``backoff`` away to the grasp pose. One query per
  box covers every step of a discrete back-off (of any step size).
- From below: an approach pointing upward (``w . d < -1e-9`` with ``d`` the downward table
  normal in the part frame) is not executable ("grasps reachable only from below the table").
  :func:`planner.service.gripper_pose.approach_for_pose` never produces one (its ``w . d`` is
  ``|d - (d . u) u| >= 0``, and 0 up to rounding when ``u`` is parallel to ``d``); the flag
  catches poses made otherwise, e.g. from a sampled theta.
- Margin: with ``margin`` > 0 every swept box is grown by ``margin`` on each side before the
  mesh tests, so the approach keeps at least ``margin`` from the masked surface along each box
  axis (a little more towards the box's edges and corners: the grown box holds the ball of
  radius ``margin`` around every point of the box). The table test and the slide along the
  pads use the boxes as they are: the margin stands for the physics body's convex pieces
  bulging past the true surface, and the simulated table is an exact plane (on shared12 every
  physics approach collision of a bbox or hull plan at margin 0 was with the part, none with
  the table). The planner's ``clearance_margin`` (:class:`planner.service.params.PlanParams`)
  is this ``margin``.
- Table: the lowest corner of each swept box, in closed form, must not be below the table
  plane z = 0 by more than ``table_tolerance`` (default 1 micrometre). The planner's poses
  come from :meth:`CollisionChecker.grasp_frames`, which first slides a gripper that would
  fail this test back along its approach, by at most ``gripper.tip_slide``, so that its
  contacts sit nearer the fingertips and its lowest corner is on the table plane.
- Inside: mesh-box collision only finds surfaces crossing the box, so a box wholly inside the
  solid is found by testing its centre for containment. A box whose centre is inside the
  solid collides either way, so this vectorised test runs before fcl and spares it queries.
  Containment rule (closed or open mesh alike): a point is inside when a ray from it crosses
  the surface an odd number of times along at least 2 of 3 fixed, generic directions. For a
  closed mesh this is the parity rule with a vote against rays grazing an edge; for an open
  (delete-masked) mesh it is a heuristic: a point inside near a hole may be called outside
  (then only fcl's surface test can reject the box), and a point outside can be called
  inside.
- Edges: a box one of whose 12 edges crosses the mesh surface collides; Embree casts the
  edges as rays (about 1 us per edge against 40-60 us per fcl query) and spares fcl those
  boxes. This only finds collisions fcl would find (up to Embree's float32 rounding, about
  1e-7 of the part's size), so it changes what is computed, not the result.
- Mesh: python-fcl box-against-BVH queries, only for boxes whose axis-aligned bounds overlap
  the mesh's bounds, fingers before the palm, stopping at a grasp's first hit.

Each grasp is flagged for the first test it fails, in the order too_wide, from_below, table,
inside, mesh (edges, then fcl); later tests are not run for it. The flags are therefore exclusive, and
:meth:`CollisionResult.counts` adds up to the number of grasps.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import fcl
import numpy as np
import trimesh

from grippers import ParallelJawGripper, collision_boxes, fcl_collision_objects
from planner.errors import PpgpError
from planner.service.params import DEFAULT_BACKOFF, DEFAULT_CLEARANCE
from planner.service.gripper_pose import approach_for_pose, down_in_part, gripper_frames
from planner.service.rays import RayScene

DEFAULT_TABLE_TOLERANCE = 1e-6
"""How far below the table plane a gripper corner may be before it collides (m)."""

FROM_BELOW_TOL = 1e-9

FLAG_NAMES = ("too_wide", "from_below", "table_collision", "inside", "mesh_collision")
"""The rejection flags of :class:`CollisionResult`, in the order they are tested."""

_INSIDE_DIRECTIONS = np.array(
    [[0.5377, 0.1834, 0.8229], [-0.7412, 0.6014, -0.2981], [0.2417, -0.9076, -0.3434]]
)
_INSIDE_DIRECTIONS /= np.linalg.norm(_INSIDE_DIRECTIONS, axis=1, keepdims=True)

# (3, 3) displacement of each box centre (palm, finger 1, finger 2) per metre of opening
_OPENING_SHIFT = np.array([[0.0, 0.0, 0.0], [0.0, -0.5, 0.0], [0.0, 0.5, 0.0]])
_QUERY_ORDER = (1, 2, 0)  # fingers first: they are nearest the part

# (12, 3) the corner each box edge starts from (in half-extents) and (12,) the box axis it runs
# along, from -1 to +1: 4 edges per axis.
_EDGE_START = np.array([[-1, -1, -1], [-1, -1, 1], [-1, 1, -1], [-1, 1, 1],   # along x
                        [-1, -1, -1], [-1, -1, 1], [1, -1, -1], [1, -1, 1],   # along y
                        [-1, -1, -1], [-1, 1, -1], [1, -1, -1], [1, 1, -1]],  # along z
                       dtype=float)
_EDGE_AXIS = np.repeat(np.arange(3), 4)


@dataclass(frozen=True)
class CollisionResult:
    """Why each grasp was rejected (exclusive flags, see the module docstring).

    too_wide, from_below, table_collision, inside, mesh_collision : (n,) bool
    fcl_queries : int, box-mesh queries made
    """

    too_wide: np.ndarray
    from_below: np.ndarray
    table_collision: np.ndarray
    inside: np.ndarray
    mesh_collision: np.ndarray
    fcl_queries: int

    @property
    def free(self) -> np.ndarray:
        """(n,) bool: grasps that failed no test (reachable)."""
        return ~np.any([getattr(self, name) for name in FLAG_NAMES], axis=0)

    def counts(self) -> dict[str, int]:
        """Number of grasps per flag of :data:`FLAG_NAMES` and ``free``; they sum to n."""
        out = {name: int(np.count_nonzero(getattr(self, name))) for name in FLAG_NAMES}
        out["free"] = int(np.count_nonzero(self.free))
        return out


def points_inside(mesh: trimesh.Trimesh, points: np.ndarray) -> np.ndarray:
    """Containment by ray parity, majority of 3 fixed directions (see the module docstring).

    mesh : trimesh.Trimesh, open or closed (its ``ray`` intersector is used: embree if installed)
    points : (m, 3) float, part frame (m)

    Returns inside : (m,) bool.
    """
    m = len(points)
    if m == 0:
        return np.zeros(0, dtype=bool)
    origins = np.tile(points, (len(_INSIDE_DIRECTIONS), 1))
    directions = np.repeat(_INSIDE_DIRECTIONS, m, axis=0)
    _, ray_index = mesh.ray.intersects_id(origins, directions, multiple_hits=True)
    odd = np.bincount(ray_index, minlength=len(origins)).reshape(-1, m) % 2
    return odd.sum(axis=0) >= 2


class CollisionChecker:
    """Gripper-pose collision checks against one masked mesh and the table.

    vertices : (V, 3) float, masked mesh in the part frame (m); faces : (F, 3) int, open or
        closed
    gripper : ParallelJawGripper
    backoff : float, approach distance checked (m), >= 0
    clearance : float, jaw opening beyond the grasp width (m), >= 0
    table_tolerance : float, allowed penetration of the table plane (m), >= 0
    box_margin : float, every gripper box shrunk by this much on each side (m), >= 0: the
        mesh must reach more than ``box_margin`` into a box to collide with it (the planner
        uses 0, an exact test; the true-part check allows the micrometre grazes that masking
        itself causes, :mod:`sim.true_collision`)
    margin : float, every gripper box grown by this much on each side (m), >= 0: the
        clearance the approach keeps from the mesh and the table (module docstring)
    """

    def __init__(
        self,
        vertices: np.ndarray,
        faces: np.ndarray,
        gripper: ParallelJawGripper,
        backoff: float = DEFAULT_BACKOFF,
        clearance: float = DEFAULT_CLEARANCE,
        table_tolerance: float = DEFAULT_TABLE_TOLERANCE,
        box_margin: float = 0.0,
        margin: float = 0.0,
    ) -> None:
        for name, value in (
            ("backoff", backoff), ("clearance", clearance), ("table_tolerance", table_tolerance),
            ("box_margin", box_margin), ("margin", margin),
        ):
            if not (math.isfinite(value) and 0.0 <= value <= 1.0):
                raise PpgpError(f"collision {name} must be a distance in [0, 1] m (got {value})")
        vertices = np.ascontiguousarray(vertices, dtype=np.float64)
        faces = np.ascontiguousarray(faces, dtype=np.int64)
        if len(faces) == 0:
            raise PpgpError("the masked part has no faces: nothing to check collisions against")
        self.gripper = gripper
        self.backoff = float(backoff)
        self.clearance = float(clearance)
        self.table_tolerance = float(table_tolerance)
        self.margin = float(margin)

        self._trimesh = trimesh.Trimesh(vertices, faces, process=False)
        self._rays = RayScene(vertices, faces)
        bvh = fcl.BVHModel()
        bvh.beginModel(len(vertices), len(faces))
        bvh.addSubModel(vertices, faces)
        bvh.endModel()
        self._mesh = fcl.CollisionObject(bvh, fcl.Transform())
        used = vertices[np.unique(faces)]
        self._lo, self._hi = used.min(axis=0), used.max(axis=0)

        extents, transforms = collision_boxes(gripper, 0.0, sweep=self.backoff)
        if np.any(extents <= 2.0 * box_margin):
            raise PpgpError(f"collision box_margin {box_margin} m is more than half a gripper "
                            f"box ({extents.min():.4g} m across)")
        extents = extents - 2.0 * box_margin
        self._table_half = extents / 2.0  # (3, 3) swept box half-sizes against the table
        self._half = self._table_half + self.margin  # and grown by the margin, the mesh
        self._centres = transforms[:, :3, 3]  # (3, 3) swept box centres at opening 0
        self._boxes = fcl_collision_objects(extents + 2.0 * self.margin, transforms)  # grown
        self._request = fcl.CollisionRequest(num_max_contacts=1, enable_contact=False)

    def check(
        self, T_part_gripper: np.ndarray, widths: np.ndarray, T_table_part: np.ndarray | None
    ) -> CollisionResult:
        """Check gripper poses at their grasp widths, including the approach.

        T_part_gripper : (n, 4, 4) float, rigid gripper poses in the part frame (m)
        widths : (n,) float, grasp widths (contact distance, m)
        T_table_part : (4, 4) float, the stable pose; None checks the part alone (no table, no
            from-below test: how the simulator checks planned poses against the true mesh)

        Returns CollisionResult with (n,) flags.
        """
        T = np.asarray(T_part_gripper, dtype=float).reshape(-1, 4, 4)
        widths = np.asarray(widths, dtype=float).reshape(-1)
        if len(widths) != len(T) or not np.all(np.isfinite(widths) & (widths >= 0.0)):
            raise ValueError("widths must be (n,) finite and >= 0, one per gripper pose")
        R = T[:, :3, :3]
        too_wide = widths > self.gripper.max_opening
        centres = self._box_centres(T, widths)

        from_below = np.zeros(len(T), dtype=bool)
        table = np.zeros(len(T), dtype=bool)
        if T_table_part is not None:
            T_table_part = np.asarray(T_table_part, dtype=float)
            from_below = ~too_wide & (R[:, :, 2] @ down_in_part(T_table_part) < -FROM_BELOW_TOL)
            lowest = self._lowest(R, centres, T_table_part)
            table = ~(too_wide | from_below) & (lowest < -self.table_tolerance)
        alive = ~(too_wide | from_below | table)

        # axis-aligned bounds of each box in the part frame against the mesh's bounds
        reach = np.einsum("nij,kj->nki", np.abs(R), self._half)
        near = np.all((centres - reach <= self._hi) & (centres + reach >= self._lo), axis=2)
        near &= alive[:, None]

        in_bounds = near & np.all((centres >= self._lo) & (centres <= self._hi), axis=2)
        grasp_idx, box_idx = np.nonzero(in_bounds)
        hit = points_inside(self._trimesh, centres[grasp_idx, box_idx])
        inside = np.zeros(len(T), dtype=bool)
        inside[grasp_idx[hit]] = True
        near &= ~inside[:, None]

        edge_hit = self._edges_cross(R, centres, near)
        near &= ~edge_hit[:, None]
        mesh_hit, queries = self._query_mesh(R, centres, near)
        mesh_hit |= edge_hit
        return CollisionResult(too_wide, from_below, table, inside, mesh_hit, queries)

    def grasp_frames(
        self, centers: np.ndarray, axes: np.ndarray, widths: np.ndarray, T_table_part: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The planner's gripper poses of grasps in a stable pose, slid along the pads where
        the fingertips would otherwise meet the table (docs/method.md, "Grasps near the
        fingertips").

        Each pose starts as :func:`~planner.service.gripper_pose.gripper_frames` with the
        approach of :func:`~planner.service.gripper_pose.approach_for_pose`: the contacts'
        midpoint at the frame origin, ``grasp_depth`` behind the fingertips. Where the swept
        boxes then reach below the table by more than the table tolerance, the gripper is
        moved back along its approach (-z) by the least distance ``s`` that lifts their
        lowest corner onto the table plane: the fingertips then touch the table plane and the
        contacts sit ``grasp_depth - s`` behind them. ``s``
        may be at most ``gripper.tip_slide`` (the contacts stay on the pads); a grasp that
        needs more, or whose approach is horizontal (sliding cannot lift it), keeps ``s = 0``
        and fails the table test as before. A grasp that clears the table is not moved.

        centers : (n, 3) float, contacts' midpoints (m, part frame); axes : (n, 3) float,
            grasp axes; widths : (n,) float, grasp widths (m); T_table_part : (4, 4) float
        Returns approach : (n, 3) and theta : (n,) as approach_for_pose; T_part_gripper : (n,
            4, 4) the (slid) gripper poses; slide : (n,) float, ``s`` in metres, >= 0.
        """
        approach, theta = approach_for_pose(axes, T_table_part)
        T = gripper_frames(centers, axes, approach)
        widths = np.asarray(widths, dtype=float).reshape(-1)
        T_table_part = np.asarray(T_table_part, dtype=float)
        z = T[:, :3, 2]
        lowest = self._lowest(T[:, :3, :3], self._box_centres(T, widths), T_table_part)
        rise = z @ down_in_part(T_table_part)  # height gained per metre moved back along -z
        slide = np.zeros(len(T))
        low = np.flatnonzero((lowest < -self.table_tolerance) & (rise > FROM_BELOW_TOL))
        need = -lowest[low] / rise[low]
        low, need = low[need <= self.gripper.tip_slide], need[need <= self.gripper.tip_slide]
        slide[low] = need
        T[low, :3, 3] -= need[:, None] * z[low]
        return approach, theta, T, slide

    def _box_centres(self, T: np.ndarray, widths: np.ndarray) -> np.ndarray:
        """(n, 3, 3) centres of the swept boxes (part frame) of poses T (n, 4, 4) with the jaws
        at ``min(width + clearance, max_opening)``."""
        openings = np.minimum(widths + self.clearance, self.gripper.max_opening)
        centres_g = self._centres[None] + openings[:, None, None] * _OPENING_SHIFT[None]
        return np.einsum("nij,nkj->nki", T[:, :3, :3], centres_g) + T[:, None, :3, 3]

    def _lowest(self, R: np.ndarray, centres: np.ndarray, T_table_part: np.ndarray) -> np.ndarray:
        """(n,) height (m) of the lowest corner of the swept boxes (not grown by the margin)
        above the table plane, in closed form: per box, centre z - sum_j |R_table_box[2, j]|
        h_j.

        R : (n, 3, 3) gripper rotations; centres : (n, 3, 3) box centres (part frame)."""
        up = T_table_part[2, :3]
        box_z = centres @ up + T_table_part[2, 3]
        return (box_z - np.abs(np.einsum("i,nij->nj", up, R)) @ self._table_half.T).min(axis=1)

    def _edges_cross(self, R: np.ndarray, centres: np.ndarray, near: np.ndarray) -> np.ndarray:
        """(n,) bool: an edge of a flagged box crosses the mesh surface (Embree rays).

        R : (n, 3, 3) gripper rotations; centres : (n, 3, 3) box centres (part frame);
        near : (n, 3) bool, boxes to test.
        """
        grasp_idx, box_idx = np.nonzero(near)
        hit = np.zeros(len(R), dtype=bool)
        if len(grasp_idx) == 0:
            return hit
        half = self._half[box_idx]  # (k, 3)
        rot = R[grasp_idx]  # (k, 3, 3), box axes = gripper axes
        start = centres[grasp_idx, box_idx][:, None, :] + np.einsum(
            "kij,kej->kei", rot, _EDGE_START[None] * half[:, None, :])  # (k, 12, 3)
        direction = np.moveaxis(rot[:, :, _EDGE_AXIS], 1, 2)  # (k, 12, 3)
        length = 2.0 * half[:, _EDGE_AXIS]  # (k, 12)
        scene = self._rays
        faces = scene.cast(scene.to_embree(start.reshape(-1, 3)),
                           direction.reshape(-1, 3).astype(np.float32), length.reshape(-1))
        crossed = (faces >= 0).reshape(-1, 12).any(axis=1)
        hit[grasp_idx[crossed]] = True
        return hit

    def _query_mesh(
        self, R: np.ndarray, centres: np.ndarray, near: np.ndarray
    ) -> tuple[np.ndarray, int]:
        """fcl queries of the flagged boxes; (n,) bool hits and the number of queries made.

        R : (n, 3, 3) gripper rotations; centres : (n, 3, 3) box centres (part frame);
        near : (n, 3) bool, boxes to query.
        """
        order = np.array(_QUERY_ORDER)
        grasp_idx, column = np.nonzero(near[:, order])
        box_idx = order[column]
        hit = np.zeros(len(R), dtype=bool)
        boxes, mesh, request = self._boxes, self._mesh, self._request
        result = fcl.CollisionResult()
        collide, transform = fcl.collide, fcl.Transform
        queries = 0
        last_hit = -1
        for i, k in zip(grasp_idx.tolist(), box_idx.tolist()):
            if i == last_hit:
                continue
            box = boxes[k]
            box.setTransform(transform(R[i], centres[i, k]))
            queries += 1
            if collide(box, mesh, request, result):
                hit[i] = True
                last_hit = i
        return hit, queries
