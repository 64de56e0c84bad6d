"""Where the units of work of a simulation or a campaign run: here, or on a Ray cluster.

An executor runs module-level pure functions of small, picklable work items, so the same work
items with the same seeds give the same bytes wherever they run (a seed always comes from the
work item, never from the order or the place it ran in). Two kinds of work:

- :meth:`~LocalExecutor.map`: leaf work, ``fn(*common, *item)`` for each item (the physics
  trials of :func:`sim.simulate.simulate`). :class:`LocalExecutor` runs them in this process
  (``workers == 1``, in item order) or in a pool of ``workers`` processes started with
  ``spawn`` (one BLAS thread each, at most ``2 * workers`` in flight, results as they finish;
  the pool is kept for the next call);
  :class:`RayExecutor` runs them as Ray tasks of ``batch`` items each (one CPU each, retried
  when their worker process dies), results in item order.
- :meth:`~LocalExecutor.each`: coarse work that itself uses the executor (the parts of a
  campaign, :func:`sim.evaluation.evaluate.evaluate`),
  ``fn(say, progress, *common, *item)``. Locally one item after the other in this process (as
  ``ppgp evaluate`` always ran); on Ray one task per item, all scheduled at once, whose leaf
  work goes back to the cluster as nested tasks, and whose messages and progress
  (``say(message)``, ``progress(done_now, total)``) reach the driver through a relay actor.

A work item is idempotent: it writes only its own files, atomically or by resumable appends,
so a retried task (Ray reruns a task whose worker died, up to ``retries`` times) redoes or
resumes it and ends with the same bytes.

Ray is optional (``pip install 'ppgp[ray]'``) and imported only by :class:`RayExecutor`.
"""

from __future__ import annotations

import functools
import multiprocessing
import os
import threading
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any, Callable, Iterable, Iterator, Sequence

from planner.errors import PpgpError
from planner.validate import pool_size
from sim.threads import THREAD_VARIABLES, single_threaded_children

EXECUTORS = ("local", "ray")
BATCH = 4
"""Items per Ray task of :meth:`RayExecutor.map` (a physics trial takes about a second; a Ray
task costs milliseconds). Results do not depend on it."""
RETRIES = 3
"""Times Ray reruns a task whose worker process died (application errors are not retried)."""
_PARENT_POLL = 0.2
"""Seconds between a local worker's checks that its parent process is alive."""
_RELAY_POLL = 0.5
"""Seconds between the driver's reads of the relay's messages and progress."""


class WorkerCrashed(RuntimeError):
    """A worker process died abruptly (e.g. the physics engine crashed); recorded rows are safe.

    lost : the indices of the work items it took down (None when unknown)."""

    def __init__(self, message: str, lost: Sequence[int] | None = None) -> None:
        super().__init__(message)
        self.lost = None if lost is None else sorted(lost)

    def __reduce__(self):  # raised in a Ray task, it reaches the driver whole
        return type(self), (str(self), self.lost)


# ------------------------------------------------------------------------------ local


def _init_worker(parent: int) -> None:
    """Worker set-up: one BLAS thread, and exit as soon as the parent process is gone.

    A pool worker blocks on its task queue, whose pipe it holds both ends of, so it would
    outlive a parent killed by SIGKILL; a daemon thread watches the parent instead.
    """
    for name in THREAD_VARIABLES:
        os.environ[name] = "1"
    threading.Thread(target=_exit_with_parent, args=(parent,), daemon=True,
                     name="ppgp-parent-watch").start()


def _exit_with_parent(parent: int) -> None:
    while os.getppid() == parent:
        time.sleep(_PARENT_POLL)
    os._exit(1)


_POOLS: dict[tuple[int, int], ProcessPoolExecutor] = {}
"""The spawn pools of :meth:`LocalExecutor.map` by (owning process id, size), kept from one
call to the next (a campaign maps trials dozens of times; a spawned worker takes over a second
to import PyBullet and the planner) until an error closes one or the process exits."""


