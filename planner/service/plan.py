"""Algorithm 1 (privacy-preserving grasp planning) on an upload package.

:func:`plan_grasps` is a pure function of (upload package, gripper, parameters) to a grasps
document (``ppgp.grasps/1``): no global state, no file system, so it can be served over HTTP.

Steps (paper Algorithm 1; module names in brackets):

1. Subdivide the masked mesh until no edge is longer than ``eps``, roles copied to children
   [subdivide]; contacts are the centres of the public triangles, area-weighted subsample above
   ``contact_cap`` [candidates].
2. Candidate grasps are contact pairs with width in [min_width, max_opening] passing the
   friction-cone test at the nominal contacts [candidates], shuffled with the seed. One shuffle
   serves every stable pose (Algorithm 1 shuffles per pose; the law of the candidate order is
   the same, and P_F, which does not depend on the pose, is then computed once per candidate).
3. For each stable pose with probability >= ``min_prob`` (and, unless ``keep_fallen``, not
   flagged as falling over), walk the shuffled candidates in fixed blocks of ``BLOCK``
   grasps, cheapest test first: choose the approach most aligned with the downward table
   normal, slide the gripper back along the pads where its fingertips would meet the table
   (:meth:`CollisionChecker.grasp_frames`, recorded as the grasp's ``slide``),
   and check the gripper against the table, the inside of the solid and
   the masked mesh along the approach, every gripper box grown by ``clearance_margin``
   [gripper_pose, collision]; the metric by Monte Carlo for the collision-free candidates
   [robustness]: P_F (``metric = "pf"``, the paper's) or P_S (``"ps"``: force closure and a
   collision-free approach per sample, under in-plane object noise), keep metric > tau; keep
   grasps whose noise-free jaws
   close on two public front faces (their contacts are the grasp's recorded ``contacts``: a
   grasp touches only public surface); stop once ``n`` grasps are accepted. The order of the
   tests does not change which grasps are accepted, only what is computed. Candidate pairs are distinct, so accepted grasps are distinct.
4. Rank each pose's grasps by the metric (ties: candidate order). Each grasp records ``p_f``
   and ``p_s``; with ``"ps"`` both come from the same samples (so ``p_s <= p_f``), with
   ``"pf"`` ``p_s`` is null.

:func:`plan_package` is the public entry point (``ppgp.plan_package``, ``ppgp plan``): it
returns a :class:`Plan`, the same document as plain JSON values, whose :meth:`Plan.to_json`
is byte for byte the grasps.json the CLI writes.

Randomness: one ``numpy.random.SeedSequence(seed)`` gives independent streams for the contact
subsample, the shuffle, P_F block k (its own generator) and, for P_S, block k of the package's
pose i (its own generator), so results do not depend on the number of workers or the order
blocks are computed in. With ``workers > 1`` robustness blocks run in a process pool (one
RayScene, and for P_S one CollisionChecker, per worker process).
"""

from __future__ import annotations

import copy
import hashlib
import math
import multiprocessing
import multiprocessing.forkserver
import os
import time
from concurrent.futures import Future, ProcessPoolExecutor
from dataclasses import dataclass, replace
from typing import Callable

import numpy as np

from grippers import ParallelJawGripper, load_gripper
from planner.errors import PpgpError
from planner.jsonio import dumps, to_jsonable, write_bytes_atomic
from planner.package import UploadPackage, package_sha256, read_package
from planner.roles import ROLE_PUBLIC
from planner.service.candidates import (
    antipodal_pairs,
    candidate_contacts,
    grasps_from_pairs,
    shuffled,
)
from planner.service.collision import (
    DEFAULT_TABLE_TOLERANCE,
    FLAG_NAMES,
    CollisionChecker,
    CollisionResult,
)
from planner.service.params import MARGIN_COST, PlanParams, RobustnessParams, planned_poses
from planner.service.rays import RayScene
from planner.service.robustness import (
    close_jaws,
    probability_force_closure,
    probability_success,
)
from planner.service.subdivide import subdivide
from planner.validate import pool_size

FORMAT = "ppgp.grasps/1"
BLOCK = 2000
"""Candidates per robustness block: fixed, so results do not depend on workers or batch sizes."""

_STREAM_CONTACTS, _STREAM_SHUFFLE, _STREAM_PF, _STREAM_PS = 0, 1, 2, 3

