"""A planning worker process: ``python -m planner.service.http.worker PARENT_PID``.

The server (:mod:`planner.service.http.runner`) starts one per worker slot and keeps it for job
after job. Protocol, one JSON object per line:

- stdin, one per job: ``{"job", "package" (path), "result" (path), "request" (the planning
  request, :func:`planner.service.params.read_request`)}``;
- stdout, per job: ``{"job", "poses_done", "poses_total"}`` and ``{"job", "candidates_done",
  "candidates_total"}`` as planning goes (candidates of the current pose), then either
  ``{"job", "done": true, "grasps_sha256"}`` once the result file is written (atomically,
  the bytes ``ppgp plan`` writes for the same package, request and seed) or ``{"job",
  "error"}`` with one line (a user error, such as a package no pose of which is planned).

The worker dies with its server: on Linux the kernel kills it when the server thread that
started it ends (``PR_SET_PDEATHSIG``); elsewhere a watchdog thread sees the parent gone. A
server killed while a worker plans therefore never leaves a worker behind that could finish
a job the restarted server plans again.
"""

from __future__ import annotations

import ctypes
import json
import os
import signal
import sys
import threading
import time
import traceback

from grippers.errors import GripperError
from planner.errors import PpgpError
from planner.service.params import read_request
from planner.service.plan import plan_package

_PR_SET_PDEATHSIG = 1


def _die_with(parent: int) -> None:
    """End this process when ``parent`` ends."""
    if sys.platform.startswith("linux"):
        ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)
    else:
        def watch() -> None:
            while os.getppid() == parent:
                time.sleep(0.5)
            os._exit(1)

        threading.Thread(target=watch, daemon=True).start()
    if os.getppid() != parent:  # the parent died before the line above
        os._exit(1)


def _run(spec: dict, send) -> None:
    job = spec["job"]
    candidates = {"done": 0}

    def poses_done(done: int, total: int) -> None:
        candidates["done"] = 0
        send({"job": job, "poses_done": done, "poses_total": total})

    def progress(looked: int, total: int) -> None:
        candidates["done"] += looked
        send({"job": job, "candidates_done": candidates["done"], "candidates_total": total})

    try:
        gripper, params = read_request(spec["request"])
        plan = plan_package(spec["package"], gripper, params, progress=progress,
                            poses_done=poses_done)
        plan.write(spec["result"])
        send({"job": job, "done": True, "grasps_sha256": plan.sha256})
    except (PpgpError, GripperError) as err:
        send({"job": job, "error": " ".join(str(err).split())})
    except Exception as err:  # a bug: the job fails, the worker goes on
        traceback.print_exc()
        send({"job": job, "error": f"internal error in the planner ({type(err).__name__}); "
                                   "see the server log"})


def main(argv: list[str]) -> int:
    _die_with(int(argv[0]))
    out = os.fdopen(os.dup(sys.stdout.fileno()), "w", encoding="utf-8", buffering=1)
    sys.stdout = sys.stderr  # the protocol owns stdout: any stray print goes to the log

    def send(message: dict) -> None:
        out.write(json.dumps(message) + "\n")

    send({"ready": True})
    for line in sys.stdin:
        _run(json.loads(line), send)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