def _spawn_pool(workers: int) -> ProcessPoolExecutor:
    """This process's live spawn pool of ``workers`` processes (one BLAS thread each, each
    exiting with this process), started on first use."""
    key = (os.getpid(), workers)
    pool = _POOLS.get(key)
    if pool is None:
        with single_threaded_children():
            pool = ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn"),
                                       initializer=_init_worker, initargs=(os.getpid(),))
            # processes start on demand, inheriting the environment then: start them all now
            wait([pool.submit(os.getpid) for _ in range(workers)])
        _POOLS[key] = pool
    return pool


def _close_pool(workers: int) -> None:
    """Shut down and forget this process's pool of ``workers`` (its queued work cancelled, its
    running work waited for), so the next map starts from fresh processes."""
    pool = _POOLS.pop((os.getpid(), workers), None)
    if pool is not None:
        pool.shutdown(wait=True, cancel_futures=True)


@dataclass(frozen=True)
class LocalExecutor:
    """This machine: ``workers`` processes for leaf work (1: this process), coarse work one
    item after the other in this process. ``inner_workers``: the processes a unit of work may
    start by itself (a plan's robustness pool)."""

    workers: int = 1
    name = "local"
    ships = False
    """Work items run on this machine: a file they need is here (see :class:`RayExecutor`)."""

    @property
    def inner_workers(self) -> int:
        return self.workers

    def map(self, fn: Callable, common: tuple, items: Sequence[tuple],
            ) -> Iterator[tuple[int, Any]]:
        """(index, ``fn(*common, *item)``) for every item: in this process in item order
        (``workers`` 1, or one item), else from a spawn pool as they finish. Raises
        :class:`WorkerCrashed` (``lost``: the items in flight) if a pool process died."""
        workers = pool_size(self.workers, len(items))
        if workers == 1:
            for index, item in enumerate(items):
                yield index, fn(*common, *item)
            return
        queue = iter(enumerate(items))
        pending: dict = {}
        pool = _spawn_pool(workers)
        finished = False
        try:
            def fill():
                while len(pending) < 2 * workers:
                    index, item = next(queue, (None, None))
                    if index is None:
                        return
                    pending[pool.submit(fn, *common, *item)] = index

            fill()
            while pending:
                done, _ = wait(pending, return_when=FIRST_COMPLETED)
                for future in sorted(done, key=pending.get):
                    result = future.result()
                    yield pending.pop(future), result
                fill()
            finished = True
        except BrokenProcessPool:
            raise WorkerCrashed("a worker process died abruptly",
                                list(pending.values())) from None
        finally:
            if not finished:  # a crash, an error, or a consumer that stopped early
                _close_pool(workers)

    def each(self, fn: Callable, common: tuple, items: Sequence[tuple],
             say: Callable[[str], None], progress: Callable[[int, int], None] | None,
             ) -> Iterator[tuple[int, Any]]:
        """(index, ``fn(say, progress, *common, *item)``) for every item, one after the
        other in this process."""
        for index, item in enumerate(items):
            yield index, fn(say, progress, *common, *item)


def in_order(results: Iterable[tuple[int, Any]]) -> Iterator[Any]:
    """The values of (index, value) pairs (indices 0, 1, ... in any order) in index order, each
    as soon as every earlier one is in."""
    waiting: dict[int, Any] = {}
    done = 0
    for index, value in results:
        waiting[index] = value
        while done in waiting:
            yield waiting.pop(done)
            done += 1


# -------------------------------------------------------------------------------- Ray


def _ray():
    try:
        import ray
    except ImportError:
        raise PpgpError("--executor ray needs Ray: pip install 'ppgp[ray]'") from None
    return ray


def _run_batch(fn: Callable, common: tuple, items: Sequence[tuple]) -> list:
    """A Ray task of :meth:`RayExecutor.map`: ``fn(*common, *item)`` for each item."""
    return [fn(*common, *item) for item in items]


