"""The HTTP API of the planning service (FastAPI; OpenAPI at ``/v1/openapi.json``).

Routes (every one but ``/v1/health`` and the OpenAPI document needs ``Authorization: Bearer
<token>``; docs/service.md has examples):

- ``POST /v1/plans``: ``multipart/form-data`` with a file part ``package`` (the upload package,
  ``application/octet-stream`` or ``application/zip``) and an optional part ``params``, the
  planning request as JSON (:mod:`planner.service.params`); ``202`` with the job's status.
  An ``Idempotency-Key`` header (1 to 200 visible ASCII characters) makes a retry of the same
  upload return the same job (``202`` again, never a second job).
- ``GET /v1/plans/{id}``: the job's status: ``state`` (queued, running, done, failed),
  ``progress`` (``poses_done`` of ``poses_total``, and the candidates looked at in the
  current pose), times and seconds, ``attempts``, ``grasps_sha256`` once done, ``error`` if
  failed.
- ``GET /v1/plans/{id}/grasps``: the grasps.json bytes (``409`` until the job is done).
- ``DELETE /v1/plans/{id}``: cancel the job if it is planned, and remove it (``204``).
- ``GET /v1/grippers``: the gripper presets; ``GET /v1/health``: liveness, version, limits.

Every refusal is JSON ``{"status": N, "error": "<one line>"}``: 400 a malformed request (a
broken multipart body, a missing part, params that are not JSON, a bad Idempotency-Key), 401
no token or an unknown one, 404 no such job (also another token's), 409 grasps of a job not
done, 413 a body over the upload limit (refused from its Content-Length before it is read, or
as soon as the bytes read pass the limit), 415 a body that is not multipart/form-data or a
package part of another type, 422 a package the strict reader refuses or parameters
``ppgp plan`` would refuse (the same message), 429 the token's queue is full and 503 the
server's (both with ``Retry-After``), 500 a bug.
"""

from __future__ import annotations

import hashlib
import json
import logging
import math
import re
import time
from dataclasses import dataclass

from fastapi import Depends, FastAPI, Header, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse, Response
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer
from starlette.concurrency import run_in_threadpool
from starlette.datastructures import UploadFile
from starlette.exceptions import HTTPException
from starlette.formparsers import MultiPartException, MultiPartParser

from grippers import list_presets, load_gripper
from grippers.errors import GripperError
from planner import __version__
from planner.errors import PpgpError
from planner.jsonio import loads_strict
from planner.package import package_sha256, read_package
from planner.service.http.runner import Runner
from planner.service.http.store import Job, JobStore, KeyReused, QueueFull
from planner.service.http.tokens import TokenBook
from planner.service.params import planned_poses, read_request, request_document

log = logging.getLogger("planner.service.http")

FORMAT = "ppgp.service/1"
PACKAGE_TYPES = ("application/octet-stream", "application/zip", "application/x-zip-compressed")
_KEY = re.compile(r"[\x21-\x7e]{1,200}")


@dataclass(frozen=True)
class Limits:
    """Bounds of the service: ``max_upload`` bytes per request body, ``per_token`` active
    (queued or running) jobs per token, ``total`` active jobs in all, ``workers`` slots."""

    max_upload: int = 64 * 1024 * 1024
    per_token: int = 16
    total: int = 256
    workers: int = 1


class ApiError(Exception):
    """A refusal: HTTP ``status`` and one line of text (and extra response headers)."""

    def __init__(self, status: int, message: str, headers: dict | None = None) -> None:
        super().__init__(message)
        self.status, self.message, self.headers = status, " ".join(message.split()), headers


class _TooLarge(Exception):
    pass


def _refusal(status: int, message: str, headers: dict | None = None) -> JSONResponse:
    return JSONResponse({"status": status, "error": " ".join(message.split())},
                        status_code=status, headers=headers)


def _iso(t: float | None) -> str | None:
    if t is None:
        return None
    return time.strftime("%Y-%m-%dT%H:%M:%S", time.gmtime(t)) + f".{int(t % 1 * 1000):03d}Z"


def _status(job: Job, progress: dict, now: float) -> dict:
    """The status document of ``job`` (``progress``: what its worker reported)."""
    if job.state == "done":
        progress = {"poses_done": job.poses_total, "poses_total": job.poses_total}
    elif job.state != "running" or not progress:
        progress = {"poses_done": 0, "poses_total": job.poses_total}
    started = job.started if job.state != "queued" else None
    return {
        "id": job.id,
        "state": job.state,
        "progress": progress,
        "created": _iso(job.created),
        "started": _iso(started),
        "finished": _iso(job.finished),
        "seconds": {
            "queued": round((started or now) - job.created, 3),
            "running": None if started is None else round((job.finished or now) - started, 3),
        },
        "attempts": job.attempts,
        "package_sha256": job.package_sha256,
        "grasps_sha256": job.grasps_sha256,
        "error": job.error,
    }


