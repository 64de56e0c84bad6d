"""``serve()``: the planning service on a socket (uvicorn), with its worker slots.

At start the job table is recovered (jobs left running by a killed server are queued again,
files no job names removed), the worker slots start, then uvicorn serves the app until SIGINT
or SIGTERM; the slots' workers are then stopped (the function returns), and the jobs they
planned are queued again at the next start.
"""

from __future__ import annotations

import os
import signal
import socket
from typing import Callable

import uvicorn

from planner.errors import PpgpError
from planner.service.http.app import Limits, create_app
from planner.service.http.runner import Runner
from planner.service.http.store import JobStore
from planner.service.http.tokens import TokenBook

LOOPBACK = ("127.0.0.1", "localhost", "::1")


def bind(host: str, port: int) -> socket.socket:
    """A listening TCP socket on ``host``:``port`` (port 0: a free port); PpgpError if the
    address cannot be had."""
    try:
        family = socket.AF_INET6 if ":" in host else socket.AF_INET
        sock = socket.socket(family, socket.SOCK_STREAM)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        sock.bind((host, port))
        sock.listen(128)
    except OSError as err:
        raise PpgpError(f"cannot listen on {host}:{port}: {err.strerror or err}") from None
    sock.set_inheritable(True)
    return sock


def _stopped(signum, frame) -> None:
    raise SystemExit(0)


def serve(data: str | os.PathLike, tokens_file: str | os.PathLike, host: str, port: int,
          limits: Limits, say: Callable[[str], None]) -> None:
    """Serve the planning API on ``host``:``port`` with jobs in ``data`` until stopped."""
    tokens = TokenBook(tokens_file)
    if not len(tokens):
        raise PpgpError(f"tokens file {tokens_file} holds no token: add one with "
                        "'ppgp serve --add-token NAME' first")
    store = JobStore(data)
    sock = bind(host, port)
    requeued = store.recover()
    runner = Runner(store, limits.workers)
    app = create_app(store, runner, tokens, limits)
    config = uvicorn.Config(app, log_level="info", access_log=True, lifespan="off",
                            timeout_graceful_shutdown=5)
    server = uvicorn.Server(config)
    bound_host, bound_port = sock.getsockname()[:2]
    counts = store.counts()
    say(f"serving on http://{bound_host}:{bound_port} (OpenAPI: /v1/openapi.json), jobs in "
        f"{data}: {counts['queued']} queued ({requeued} of them requeued after a stop), "
        f"{counts['done']} done; {limits.workers} worker(s)")
    if host not in LOOPBACK:
        say("plain HTTP on a non-loopback address: put the service behind a TLS reverse "
            "proxy (docs/service.md)")
    for stop in (signal.SIGINT, signal.SIGTERM):  # uvicorn shuts down, then raises the
        signal.signal(stop, _stopped)            # signal again: here, for the finally below
    runner.start()
    try:
        server.run(sockets=[sock])
    finally:
        runner.stop()
        store.close()
        sock.close()