def _run_item(fn: Callable, relay, common: tuple, item: tuple) -> Any:
    """A Ray task of :meth:`RayExecutor.each`: one coarse item, talking through ``relay``."""
    return fn(_Relayed(relay, "say"), _Relayed(relay, "progress"), *common, *item)


@functools.lru_cache(maxsize=None)
def _remote(fn: Callable, retries: int):
    """``fn`` as a Ray remote function of one CPU, rerun ``retries`` times if its worker dies."""
    return _ray().remote(num_cpus=1, max_retries=retries, retry_exceptions=False)(fn)


class _Relay:
    """The driver's mailbox (a Ray actor of no CPU): messages and progress of running items,
    taken by the driver every :data:`_RELAY_POLL` seconds."""

    def __init__(self) -> None:
        self.events: list = []

    def say(self, message: str) -> None:
        self.events.append(("say", message))

    def progress(self, done: int, total: int) -> None:
        self.events.append(("progress", done, total))

    def take(self) -> list:
        events, self.events = self.events, []
        return events


@dataclass(frozen=True)
class _Relayed:
    """``say`` or ``progress`` inside a Ray task: a fire-and-forget call on the relay."""

    relay: Any
    method: str

    def __call__(self, *args) -> None:
        getattr(self.relay, self.method).remote(*args)


class _Progress:
    """Trials across the cluster: each ``progress(0, total)`` starts a run of ``total`` more
    trials, each ``progress(done, total)`` adds ``done``; the driver's ``progress`` callback
    gets the sums (with the running count again after a new total, which restarts a bar)."""

    def __init__(self, progress: Callable[[int, int], None] | None) -> None:
        self.progress, self.done, self.total = progress, 0, 0

    def __call__(self, done: int, total: int) -> None:
        if done == 0:
            self.total += total
            if self.progress:
                self.progress(self.done, self.total)
        else:
            self.done += done
            if self.progress:
                self.progress(done, self.total)