@dataclass(frozen=True)
class _Candidates:
    """The shuffled candidate grasps: (k, 3) centers and axes, (k,) widths (m), and the counts
    of pairs surviving each filter."""

    centers: np.ndarray
    axes: np.ndarray
    widths: np.ndarray
    counts: dict


def _candidates(package: UploadPackage, gripper: ParallelJawGripper, params: PlanParams,
                streams: list[np.random.SeedSequence]) -> tuple[_Candidates, list[str]]:
    vertices, faces, roles, _ = subdivide(package.vertices, package.faces, package.roles,
                                          params.eps)
    contacts = candidate_contacts(vertices, faces, roles,
                                  np.random.default_rng(streams[_STREAM_CONTACTS]),
                                  cap=params.contact_cap)
    notes = [contacts.note] if contacts.note else []
    if len(contacts) < 2:
        pairs = np.zeros((0, 2), dtype=np.int32)
        counts = {"pairs_total": 0, "within_width": 0, "antipodal": 0}
    else:
        pairs, counts = antipodal_pairs(contacts, params.min_width, gripper.max_opening,
                                        params.robustness.mu)
    pairs = shuffled(pairs, np.random.default_rng(streams[_STREAM_SHUFFLE]))
    centers, axes, widths = grasps_from_pairs(contacts, pairs)
    counts = {"subdivided_faces": len(faces), "public_triangles": contacts.total_public,
              "contacts": len(contacts), "subsampled": contacts.subsampled, **counts}
    return _Candidates(centers, axes, widths, counts), notes


# ------------------------------------------------------- robustness blocks, in any process

_WORKER: dict = {}


def _pool_context() -> multiprocessing.context.BaseContext:
    """The start method of the robustness pools: ``forkserver``, its server forked once from a
    fresh single-threaded process with this module imported. A plain fork of this process
    copies whatever its other threads hold locked (Embree's ray-casting threads, a live pool's
    feeder), and a worker forked so hung in ``RayScene.cast``; spawn would import every
    module again per worker."""
    context = multiprocessing.get_context("forkserver")
    context.set_forkserver_preload([__name__])
    return context


def _start_pool_server() -> None:
    """Start the pools' fork server now: it imports this module in the background (0.8 s),
    while the plan makes its candidates, instead of when the first pool starts."""
    _pool_context()
    multiprocessing.forkserver.ensure_running()


def _init_worker(vertices: np.ndarray, faces: np.ndarray, checker_args: tuple | None) -> None:
    _WORKER["scene"] = RayScene(vertices, faces)
    _WORKER["checker"] = (None if checker_args is None
                          else CollisionChecker(vertices, faces, *checker_args))