def _check_length(request: Request, limit: int) -> None:
    """Refuse a declared Content-Length over ``limit`` before a byte of the body is read."""
    declared = request.headers.get("content-length")
    if declared is not None:
        if not declared.isdigit():
            raise ApiError(400, f"Content-Length {declared!r} is not a byte count")
        if int(declared) > limit:
            raise ApiError(413, f"the request body is {int(declared)} bytes, more than this "
                                f"service's limit of {limit}")


async def _bounded(request: Request, limit: int):
    """The request body as a stream that raises _TooLarge once more than ``limit`` bytes
    came."""
    seen = 0
    async for chunk in request.stream():
        seen += len(chunk)
        if seen > limit:
            raise _TooLarge()
        yield chunk


_UPLOAD_BODY = {
    "required": True,
    "content": {"multipart/form-data": {"schema": {
        "type": "object", "required": ["package"],
        "properties": {
            "package": {"type": "string", "format": "binary",
                        "description": "The upload package (part.ppgp, ppgp.package/1)."},
            "params": {"type": "string", "description": (
                "The planning request as JSON: gripper (a preset name or a ppgp.gripper/1 "
                "object) and any of n, tau, metric, eps, min_prob, min_width, contact_cap, "
                "backoff, clearance, clearance_margin, seed, samples, mu, sigma_*; defaults "
                "as ppgp plan.")},
        }}}},
}


