"""Candidate contacts and candidate grasps (Algorithm 1 lines 5-14, paper IV-A).

Call :func:`planner.service.subdivide.subdivide` first; then

1. :func:`candidate_contacts`: the centres of the PUBLIC triangles of the subdivided mesh,
   with outward unit normals (from the winding) and areas. Above ``cap`` public triangles,
   ``cap`` of them are drawn area-weighted without replacement (face centres bunch on finely
   meshed fillets and holes, so uniform-by-face sampling would over-weight them).
2. :func:`antipodal_pairs`: the candidate grasps, as unordered pairs of contacts ``(i, j)``,
   ``i < j`` (contact indices), that fit the jaws and pass the antipodality test below.
3. :func:`shuffled` (Algorithm 1 line 14, Shuffle(C x C)) and :func:`batches`, the lazy
   iterator the planner evaluates candidates with, stopping once it has accepted n grasps.
4. :func:`grasps_from_pairs`: centre, axis and width of each pair.

A grasp is an unordered pair oriented from its lower to its higher contact index: contact 1
is ``c1 = points[i]``, contact 2 is ``c2 = points[j]``, axis ``u = (c2 - c1) / |c2 - c1|``,
width ``|c2 - c1|``.

Antipodality (exact two-contact soft-finger force closure at the nominal contacts, NOTES):
each contact's inward normal lies within the friction cone half-angle ``atan(mu)`` of the
line between the contacts, the direction in which that jaw pushes:

    -n1 . u >= cos(atan(mu) + cone_slack)   and   n2 . u >= cos(atan(mu) + cone_slack)

This is symmetric in the two contacts (swapping them flips u). It implies the paper's rough
pre-filter arccos|n1 . n2| <= 2 atan(mu) and is stricter: it also rejects parallel normals
that are offset sideways and pairs whose normals face each other across a gap (a closing
gripper cannot squeeze those). ``cone_slack`` (radians, default 0) widens the cone so that
grasps which are robust under pose noise but marginal at the nominal contacts are kept for
the P_F evaluation.

Speed and memory: contacts are sorted along the longest axis of their bounding box and each
chunk of 128 rows is compared only with the contacts within ``max_width`` of it along that
axis, using float32 matrix products on centred coordinates. The float32 tests are loosened by
a bound on their rounding error and the pairs that pass are re-tested in float64, so the
result is exactly the float64 rule above (as computed by :func:`_exact_test`). Working memory
per chunk is a few (128, window) float32 arrays; the result is (P, 2) int32, 8 bytes per pair:
fine up to tens of millions of pairs (``cap`` contacts give at most cap(cap - 1)/2 pairs).
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from planner.errors import PpgpError
from planner.roles import ROLE_PUBLIC
from planner.service.params import DEFAULT_CAP

CHUNK_ROWS = 128
# float32 unit roundoff times a safety factor: the float32 pre-filter is loosened by this
# (relative to the contacts' radius) so that it never drops a pair the float64 test keeps.
_LOOSE = 64 * float(np.finfo(np.float32).eps)
_LOWER = np.tri(CHUNK_ROWS, dtype=bool)  # (i, j) with j <= i inside a chunk's diagonal block


@dataclass(frozen=True)
class Contacts:
    """Candidate contacts on the public surface of a subdivided mesh.

    points : (C, 3) float64, triangle centres, metres
    normals : (C, 3) float64, outward unit normals (from the winding)
    faces : (C,) int64, index of each contact's triangle in the subdivided mesh (ascending)
    areas : (C,) float64, triangle areas, m^2
    total_public : int, public (non-degenerate) triangles before any subsampling
    subsampled : bool, whether ``C < total_public`` (area-weighted subsample of ``cap``)
    """

    points: np.ndarray
    normals: np.ndarray
    faces: np.ndarray
    areas: np.ndarray
    total_public: int
    subsampled: bool

    def __len__(self) -> int:
        return len(self.points)

    @property
    def note(self) -> str:
        """One line for the planner's notes ("" when every public triangle is a contact)."""
        if not self.subsampled:
            return ""
        return (
            f"contacts: {len(self)} of {self.total_public} public triangles, drawn area-weighted "
            "without replacement (raise the contact cap to use them all)"
        )