@dataclass(frozen=True)
class RayExecutor:
    """A Ray cluster (already connected: :func:`ray_executor`): leaf work in tasks of ``batch``
    items, coarse work one task per item, every task one CPU, rerun up to ``retries`` times
    when its worker process dies. A unit of work starts no processes of its own
    (``inner_workers`` 1): the cluster's CPUs are Ray's to schedule."""

    batch: int = BATCH
    retries: int = RETRIES
    name = "ray"
    inner_workers = 1
    ships = True
    """Work items may run on other machines: the files they need travel with them (the part
    body's coacd pieces, :func:`sim.body.ship_body`)."""

    def map(self, fn: Callable, common: tuple, items: Sequence[tuple],
            ) -> Iterator[tuple[int, Any]]:
        """(index, ``fn(*common, *item)``) for every item, in item order; every batch is
        scheduled at once (``common`` is put in the object store once)."""
        ray = _ray()
        if not items:
            return
        remote = _remote(_run_batch, self.retries)
        shared = ray.put(common)
        starts = range(0, len(items), self.batch)
        refs = [remote.remote(fn, shared, items[start:start + self.batch]) for start in starts]
        for start, ref in zip(starts, refs):
            lost = range(start, min(start + self.batch, len(items)))
            for offset, result in enumerate(self._get(ref, lost)):
                yield start + offset, result

    def each(self, fn: Callable, common: tuple, items: Sequence[tuple],
             say: Callable[[str], None], progress: Callable[[int, int], None] | None,
             ) -> Iterator[tuple[int, Any]]:
        """(index, ``fn(say, progress, *common, *item)``) for every item as the tasks finish;
        the items' ``say`` and ``progress`` calls reach ``say`` and ``progress`` here (the
        trials summed over the items, :class:`_Progress`), and each finished item is
        announced with the parts done, the trials done, their rate and an estimate."""
        ray = _ray()
        relay = ray.remote(num_cpus=0)(_Relay).remote()
        counts = _Progress(progress)
        try:
            remote = _remote(_run_item, self.retries)
            shared = ray.put(common)
            pending = {remote.remote(fn, relay, shared, item): index
                       for index, item in enumerate(items)}
            start = time.monotonic()
            while pending:
                ready, _ = ray.wait(list(pending), num_returns=1, timeout=_RELAY_POLL)
                self._forward(ray.get(relay.take.remote()), say, counts)
                for ref in ready:
                    index = pending.pop(ref)
                    result = self._get(ref, [index])
                    self._forward(ray.get(relay.take.remote()), say, counts)
                    done = len(items) - len(pending)
                    seconds = time.monotonic() - start
                    left = seconds / done * len(pending)
                    rate = counts.done / max(seconds, 1e-9)
                    say(f"{done} of {len(items)} parts done; {counts.done} trials done of "
                        f"{counts.total} started, {rate:.2f} trials/s"
                        + (f"; about {left / 60:.1f} min left" if pending else ""))
                    yield index, result
            self._forward(ray.get(relay.take.remote()), say, counts)  # the last words
        finally:
            ray.kill(relay)

    @staticmethod
    def _forward(events: list, say: Callable[[str], None], counts: _Progress) -> None:
        for kind, *args in events:
            if kind == "say":
                say(*args)
            else:
                counts(*args)

    def _get(self, ref, lost: Sequence[int]):
        """``ray.get(ref)``; a task whose worker died more than ``retries`` times becomes
        :class:`WorkerCrashed` naming the items ``lost``; a user mistake or a worker crash
        found inside the task is raised as itself (one line, as in a local run), any other
        error with the task's traceback."""
        ray = _ray()
        try:
            return ray.get(ref)
        except ray.exceptions.RayTaskError as err:
            if isinstance(err.cause, (PpgpError, WorkerCrashed)):
                raise err.cause from None
            raise
        except (ray.exceptions.WorkerCrashedError, ray.exceptions.NodeDiedError,
                ray.exceptions.OwnerDiedError) as err:
            raise WorkerCrashed(f"a Ray worker process died abruptly ({type(err).__name__}; "
                                f"the task was retried {self.retries} times)",
                                list(lost)) from None


@contextmanager
def ray_executor(address: str | None = None, num_cpus: int | None = None,
                 ) -> Iterator[RayExecutor]:
    """A :class:`RayExecutor` on the cluster at ``address`` (``ray start --head`` prints it;
    ``"auto"``: the one on this machine), or without it a local Ray of ``num_cpus`` CPUs
    (None: all of them) started here and shut down after. A process already connected
    (``ray.init`` called before) keeps its connection."""
    ray = _ray()
    started = not ray.is_initialized()
    if started:
        try:
            if address is not None:
                ray.init(address=address, log_to_driver=False)
            else:
                ray.init(num_cpus=num_cpus, include_dashboard=False, log_to_driver=False)
        except ConnectionError as err:
            raise PpgpError(f"--ray-address {address}: cannot connect to a Ray cluster there "
                            f"({err}); start one with 'ray start --head'") from None
    try:
        yield RayExecutor()
    finally:
        if started:
            ray.shutdown()


def open_executor(executor: str, ray_address: str | None, workers: int):
    """The executor a command asked for, as a context manager: ``"local"`` (``workers``
    processes; ``ray_address`` must be None), or ``"ray"`` (:func:`ray_executor`: the
    cluster at ``ray_address``, else a local Ray of ``workers`` CPUs)."""
    if executor not in EXECUTORS:
        raise PpgpError(f"--executor {executor!r}: give one of {', '.join(EXECUTORS)}")
    if executor == "local":
        if ray_address is not None:
            raise PpgpError("--ray-address goes with --executor ray")
        return _constant(LocalExecutor(workers))
    return ray_executor(ray_address, None if ray_address is not None else workers)


@contextmanager
def _constant(value):
    yield value