def create_app(store: JobStore, runner: Runner, tokens: TokenBook, limits: Limits) -> FastAPI:
    """The FastAPI application over ``store`` and ``runner``, authenticating with ``tokens``."""
    app = FastAPI(title="ppgp planning service", version=__version__,
                  description="Grasp planning as a service: upload a masked part package, get "
                              "grasps. See docs/service.md.",
                  openapi_url="/v1/openapi.json", docs_url=None, redoc_url=None)
    bearer = HTTPBearer(auto_error=False, description="A token from ppgp serve --add-token")

    @app.exception_handler(ApiError)
    async def api_error(request: Request, err: ApiError):
        return _refusal(err.status, err.message, err.headers)

    @app.exception_handler(HTTPException)
    async def http_error(request: Request, err: HTTPException):
        message = {404: f"no such route: {request.method} {request.url.path}",
                   405: f"method {request.method} is not allowed on {request.url.path}"}
        return _refusal(err.status_code, message.get(err.status_code, str(err.detail)),
                        getattr(err, "headers", None))

    @app.exception_handler(RequestValidationError)
    async def validation_error(request: Request, err: RequestValidationError):
        first = err.errors()[0] if err.errors() else {}
        where = ".".join(str(x) for x in first.get("loc", ()))
        return _refusal(400, f"bad request: {where}: {first.get('msg', 'invalid')}")

    @app.exception_handler(Exception)
    async def internal_error(request: Request, err: Exception):
        log.exception("internal error on %s %s", request.method, request.url.path)
        return _refusal(500, "internal error of the service; see the server log")

    def owner(credentials: HTTPAuthorizationCredentials | None = Depends(bearer)) -> str:
        if credentials is None:
            raise ApiError(401, "no bearer token: send 'Authorization: Bearer <token>' (ppgp "
                                "serve --add-token NAME makes one)",
                           {"WWW-Authenticate": "Bearer"})
        name = tokens.owner(credentials.credentials)
        if name is None:
            raise ApiError(401, "unknown or revoked token", {"WWW-Authenticate": "Bearer"})
        return name

    def missing(job_id: str) -> ApiError:
        return ApiError(404, f"no job {job_id} (it never was, was deleted, or belongs to "
                             "another token)")

    def own_job(job_id: str, who: str) -> Job:
        job = store.get(who, job_id)
        if job is None:
            raise missing(job_id)
        return job

    def retry_after() -> dict:
        recent = store.recent_seconds()
        return {"Retry-After": str(min(60, max(1, math.ceil(recent or 5.0))))}

    @app.get("/v1/health", summary="Liveness, version and limits (no token needed)")
    def health() -> dict:
        return {"format": FORMAT, "status": "ok", "version": __version__,
                "workers": limits.workers, "max_upload_bytes": limits.max_upload}

    @app.get("/v1/grippers", summary="The gripper presets (ppgp.gripper/1 objects)")
    def grippers(who: str = Depends(owner)) -> dict:
        return {"presets": [load_gripper(name).to_dict() for name in list_presets()]}

    @app.post("/v1/plans", status_code=202, summary="Upload a package and queue its planning",
              openapi_extra={"requestBody": _UPLOAD_BODY})
    async def submit(request: Request, who: str = Depends(owner),
                     idempotency_key: str | None = Header(None)) -> dict:
        if idempotency_key is not None and not _KEY.fullmatch(idempotency_key):
            raise ApiError(400, "Idempotency-Key must be 1 to 200 visible ASCII characters")
        kind = request.headers.get("content-type", "")
        if kind.split(";")[0].strip().lower() != "multipart/form-data":
            raise ApiError(415, f"the body is {kind or 'untyped'}: send multipart/form-data "
                                "with a file part 'package' and a part 'params' (JSON)")
        _check_length(request, limits.max_upload)
        if "boundary=" not in kind:
            raise ApiError(400, "the multipart/form-data Content-Type names no boundary")
        parser = MultiPartParser(request.headers, _bounded(request, limits.max_upload),
                                 max_files=1, max_fields=1, max_part_size=1024 * 1024)
        try:
            form = await parser.parse()
        except _TooLarge:
            raise ApiError(413, f"the request body passed this service's limit of "
                                f"{limits.max_upload} bytes") from None
        except MultiPartException as err:
            raise ApiError(400, f"the multipart body is malformed: {err.message}") from None
        upload = form.get("package")
        if not isinstance(upload, UploadFile):
            raise ApiError(400, "no file part 'package': send the upload package as a file "
                                "part named package")
        if upload.content_type and upload.content_type.split(";")[0] not in PACKAGE_TYPES:
            raise ApiError(415, f"the package part is {upload.content_type}: send "
                                f"{' or '.join(PACKAGE_TYPES[:2])}")
        text = form.get("params", "{}")
        if not isinstance(text, str):
            raise ApiError(400, "the part 'params' must be JSON text, not a file")
        try:
            raw = loads_strict(text)
        except ValueError as err:
            raise ApiError(400, f"params is not valid JSON: {' '.join(str(err).split())}") \
                from None
        data = await upload.read()
        await form.close()

        def check():
            package = read_package(data)
            gripper, params = read_request(raw)
            poses = planned_poses(package, params.min_prob, params.keep_fallen)
            return package, gripper, params, poses

        try:
            package, gripper, params, poses = await run_in_threadpool(check)
        except (PpgpError, GripperError) as err:
            raise ApiError(422, str(err)) from None
        plan_request = request_document(gripper, params)
        request_sha = hashlib.sha256(hashlib.sha256(data).digest() + json.dumps(
            plan_request, sort_keys=True).encode()).hexdigest()
        try:
            job, created = await run_in_threadpool(
                store.submit, who, idempotency_key, request_sha, data, package_sha256(package),
                plan_request, len(poses), limits.per_token, limits.total)
        except QueueFull as full:
            if full.scope == "token":
                raise ApiError(429, f"this token has {full.limit} jobs queued or running, its "
                                    "limit: retry later", retry_after()) from None
            raise ApiError(503, f"the service has {full.limit} jobs queued or running, its "
                                "limit: retry later", retry_after()) from None
        except KeyReused:
            raise ApiError(422, "this Idempotency-Key was sent with another package or other "
                                "parameters: use a new key for a new job") from None
        if created:
            runner.wake()
        return _status(job, runner.progress(job.id), time.time())

    @app.get("/v1/plans/{job_id}", summary="A job's state, progress and timings")
    def status(job_id: str, who: str = Depends(owner)) -> dict:
        job = own_job(job_id, who)
        return _status(job, runner.progress(job.id), time.time())

    @app.get("/v1/plans/{job_id}/grasps", summary="A done job's grasps.json",
             response_class=Response,
             responses={200: {"content": {"application/json": {}},
                              "description": "grasps.json (ppgp.grasps/1), byte for byte"}})
    def grasps(job_id: str, who: str = Depends(owner)) -> Response:
        job = own_job(job_id, who)
        if job.state != "done":
            reason = f": {job.error}" if job.state == "failed" else ""
            raise ApiError(409, f"job {job_id} is {job.state}{reason}")
        data = store.result_path(job_id).read_bytes()
        return Response(data, media_type="application/json",
                        headers={"ETag": f'"{job.grasps_sha256}"'})

    @app.delete("/v1/plans/{job_id}", status_code=204, summary="Cancel and remove a job",
                response_class=Response)
    def delete(job_id: str, who: str = Depends(owner)) -> Response:
        if not store.delete(who, job_id):
            raise missing(job_id)
        runner.cancel(job_id)
        store.result_path(job_id).unlink(missing_ok=True)
        return Response(status_code=204)

    return app
