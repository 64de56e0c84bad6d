"""The worker slots of the planning service: each plans queued jobs, one at a time.

A slot is a thread that owns one worker process (:mod:`planner.service.http.worker`, kept
from job to job: its imports cost about a second). The thread claims the oldest queued job
(:meth:`JobStore.claim`), sends it to its worker, keeps the progress the worker reports, and
records the result: done (the worker wrote the result file) or failed (one line). A worker that
dies (killed to cancel its job, or crashed) is started again for the next job; a job whose
worker crashed is failed with the exit status. Planning inside a job uses one process: results
do not depend on it, and W slots keep W CPUs busy.
"""

from __future__ import annotations

import json
import logging
import os
import subprocess
import sys
import threading
from dataclasses import dataclass, field

from planner.service.http.store import Job, JobStore

log = logging.getLogger("planner.service.http")


@dataclass
class _Slot:
    process: subprocess.Popen | None = None
    job: Job | None = None
    cancelled: bool = False
    progress: dict = field(default_factory=dict)
    lock: threading.Lock = field(default_factory=threading.Lock)
    """Held while the slot takes a job or lets it go, and while a job is cancelled."""


class Runner:
    """``workers`` slots planning the jobs of ``store``; :meth:`start` them, :meth:`wake` them
    after a submission, :meth:`stop` at shutdown (running jobs stay running in the table and
    are queued again at the next start)."""

    def __init__(self, store: JobStore, workers: int) -> None:
        self.store = store
        self._slots = [_Slot() for _ in range(workers)]
        self._wake = threading.Condition()
        self._stopping = False
        self._threads: list[threading.Thread] = []

    def start(self) -> None:
        for k, slot in enumerate(self._slots):
            thread = threading.Thread(target=self._loop, args=(slot,), daemon=True,
                                      name=f"ppgp-worker-slot-{k}")
            thread.start()
            self._threads.append(thread)

    def wake(self) -> None:
        with self._wake:
            self._wake.notify_all()

    def progress(self, job_id: str) -> dict:
        """The latest progress a worker reported for a running job ({} if none)."""
        for slot in self._slots:
            job = slot.job
            if job is not None and job.id == job_id:
                return dict(slot.progress)
        return {}

    def cancel(self, job_id: str) -> None:
        """Stop planning ``job_id`` if a worker plans it (its worker is killed and waited
        for, so it writes no file afterwards). Call it after the job's row is deleted: then
        no slot can take the job any more, and one that took it is found here."""
        for slot in self._slots:
            with slot.lock:
                job, process = slot.job, slot.process
                if job is not None and job.id == job_id and process is not None:
                    slot.cancelled = True
                    process.kill()
                    process.wait()

    def stop(self) -> None:
        self._stopping = True
        self.wake()
        for slot in self._slots:
            if slot.process is not None:
                slot.process.kill()
                slot.process.wait()
        for thread in self._threads:
            thread.join(timeout=5)

    # ------------------------------------------------------------------------ a slot

    def _spawn(self) -> subprocess.Popen:
        process = subprocess.Popen(
            [sys.executable, "-m", "planner.service.http.worker", str(os.getpid())],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, encoding="utf-8",
            bufsize=1)
        ready = process.stdout.readline()
        if json.loads(ready or "{}").get("ready") is not True:
            process.kill()
            process.wait()
            raise RuntimeError(f"a planning worker did not start (exit {process.returncode})")
        return process

    def _take(self, slot: _Slot) -> Job | None:
        """Claim the next queued job for ``slot`` (waiting for one); None when stopping."""
        with self._wake:
            while not self._stopping:
                with slot.lock:
                    job = self.store.claim()
                    if job is not None:
                        slot.job, slot.cancelled = job, False
                        slot.progress = {"poses_done": 0, "poses_total": job.poses_total}
                        return job
                self._wake.wait(timeout=1.0)
        return None

    def _loop(self, slot: _Slot) -> None:
        while True:
            job = self._take(slot)
            if job is None:
                return
            try:
                self._plan(slot, job)
            except Exception:  # a bug of the server: log it, fail the job, keep serving
                log.exception("planning job %s failed", job.id)
                self.store.fail(job, "internal error of the service; see the server log")
            finally:
                with slot.lock:
                    slot.job = None

    def _plan(self, slot: _Slot, job: Job) -> None:
        if slot.process is None or slot.process.poll() is not None:
            slot.process = self._spawn()
        process = slot.process
        spec = {"job": job.id, "package": str(self.store.package_path(job.id)),
                "result": str(self.store.result_path(job.id)), "request": job.request}
        try:
            process.stdin.write(json.dumps(spec) + "\n")
            process.stdin.flush()
        except OSError:
            pass  # the worker died: its stdout ends below
        for line in process.stdout:
            message = json.loads(line)
            if message.get("job") != job.id:
                continue
            if "done" in message:
                self.store.finish(job, message["grasps_sha256"])
                return
            if "error" in message:
                self.store.fail(job, message["error"])
                return
            slot.progress.update({k: v for k, v in message.items() if k != "job"})
        status = process.wait()
        slot.process = None
        if slot.cancelled or self._stopping:
            return
        self.store.fail(job, f"the planning worker ended with status {status} while planning "
                             "this job")