def candidate_contacts(
    vertices: np.ndarray,
    faces: np.ndarray,
    roles: np.ndarray,
    rng: np.random.Generator,
    cap: int = DEFAULT_CAP,
) -> Contacts:
    """Contacts at the centres of the public triangles of an already subdivided mesh.

    vertices : (V, 3) float, metres; faces : (F, 3) int, outward winding; roles : (F,) uint8
    rng : the Generator for the subsample (used only when there are more than ``cap`` public
        triangles): Efraimidis-Spirakis keys log(U) / area, the ``cap`` largest kept, which is
        sampling without replacement with probability proportional to area.
    cap : int >= 1, the most contacts to return

    Degenerate (zero-area) public triangles have no normal and give no contact.
    """
    if int(cap) < 1:
        raise PpgpError(f"the contact cap must be at least 1, got {cap}")
    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    corners = vertices[faces]  # (F, 3, 3)
    cross = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    double_area = np.linalg.norm(cross, axis=1)
    public = np.flatnonzero((np.asarray(roles) == ROLE_PUBLIC) & (double_area > 0))
    total = len(public)
    chosen = public
    if total > cap:
        keys = np.log(rng.random(total)) / double_area[public]
        chosen = np.sort(public[np.argpartition(-keys, int(cap) - 1)[: int(cap)]])
    return Contacts(
        points=corners[chosen].mean(axis=1),
        normals=cross[chosen] / double_area[chosen, None],
        faces=chosen,
        areas=0.5 * double_area[chosen],
        total_public=total,
        subsampled=len(chosen) < total,
    )