def _robustness_block(scene: RayScene, checker: CollisionChecker | None, roles: np.ndarray,
                      centers: np.ndarray, axes: np.ndarray, widths: np.ndarray,
                      max_opening: float, T_table_part: np.ndarray | None,
                      robustness: RobustnessParams, seed: np.random.SeedSequence,
                      only: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
    """(p_f, p_s) of one block: P_F alone (p_s None) without a pose, both with one."""
    rng = np.random.default_rng(seed)
    if T_table_part is None:
        return probability_force_closure(scene, roles, centers, axes, max_opening, robustness,
                                         rng, batch=1000, only=only), None
    return probability_success(scene, roles, checker, centers, axes, widths, T_table_part,
                               robustness, rng, only=only)


def _robustness_block_in_worker(args):
    return _robustness_block(_WORKER["scene"], _WORKER["checker"], *args)


def _child(seq: np.random.SeedSequence, *key: int) -> np.random.SeedSequence:
    """The descendant ``key`` of ``seq``: what ``seq.spawn`` gives as child ``key[0]`` (and
    that child's spawn as child ``key[1]``, ...) on a fresh ``seq``. Unlike spawn, which counts
    the children it made, it is the same however often it is asked for, so the robustness at
    every clearance margin of a plan draws the same samples."""
    return np.random.SeedSequence(seq.entropy, spawn_key=seq.spawn_key + key,
                                  pool_size=seq.pool_size)


class _Robustness:
    """The robustness of the candidates, computed on demand, block by block.

    metric ``pf``: P_F of each candidate, independent of the pose, so computed once and kept
    for every pose; candidate block k (rows k * BLOCK to (k + 1) * BLOCK) draws its noise from
    its own stream, for all its rows, whichever rows are evaluated.
    metric ``ps``: P_F and P_S of each candidate in the current pose (:meth:`begin_pose`), from
    the same in-plane samples (:func:`probability_success`); block k of the package's pose i
    draws from stream k of pose i's own stream.
    Either way a candidate's values depend only on the seed, its pose and its place in the
    shuffled order, not on which other candidates needed them or on the workers.
    """

    def __init__(self, package, candidates, gripper, params, streams, workers, checker):
        self._package = package
        self._c = candidates
        self._max_opening = gripper.max_opening
        self._robustness = params.robustness
        self._blocks = max(1, math.ceil(len(candidates.widths) / BLOCK))
        self.metric = params.metric
        if self.metric == "pf":
            self._seeds = [_child(streams[_STREAM_PF], k) for k in range(self._blocks)]
        else:
            self._ps_stream = streams[_STREAM_PS]
        self.scene = RayScene(package.vertices, package.faces)
        self.checker = checker
        self._checker_args = (gripper, params.backoff, params.clearance, DEFAULT_TABLE_TOLERANCE,
                              0.0, params.clearance_margin)
        self.roles = package.roles
        self._workers = workers
        self._pool = None
        self._T_table_part = None
        self.p_f = np.full(len(candidates.widths), np.nan)
        self.p_s = None

    def begin_pose(self, index: int, pose) -> None:
        """Make ``pose`` (the package's pose ``index``) the current one (``ps`` forgets the
        previous pose's values; ``pf`` keeps its pose-free P_F)."""
        if self.metric == "ps":
            self._seeds = [_child(self._ps_stream, index, k) for k in range(self._blocks)]
            self._T_table_part = pose.T_table_part
            self.p_f = np.full(len(self._c.widths), np.nan)
            self.p_s = np.full(len(self._c.widths), np.nan)

    @property
    def score(self) -> np.ndarray:
        """(k,) the metric that thresholds and ranks: P_F or P_S (NaN where not computed)."""
        return self.p_f if self.metric == "pf" else self.p_s

    @property
    def parallel(self) -> bool:
        """The blocks run in a pool of worker processes (:meth:`submit` returns at once)."""
        return self._workers > 1

    def compute(self, needed: dict[int, np.ndarray]) -> None:
        """Make sure the metric is known for ``needed``: block -> (BLOCK,) bool rows of it."""
        self.collect(self.submit(needed))

    def submit(self, needed: dict[int, np.ndarray]) -> list[tuple]:
        """Begin computing the metric for ``needed`` (as :meth:`compute`): in the pool, while
        the caller goes on, when :attr:`parallel`, else here and now. Returns the work for
        :meth:`collect` (or :meth:`cancel`): (block, (BLOCK,) bool rows computed, the
        (p_f, p_s) of the block or a future of them) per block with rows not yet known."""
        work = []
        for block, rows in needed.items():
            span = slice(block * BLOCK, (block + 1) * BLOCK)
            only = rows & np.isnan(self.score[span])
            if not only.any():
                continue
            args = (self.roles, self._c.centers[span], self._c.axes[span], self._c.widths[span],
                    self._max_opening, self._T_table_part, self._robustness, self._seeds[block],
                    only)
            if self.parallel:
                if self._pool is None:
                    self._pool = ProcessPoolExecutor(
                        self._workers, mp_context=_pool_context(), initializer=_init_worker,
                        initargs=(self._package.vertices, self._package.faces,
                                  self._checker_args if self.metric == "ps" else None))
                work.append((block, only, self._pool.submit(_robustness_block_in_worker, args)))
            else:
                work.append((block, only, _robustness_block(self.scene, self.checker, *args)))
        return work

    def collect(self, work: list[tuple]) -> None:
        """Wait for the work of :meth:`submit` and keep its values."""
        for block, only, result in work:
            p_f, p_s = result.result() if isinstance(result, Future) else result
            rows = block * BLOCK + np.flatnonzero(only)
            self.p_f[rows] = p_f[only]
            if p_s is not None:
                self.p_s[rows] = p_s[only]

    @staticmethod
    def cancel(work: list[tuple]) -> None:
        """Drop the work of :meth:`submit` (what has not started does not run)."""
        for _, _, result in work:
            if isinstance(result, Future):
                result.cancel()

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = None


# ------------------------------------------------------------------------------ one pose


def _touches_public_only(closing, roles: np.ndarray, axes: np.ndarray) -> np.ndarray:
    """(k,) bool: the noise-free jaws close on two public front faces (a grasp touches only
    public surface; NaN normals of a miss compare False)."""
    faces = closing.faces
    hit = np.all(faces >= 0, axis=1)
    public = hit & np.all(roles[np.where(faces >= 0, faces, 0)] == ROLE_PUBLIC, axis=1)
    n1u = np.einsum("ij,ij->i", closing.normals[:, 0], axes)
    n2u = np.einsum("ij,ij->i", closing.normals[:, 1], axes)
    return public & (n1u < 0) & (n2u > 0)


def _collisions(pose, candidates: _Candidates, checker: CollisionChecker, index):
    """Collision result of one pose for the candidates ``index`` (a slice, e.g. one block, or
    an (r,) int array of at most one block's candidates)."""
    widths = candidates.widths[index]
    _, _, frames, _ = checker.grasp_frames(candidates.centers[index], candidates.axes[index],
                                           widths, pose.T_table_part)
    return checker.check(frames, widths, pose.T_table_part)


class _PoseCollisions:
    """One pose's collision results, block by block, at the plan's clearance margin and at
    smaller ones, each computed once.

    A smaller margin shrinks only the boxes tested against the masked mesh: the too-wide,
    from-below, table and inside tests and the slide along the pads do not use it
    (:mod:`planner.service.collision`). So at a smaller margin a candidate keeps every flag of
    the plan's margin but ``mesh_collision``, and only the candidates that hit the mesh there
    are checked again, less those known to hit it at a still smaller margin (they hit it at
    this one too) and those known free at a larger one (free at this one too).
    """

    def __init__(self, pose, candidates: _Candidates, checker: CollisionChecker):
        self._pose, self._c, self._checker = pose, candidates, checker
        self._results: dict[float, dict[int, CollisionResult]] = {checker.margin: {}}

    def block(self, block: int, checker: CollisionChecker | None = None) -> CollisionResult:
        """The collision result of candidate block ``block`` (BLOCK rows, fewer in the last)
        with ``checker`` (a checker of the same mesh at a margin at most the plan's; None: the
        plan's own)."""
        checker = checker or self._checker
        known = self._results.setdefault(checker.margin, {})
        if block not in known:
            rows = slice(block * BLOCK, (block + 1) * BLOCK)
            if checker is self._checker:
                known[block] = _collisions(self._pose, self._c, checker, rows)
            else:
                known[block] = self._at_smaller_margin(block, checker)
        return known[block]

    def _at_smaller_margin(self, block: int, checker: CollisionChecker) -> CollisionResult:
        base = self.block(block)
        hit = base.mesh_collision.copy()
        rows = np.flatnonzero(hit)
        for margin, results in self._results.items():
            if margin != checker.margin and block in results:
                theirs = results[block].mesh_collision[rows]
                if margin < checker.margin:
                    rows = rows[~theirs]  # hit there, so hit here
                else:
                    hit[rows[~theirs]] = False  # free there, so free here
                    rows = rows[theirs]
        if len(rows) == 0:
            return replace(base, mesh_collision=hit, fcl_queries=0)
        again = _collisions(self._pose, self._c, checker, block * BLOCK + rows)
        hit[rows[again.free]] = False
        return replace(base, mesh_collision=hit, fcl_queries=again.fcl_queries)


@dataclass
class _Walk:
    """One pose's walk of the candidates (:func:`_plan_pose`).

    chosen : (k,) int, the accepted candidates in candidate order; contacts, normals : (k, 2,
    3) float, their nominal contacts (m) and unit normals; counts : dict (grasps.json counts);
    accessible : (a,) int, the candidates walked that are collision-free and whose noise-free
    jaws close on public faces, whatever their metric. A walk that accepted fewer than ``n``
    grasps went through every candidate, so these then cover them all.
    """

    chosen: np.ndarray
    contacts: np.ndarray
    normals: np.ndarray
    counts: dict
    accessible: np.ndarray


def _plan_pose(pose, candidates: _Candidates, cache: _Robustness,
               collide: Callable[[int], CollisionResult], params: PlanParams,
               max_opening: float, group: int, progress: Callable[[int], None]) -> _Walk:
    """The walk of one pose (:class:`_Walk`): its accepted candidates, in candidate order.

    ``collide(block)`` is the collision result of a candidate block at the walk's margin
    (:meth:`_PoseCollisions.block`). Blocks are taken ``group`` at a time (the workers'
    robustness runs in parallel over a group). Per block the cheap tests come first: the
    gripper collision tests (table, inside, mesh) on every candidate, then the metric (P_F or
    P_S) and the nominal closing only for the collision-free ones. With a pool, the next
    group's collision tests run here while the workers compute this group's metric (one group
    ahead: a walk that stops at ``n`` has tested one group more than it looked at).
    """
    counts = {"evaluated": 0, **{name: 0 for name in FLAG_NAMES}, "robust": 0,
              "not_public": 0, "accepted": 0}
    accepted, contacts, normals, accessible = [], [], [], []
    total = len(candidates.widths)
    blocks = math.ceil(total / BLOCK)
    groups = [range(first, min(first + group, blocks)) for first in range(0, blocks, group)]
    begun = {}  # group -> its collision results and its metric's work (:meth:`_Robustness.submit`)

    def begin(g: int) -> None:
        results = {b: collide(b) for b in groups[g]}
        begun[g] = results, cache.submit({b: r.free for b, r in results.items()})

    for g in range(len(groups)):
        if counts["accepted"] >= params.n:
            break
        if g not in begun:
            begin(g)
        if cache.parallel and g + 1 < len(groups):
            begin(g + 1)
        results, work = begun.pop(g)
        cache.collect(work)
        for block, result in results.items():
            if counts["accepted"] >= params.n:
                break
            start = block * BLOCK
            rows = start + np.flatnonzero(result.free)
            closing = close_jaws(cache.scene, candidates.centers[rows], candidates.axes[rows],
                                 max_opening)
            public = _touches_public_only(closing, cache.roles, candidates.axes[rows])
            robust = cache.score[rows] > params.tau
            ok = np.flatnonzero(robust & public)[: params.n - counts["accepted"]]
            full = counts["accepted"] + len(ok) >= params.n
            last = int(rows[ok[-1]]) + 1 if full and len(ok) else start + len(result.free)
            seen = np.arange(start, start + len(result.free)) < last
            counts["evaluated"] += last - start
            for name in FLAG_NAMES:
                counts[name] += int((getattr(result, name) & seen).sum())
            walked = rows < last
            counts["robust"] += int((robust & walked).sum())
            counts["not_public"] += int((robust & walked & ~public).sum())
            counts["accepted"] += len(ok)
            accepted.append(rows[ok])
            contacts.append(closing.contacts[ok])
            normals.append(closing.normals[ok])
            accessible.append(rows[public & walked])
            progress(last - start)
    for _, work in begun.values():
        cache.cancel(work)
    if not accepted:
        empty = np.zeros(0, dtype=np.int64)
        return _Walk(empty, np.zeros((0, 2, 3)), np.zeros((0, 2, 3)), counts, empty)
    return _Walk(np.concatenate(accepted), np.concatenate(contacts), np.concatenate(normals),
                 counts, np.concatenate(accessible))


def _margin_test(pose, candidates: _Candidates, walk: _Walk, cache: _Robustness,
                 without: tuple[CollisionChecker, _Robustness], collisions: _PoseCollisions,
                 max_opening: float, group: int) -> dict:
    """Whether a pose's clearance margin costs its best grasp more than :data:`MARGIN_COST`:
    ``{"with", "half", "without"}``, the highest metric over candidates that are collision-free
    and close on public faces (whatever tau), with the margin and without it (None where there
    is none); ``half`` is None here (:func:`plan_grasps` sets it where it plans the pose at half
    the margin).

    ``walk`` is the pose's walk with the margin, and went through every candidate (it accepted
    fewer than ``n``); ``cache`` its robustness; ``without`` the checker and robustness at
    margin 0, for ``ps`` already begun on this pose. ``with`` is exact. Without the margin the
    candidates are looked at block by block, in candidate order (computed ``group`` blocks at a
    time), and the test stops at the first block that holds one whose metric beats ``with`` by
    more than MARGIN_COST (any, where ``with`` is None): the margin then costs too much
    (:func:`_costs_too_much`), and ``without`` is the best of the blocks up to that one, a
    lower bound. Otherwise every candidate
    was looked at and ``without`` is exact with ``ps``; with ``pf`` (the same P_F at every
    margin) only the candidates that hit the part with the margin and whose P_F beats ``with``
    by more than MARGIN_COST are checked again, so it is then ``with``. Where ``with`` is above
    1 - MARGIN_COST nothing can beat it and nothing is looked at: ``without`` is ``with``.
    """
    kept = _best(cache.score[walk.accessible])
    if not _beats(1.0, kept):  # no metric (at most 1) can beat it by MARGIN_COST
        return {"with": kept, "half": None, "without": kept}
    checker, level_cache = without
    pf = level_cache is cache
    total = len(candidates.widths)
    blocks = math.ceil(total / BLOCK)
    best = None
    for first in range(0, blocks, group):
        span = range(first, min(first + group, blocks))
        if pf:  # only a mesh collision can go with the margin (the inside test does not use it)
            blocked = np.concatenate([b * BLOCK + np.flatnonzero(collisions.block(b).mesh_collision)
                                      for b in span])
            cache.compute(_block_masks(blocked, total))
            freed = _free_rows(pose, candidates, blocked[_beats(cache.score[blocked], kept)],
                               checker)
        else:
            freed = np.concatenate([b * BLOCK + np.flatnonzero(collisions.block(b, checker).free
                                                               & ~collisions.block(b).free)
                                    for b in span])
        closing = close_jaws(cache.scene, candidates.centers[freed], candidates.axes[freed],
                             max_opening)
        looked = freed[_touches_public_only(closing, cache.roles, candidates.axes[freed])]
        if not pf:  # P_S grows as the margin shrinks: the grasps kept with it count too
            ends = np.searchsorted(walk.accessible, [first * BLOCK, span[-1] * BLOCK + BLOCK])
            looked = np.concatenate([walk.accessible[ends[0]:ends[1]], looked])
        level_cache.compute(_block_masks(looked, total))
        for block in span:  # block by block, so that where it stops does not depend on group
            found = _best(level_cache.score[looked[looked // BLOCK == block]])
            if found is not None and (best is None or found > best):
                best = found
                if _beats(found, kept):
                    return {"with": kept, "half": None, "without": best}
    return {"with": kept, "half": None, "without": kept if best is None and pf else best}


def _beats(scores, kept: float | None) -> np.ndarray:
    """bool, shaped as ``scores`` (a float or an array): the metrics beat the best kept with
    the margin by more than :data:`MARGIN_COST` (all of them where nothing was kept)."""
    scores = np.asarray(scores, dtype=float)
    return np.ones(scores.shape, bool) if kept is None else scores - kept > MARGIN_COST


def _costs_too_much(test: dict) -> bool:
    """The clearance margin costs the pose too much (``test`` of :func:`_margin_test`): it
    lowers the best metric by more than :data:`MARGIN_COST`, or leaves no grasp that no margin
    has."""
    return test["without"] is not None and bool(_beats(test["without"], test["with"]))


def _best(scores: np.ndarray) -> float | None:
    return float(scores.max()) if len(scores) else None


def _free_rows(pose, candidates: _Candidates, rows: np.ndarray,
               checker: CollisionChecker) -> np.ndarray:
    """The candidates of ``rows`` (r,) (sorted indices) that ``checker`` finds collision-free in
    ``pose``, checked block by block."""
    free = [these[_collisions(pose, candidates, checker, these).free]
            for these in (rows[rows // BLOCK == block] for block in np.unique(rows // BLOCK))]
    return np.concatenate(free) if free else np.zeros(0, dtype=np.int64)


def _block_masks(rows: np.ndarray, total: int) -> dict[int, np.ndarray]:
    """Candidate indices ``rows`` (r,) as :meth:`_Robustness.compute` takes them: block ->
    bool mask over the block's candidates (``total`` candidates in all)."""
    masks = {}
    for block in np.unique(rows // BLOCK):
        mask = np.zeros(min(BLOCK, total - block * BLOCK), dtype=bool)
        mask[rows[rows // BLOCK == block] - block * BLOCK] = True
        masks[int(block)] = mask
    return masks


def _grasp_records(pose, walk: _Walk, candidates: _Candidates, cache: _Robustness) -> list[dict]:
    """The pose's grasps ranked by the metric (ties: candidate order), with ``p_f`` and
    ``p_s`` (None when the metric is P_F: P_S is then not computed)."""
    chosen, contacts, normals = walk.chosen, walk.contacts, walk.normals
    order = np.argsort(-cache.score[chosen], kind="stable")
    index = chosen[order]
    centers, axes, widths = candidates.centers[index], candidates.axes[index], candidates.widths[index]
    approach, theta, frames, slide = cache.checker.grasp_frames(centers, axes, widths,
                                                                pose.T_table_part)
    return [
        {
            "id": rank,
            "candidate": int(i),
            "center": centers[rank],
            "axis": axes[rank],
            "width": widths[rank],
            "approach": approach[rank],
            "theta": theta[rank],
            "T_part_gripper": frames[rank],
            "slide": slide[rank],
            "contacts": contacts[k],
            "normals": normals[k],
            "p_f": cache.p_f[i],
            "p_s": None if cache.p_s is None else cache.p_s[i],
        }
        for rank, (k, i) in enumerate(zip(order, index))
    ]


def _margin_level(package, candidates, gripper, params: PlanParams, streams, workers: int,
                  cache: _Robustness, margin: float) -> tuple[CollisionChecker, _Robustness]:
    """The collision checker and robustness of a pose planned at another clearance margin:
    with ``pf`` the same robustness (P_F does not depend on the pose or the margin), with
    ``ps`` its own (P_S tests each sample's approach at the margin), drawing the same samples
    as ``cache``, so a candidate's P_S can only grow as the margin shrinks."""
    params = replace(params, clearance_margin=margin)
    checker = CollisionChecker(package.vertices, package.faces, gripper,
                               backoff=params.backoff, clearance=params.clearance, margin=margin)
    if params.metric == "pf":
        return checker, cache
    return checker, _Robustness(package, candidates, gripper, params, streams, workers, checker)


def plan_grasps(package: UploadPackage, gripper: ParallelJawGripper, params: PlanParams,
                workers: int = 1, timing: bool = False,
                progress: Callable[[int, int], None] | None = None,
                poses_done: Callable[[int, int], None] | None = None) -> dict:
    """Algorithm 1 on an upload package: the ``ppgp.grasps/1`` document.

    package : UploadPackage (the masked part; the service never sees the true part)
    gripper : ParallelJawGripper
    params : PlanParams
    workers : int >= 1, processes for P_F or P_S (results do not depend on it), at most one per CPU
        and per robustness block (:func:`planner.validate.pool_size`)
    timing : record each pose's wall-clock seconds (otherwise ``seconds`` is null, so the
        same inputs give byte-identical documents)
    progress : optional callback(candidates_looked_at, candidates_total) per block
    poses_done : optional callback(poses_planned, poses_to_plan), once before the first pose
        and after each
    """
    if pool_size(workers, 2) > 1:  # (refuses a bad count before the work)
        _start_pool_server()
    streams = np.random.SeedSequence(params.seed).spawn(4)
    candidates, notes = _candidates(package, gripper, params, streams)
    workers = pool_size(workers, math.ceil(len(candidates.widths) / BLOCK))
    checker = CollisionChecker(package.vertices, package.faces, gripper,
                               backoff=params.backoff, clearance=params.clearance,
                               margin=params.clearance_margin)
    cache = _Robustness(package, candidates, gripper, params, streams, workers, checker)
    levels = None  # (checker, robustness) at half the margin and without, made when needed
    poses = planned_poses(package, params.min_prob, params.keep_fallen)
    total = len(candidates.widths)
    step = (lambda k: progress(k, total)) if progress else (lambda k: None)
    records = []
    if poses_done:
        poses_done(0, len(poses))
    try:
        for index, pose in poses:
            start = time.perf_counter()
            margin, pose_cache = params.clearance_margin, cache
            pose_cache.begin_pose(index, pose)
            collisions = _PoseCollisions(pose, candidates, checker)
            walk = _plan_pose(pose, candidates, pose_cache, collisions.block, params,
                              gripper.max_opening, workers, step)
            test = None
            if margin > 0 and walk.counts["accepted"] < params.n:  # every candidate walked
                if levels is None:
                    levels = {level: _margin_level(package, candidates, gripper, params, streams,
                                                   workers, cache, level)
                              for level in (margin / 2, 0.0)}
                for _, level_cache in levels.values():
                    level_cache.begin_pose(index, pose)
                test = _margin_test(pose, candidates, walk, cache, levels[0.0], collisions,
                                    gripper.max_opening, workers)
                if _costs_too_much(test):  # half the margin, or none where half has no grasp
                    for level, (level_checker, pose_cache) in levels.items():
                        walk = _plan_pose(  # not counted again in the progress
                            pose, candidates, pose_cache,
                            lambda b, c=level_checker: collisions.block(b, c), params,
                            gripper.max_opening, workers, lambda k: None)
                        margin = level
                        if level > 0:
                            test["half"] = _best(pose_cache.score[walk.accessible])
                        if len(walk.accessible):
                            break
            grasps = _grasp_records(pose, walk, candidates, pose_cache)
            records.append({
                "pose_id": pose.id,
                "probability": pose.probability,
                "T_table_part": pose.T_table_part,
                "clearance_margin": margin,
                "margin_test": test,
                "counts": walk.counts,
                "seconds": round(time.perf_counter() - start, 3) if timing else None,
                "grasps": grasps,
            })
            if poses_done:
                poses_done(len(records), len(poses))
    finally:
        cache.close()
        for _, level_cache in (levels or {}).values():
            if level_cache is not cache:
                level_cache.close()
    return {
        "format": FORMAT,
        "package_sha256": package_sha256(package),
        "part_sha256": package.part_sha256,
        "method": package.method,
        "units": package.units,
        "scale_to_m": package.scale_to_m,
        "T_file_part": package.T_file_part,
        "gripper": gripper.to_dict(),
        "parameters": params.to_dict(),
        "candidates": candidates.counts,
        "notes": notes,
        "poses": records,
    }


# ------------------------------------------------------------------------ the public result


@dataclass(frozen=True, eq=False)
class Plan:
    """A plan: the ``ppgp.grasps/1`` document (docs/formats.md: grasps.json) as plain JSON values.

    document : dict of str, int, float, bool, None, lists and dicts only (no numpy), so
        ``json.dumps(plan.to_dict())`` works; read back with ``json.loads`` it equals the
        document of the grasps.json ``ppgp plan`` writes for the same inputs and seed.
        Treat it as read-only (:meth:`to_dict` gives a copy to change).

    :func:`sim.simulate.read_grasps` and :func:`sim.simulate.simulate` accept a Plan, its
    :meth:`to_dict` or the path of the file :meth:`write` wrote, with the same result.
    """

    document: dict

    def __post_init__(self) -> None:
        object.__setattr__(self, "document", to_jsonable(self.document))

    def to_dict(self) -> dict:
        """A deep copy of the document (plain JSON values)."""
        return copy.deepcopy(self.document)

    def to_json(self) -> str:
        """The canonical text of grasps.json (:func:`planner.jsonio.dumps`), newline-ended."""
        return dumps(self.document)

    @property
    def sha256(self) -> str:
        """SHA-256 (hex) of :meth:`to_json` as UTF-8: the hash of the file :meth:`write`
        writes, which trial logs record as ``grasps_sha256``."""
        return hashlib.sha256(self.to_json().encode("utf-8")).hexdigest()

    def write(self, path: str | os.PathLike) -> None:
        """Write grasps.json to ``path`` atomically (temporary file, then rename)."""
        write_bytes_atomic(path, self.to_json().encode("utf-8"))

    @property
    def poses(self) -> list[dict]:
        """Per planned stable pose: ``pose_id``, ``probability``, ``T_table_part`` (4 x 4),
        ``counts`` and ``grasps`` (ranked by the plan's metric; each with ``center``,
        ``axis``, ``width`` (m), ``approach``, ``theta`` (rad), ``T_part_gripper`` (4 x 4),
        ``slide`` (m, how far the gripper sits back from the grasp depth to clear the table),
        ``contacts`` and ``normals`` (2 x 3), ``p_f`` and ``p_s`` (null for metric pf))."""
        return self.document["poses"]


def plan_package(package: UploadPackage | str | os.PathLike | bytes,
                 gripper: ParallelJawGripper | str | os.PathLike = "franka_hand",
                 params: PlanParams | None = None, *, workers: int = 1, timing: bool = False,
                 progress: Callable[[int, int], None] | None = None,
                 poses_done: Callable[[int, int], None] | None = None) -> Plan:
    """Algorithm 1 on an upload package, as ``ppgp plan`` runs it: a :class:`Plan`.

    package : UploadPackage, or the path (or bytes) of a part.ppgp (:func:`read_package`)
    gripper : ParallelJawGripper, or a preset name or gripper JSON path (:func:`load_gripper`)
    params : PlanParams (default: the paper's, ``PlanParams()``)
    workers, timing, progress, poses_done : as :func:`plan_grasps`
    """
    if not isinstance(package, UploadPackage):
        package = read_package(package)
    if not isinstance(gripper, ParallelJawGripper):
        gripper = load_gripper(gripper)
    document = plan_grasps(package, gripper, params if params is not None else PlanParams(),
                           workers=workers, timing=timing, progress=progress,
                           poses_done=poses_done)
    return Plan(document)