def antipodal_pairs(
    contacts: Contacts,
    min_width: float,
    max_width: float,
    mu: float,
    cone_slack: float = 0.0,
) -> tuple[np.ndarray, dict[str, int]]:
    """Unordered contact pairs that fit the jaws and pass the antipodality test (module doc).

    min_width, max_width : float, metres, 0 <= min_width <= max_width (the gripper's opening)
    mu : float >= 0, friction coefficient; cone_slack : float >= 0, radians, with
        atan(mu) + cone_slack < pi/2

    Returns ``(pairs, counts)``: pairs (P, 2) int32, rows ``(i, j)`` with ``i < j``, in a
    deterministic order that is not lexicographic (shuffle before use); counts
    ``pairs_total`` = C(C-1)/2, ``within_width`` (pairs with min_width <= |c2 - c1| <=
    max_width) and ``antipodal`` = P.
    """
    cos_cone = _cone_cosine(min_width, max_width, mu, cone_slack)
    points, normals = contacts.points, contacts.normals
    n = len(points)
    counts = {"pairs_total": n * (n - 1) // 2, "within_width": 0, "antipodal": 0}
    if n < 2:
        return np.empty((0, 2), dtype=np.int32), counts

    axis = int(np.argmax(np.ptp(points, axis=0)))
    order = np.argsort(points[:, axis], kind="stable")
    centred = points[order] - points.mean(axis=0)
    p32, n32 = centred.astype(np.float32), normals[order].astype(np.float32)
    sq32 = np.einsum("ij,ij->i", p32, p32)
    nc32 = np.einsum("ij,ij->i", n32, p32)
    along = centred[:, axis]
    radius = float(np.sqrt(np.einsum("ij,ij->i", centred, centred).max()))
    tol_sq = _LOOSE * max(radius, max_width) ** 2  # on squared distances
    tol_lin = _LOOSE * max(radius, max_width)  # on n . c terms
    lo_sq, hi_sq = float(min_width) ** 2, float(max_width) ** 2
    bounds = (min_width, max_width, cos_cone)

    found = []
    for start in range(0, n, CHUNK_ROWS):
        stop = min(start + CHUNK_ROWS, n)
        end = int(np.searchsorted(along, along[stop - 1] + max_width + tol_lin, side="right"))
        rows, cols = slice(start, stop), slice(start, end)
        # float32 squared distances; pairs with j <= i (the chunk's own lower triangle) at inf
        d_sq = p32[rows] @ p32[cols].T
        d_sq *= -2.0
        d_sq += sq32[rows, None]
        d_sq += sq32[None, cols]
        d_sq[:, : stop - start][_LOWER[: stop - start, : stop - start]] = np.inf
        loose = d_sq <= hi_sq + tol_sq
        edge = d_sq > hi_sq - tol_sq  # near a width bound: decided in float64
        if lo_sq > 0:
            loose &= d_sq >= lo_sq - tol_sq
            edge |= d_sq < lo_sq + tol_sq
        edge &= loose
        # min(-n1 . (c2 - c1), n2 . (c2 - c1)) against cos_cone * |c2 - c1|, both loosened
        push = n32[rows] @ p32[cols].T
        np.subtract(nc32[rows, None], push, out=push)
        push2 = p32[rows] @ n32[cols].T
        np.subtract(nc32[None, cols], push2, out=push2)
        np.minimum(push, push2, out=push)
        d_sq -= tol_sq
        np.maximum(d_sq, 0.0, out=d_sq)
        np.sqrt(d_sq, out=d_sq)
        d_sq *= cos_cone
        d_sq -= tol_lin
        maybe = np.greater_equal(push, d_sq, out=np.empty_like(loose))
        maybe &= loose

        # The float64 tests, on the contacts' own coordinates and indices (rows i < j).
        edge_i, edge_j = _original(order, np.nonzero(edge), start)
        width_ok, _ = _exact_test(points, normals, edge_i, edge_j, *bounds)
        counts["within_width"] += int(np.count_nonzero(loose)) - len(edge_i) + int(width_ok.sum())
        cand_i, cand_j = _original(order, np.nonzero(maybe), start)
        keep = np.logical_and(*_exact_test(points, normals, cand_i, cand_j, *bounds))
        found.append(np.stack([cand_i[keep], cand_j[keep]], axis=1).astype(np.int32))

    pairs = np.concatenate(found)
    counts["antipodal"] = len(pairs)
    return pairs, counts


def _original(order: np.ndarray, chunk_ij: tuple[np.ndarray, np.ndarray], start: int):
    """Chunk-local (row, column) indices of sorted contacts -> contact indices (i < j)."""
    a = order[chunk_ij[0] + start]
    b = order[chunk_ij[1] + start]
    return np.minimum(a, b), np.maximum(a, b)


def _cone_cosine(min_width: float, max_width: float, mu: float, cone_slack: float) -> float:
    """Validate the pair parameters; cos of the friction cone half-angle atan(mu) + slack."""
    values = (min_width, max_width, mu, cone_slack)
    if not all(np.isfinite(float(v)) for v in values):
        raise PpgpError(f"grasp pair parameters must be finite numbers, got {values}")
    if not 0 <= min_width <= max_width or max_width <= 0:
        raise PpgpError(
            f"jaw widths must satisfy 0 <= min_width <= max_width and max_width > 0, got "
            f"min_width={min_width} m, max_width={max_width} m"
        )
    if mu < 0 or cone_slack < 0:
        raise PpgpError(f"friction coefficient and cone slack must be >= 0, got {mu} and {cone_slack}")
    half_angle = float(np.arctan(mu)) + float(cone_slack)
    if half_angle >= np.pi / 2:
        raise PpgpError(
            f"friction cone half-angle atan(mu) + cone_slack must be below pi/2, got {half_angle:.3f} rad"
        )
    return float(np.cos(half_angle))


def _exact_test(
    points: np.ndarray,
    normals: np.ndarray,
    i: np.ndarray,
    j: np.ndarray,
    min_width: float,
    max_width: float,
    cos_cone: float,
) -> tuple[np.ndarray, np.ndarray]:
    """The float64 width and cone tests of pairs (i, j), contact 1 = i, contact 2 = j.

    points, normals : (C, 3) float64; i, j : (k,) int
    Returns ``(width_ok (k,) bool, cone_ok (k,) bool)`` computed component by component:
    d = sqrt(dx*dx + dy*dy + dz*dz), u = (c2 - c1) / d, -n1 . u >= cos_cone, n2 . u >= cos_cone.
    """
    diff = points[j] - points[i]
    dx, dy, dz = diff[:, 0], diff[:, 1], diff[:, 2]
    d = np.sqrt(dx * dx + dy * dy + dz * dz)
    width_ok = (d >= min_width) & (d <= max_width)
    with np.errstate(divide="ignore", invalid="ignore"):
        ux, uy, uz = dx / d, dy / d, dz / d
    n1, n2 = normals[i], normals[j]
    push1 = -(n1[:, 0] * ux + n1[:, 1] * uy + n1[:, 2] * uz)
    push2 = n2[:, 0] * ux + n2[:, 1] * uy + n2[:, 2] * uz
    return width_ok, (push1 >= cos_cone) & (push2 >= cos_cone)


def shuffled(pairs: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Algorithm 1 line 14: the candidate pairs (P, 2) in a random order drawn from ``rng``."""
    return pairs[rng.permutation(len(pairs))]


def batches(pairs: np.ndarray, batch_size: int) -> Iterator[np.ndarray]:
    """Consecutive (<= batch_size, 2) views of ``pairs``, produced lazily, in order."""
    if int(batch_size) < 1:
        raise PpgpError(f"batch size must be at least 1, got {batch_size}")
    for start in range(0, len(pairs), int(batch_size)):
        yield pairs[start : start + int(batch_size)]


def grasps_from_pairs(
    contacts: Contacts, pairs: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Centres (k, 3) metres, unit axes u = (c2 - c1) / |c2 - c1| (k, 3), widths (k,) metres.

    pairs : (k, 2) int, contact 1 = ``pairs[:, 0]``, contact 2 = ``pairs[:, 1]``
    """
    c1 = contacts.points[pairs[:, 0]]
    c2 = contacts.points[pairs[:, 1]]
    diff = c2 - c1
    widths = np.linalg.norm(diff, axis=1)
    return 0.5 * (c1 + c2), diff / widths[:, None], widths
