"""The client of the planning service (``ppgp plan --service URL``, ``ppgp evaluate --service``).

Owner side: the true part stays here; what goes to the service is the upload package (under
the fixed file name ``part.ppgp``: a file name can itself be a secret) and the planning
request (:func:`planner.service.params.request_document`). Nothing but the standard library's
``urllib`` speaks HTTP here.

:meth:`ServiceClient.plan_bytes` uploads, polls and downloads: the bytes are those ``ppgp
plan`` writes locally for the same package, gripper, parameters and seed (the service runs the
same planner; the download is checked against the job's ``grasps_sha256``). Every failure is a
:class:`ServiceError` (a :class:`PpgpError`) of one line: the service unreachable, a refusal
(its status and message), a job that failed. A submission carries an ``Idempotency-Key``, so
a retry after a lost connection finds the job the first attempt made; connection errors are
retried a few times, and a full queue (429, 503) is waited out as its ``Retry-After`` says, up
to ``queue_wait`` seconds. An interrupted client resumes with :meth:`ServiceClient.wait` and
:meth:`ServiceClient.grasps` on the job id it was given (``ppgp plan --job ID``).
"""

from __future__ import annotations

import hashlib
import json
import os
import time
import urllib.error
import urllib.request
import uuid
from pathlib import Path
from typing import Callable

from planner.errors import PpgpError
from planner.package import UploadPackage, package_bytes, package_sha256, read_package
from planner.service.params import PlanParams, request_document
from planner.service.plan import Plan

TOKEN_ENV = "PPGP_TOKEN"
"""Environment variable holding a token, used when no token file is given."""
FINAL_STATES = ("done", "failed")


class ServiceError(PpgpError):
    """The service could not be reached, refused a request (``status``), or a job failed."""

    def __init__(self, message: str, status: int | None = None) -> None:
        super().__init__(" ".join(message.split()))
        self.status = status


def read_token(token_file: str | os.PathLike | None) -> str:
    """The token in ``token_file`` (its first line), else in ``$PPGP_TOKEN``; PpgpError if
    neither gives one."""
    if token_file is None:
        token = os.environ.get(TOKEN_ENV, "").strip()
        if not token:
            raise PpgpError(f"no token: give --token-file FILE or set {TOKEN_ENV} (the service's "
                            "operator makes one with 'ppgp serve --add-token NAME')")
        return token
    path = Path(token_file)
    try:
        lines = path.read_text(encoding="utf-8").split()
    except (OSError, UnicodeDecodeError) as err:
        raise PpgpError(f"token file {path} cannot be read: {err.strerror or err}") from None
    if not lines:
        raise PpgpError(f"token file {path} is empty: it should hold the token from 'ppgp serve "
                        "--add-token NAME'")
    return lines[0]


def _multipart(fields: list[tuple[str, str | None, str, bytes]]) -> tuple[bytes, str]:
    """A multipart/form-data body of (name, filename or None, content type, bytes) parts,
    and its Content-Type."""
    boundary = uuid.uuid4().hex
    chunks = []
    for name, filename, kind, data in fields:
        disposition = f'form-data; name="{name}"' + (f'; filename="{filename}"' if filename
                                                     else "")
        chunks += [f"--{boundary}\r\nContent-Disposition: {disposition}\r\nContent-Type: "
                   f"{kind}\r\n\r\n".encode(), data, b"\r\n"]
    chunks.append(f"--{boundary}--\r\n".encode())
    return b"".join(chunks), f"multipart/form-data; boundary={boundary}"


class ServiceClient:
    """A client of the planning service at ``url`` (``http://host:port`` or ``https://...``)
    with bearer ``token``.

    timeout : seconds per HTTP request; poll : seconds between status requests while waiting;
    queue_wait : longest total wait (s) for room in a full queue before giving up;
    retries : times a request that met a connection error is sent again (after 0.5, 1, 2 ... s)
    """

    def __init__(self, url: str, token: str, timeout: float = 60.0, poll: float = 0.5,
                 queue_wait: float = 600.0, retries: int = 3) -> None:
        if not isinstance(url, str) or not url.startswith(("http://", "https://")):
            raise PpgpError(f"service URL {url!r}: give http://HOST:PORT or https://HOST "
                            "(the address 'ppgp serve' or its TLS proxy listens on)")
        self.url = url.rstrip("/")
        self._token = token
        self.timeout, self.poll, self.queue_wait = timeout, poll, queue_wait
        self.retries = retries

    @classmethod
    def connect(cls, url: str, token_file: str | os.PathLike | None = None,
                **options) -> "ServiceClient":
        """A client of ``url`` with the token of ``token_file`` (else ``$PPGP_TOKEN``)."""
        return cls(url, read_token(token_file), **options)

    # --------------------------------------------------------------------------- HTTP

    def _request(self, method: str, path: str, body: bytes | None = None,
                 headers: dict | None = None) -> bytes:
        """The body of a successful response; ServiceError otherwise. Connection errors
        are retried ``retries`` times, 429 and 503 after their Retry-After."""
        headers = {"Authorization": f"Bearer {self._token}", **(headers or {})}
        deadline = time.monotonic() + self.queue_wait
        attempt = 0
        while True:
            request = urllib.request.Request(self.url + path, data=body, method=method,
                                             headers=headers)
            try:
                with urllib.request.urlopen(request, timeout=self.timeout) as response:
                    return response.read()
            except urllib.error.HTTPError as err:
                status, text = err.code, err.read()
                wait = err.headers.get("Retry-After", "")
                if status in (429, 503) and wait.isdigit() and \
                        time.monotonic() + int(wait) < deadline:
                    time.sleep(int(wait))
                    continue
                try:
                    message = json.loads(text)["error"]
                except (ValueError, KeyError, TypeError):
                    message = text.decode("utf-8", "replace")[:200] or err.reason
                raise ServiceError(f"the planning service refused {method} {path} "
                                   f"({status}): {message}", status) from None
            except OSError as err:  # URLError, a reset connection, a time-out
                attempt += 1
                if attempt > self.retries:
                    reason = getattr(err, "reason", err)
                    raise ServiceError(f"cannot reach the planning service at {self.url}: "
                                       f"{reason}") from None
                time.sleep(0.5 * 2 ** (attempt - 1))

    def _json(self, method: str, path: str, **kwargs) -> dict:
        return json.loads(self._request(method, path, **kwargs))

    # ------------------------------------------------------------------------ the API

    def health(self) -> dict:
        """``GET /v1/health``: status, version, workers, max_upload_bytes."""
        return self._json("GET", "/v1/health")

    def grippers(self) -> list[dict]:
        """The service's gripper presets (ppgp.gripper/1 objects)."""
        return self._json("GET", "/v1/grippers")["presets"]

    def submit(self, package: UploadPackage | str | os.PathLike | bytes,
               gripper="franka_hand", params: PlanParams | None = None,
               key: str | None = None) -> dict:
        """Upload ``package`` (read and checked here first) with ``gripper`` (a preset name
        or a ParallelJawGripper) and ``params``; the new job's status (``id``, ``state``).
        ``key`` (default: a new random one) is the Idempotency-Key: the same key returns the
        same job."""
        if not isinstance(package, UploadPackage):
            package = read_package(package)
        data = package_bytes(package)
        request = request_document(gripper, params if params is not None else PlanParams())
        body, kind = _multipart([
            ("params", None, "application/json", json.dumps(request).encode()),
            ("package", "part.ppgp", "application/octet-stream", data)])
        limit = self.health()["max_upload_bytes"]
        if len(body) > limit:  # refused before it is sent: a 413 mid-upload may look like a
            raise ServiceError(f"the upload is {len(body)} bytes, more than the service's "
                               f"limit of {limit} (413)", 413)  # reset connection
        status = self._json("POST", "/v1/plans", body=body, headers={
            "Content-Type": kind, "Idempotency-Key": key or uuid.uuid4().hex})
        if status.get("package_sha256") != package_sha256(package):
            raise ServiceError(f"job {status.get('id')} holds another package than the one "
                               "sent: the upload was damaged")
        return status

    def status(self, job_id: str) -> dict:
        """``GET /v1/plans/{id}``: state, progress, seconds, attempts, error."""
        return self._json("GET", f"/v1/plans/{job_id}")

    def wait(self, job_id: str, progress: Callable[[dict], None] | None = None,
             timeout: float | None = None) -> dict:
        """Poll the job until it is done (its status) or failed (ServiceError with its
        error); ``progress(status)`` after each poll; ServiceError after ``timeout`` s."""
        start = time.monotonic()
        while True:
            status = self.status(job_id)
            if progress is not None:
                progress(status)
            if status["state"] == "failed":
                raise ServiceError(f"job {job_id} failed: {status['error']}")
            if status["state"] == "done":
                return status
            if timeout is not None and time.monotonic() - start > timeout:
                raise ServiceError(f"job {job_id} is still {status['state']} after {timeout:g} "
                                   f"s: resume with the job id")
            time.sleep(self.poll)

    def grasps(self, job_id: str, status: dict | None = None) -> bytes:
        """The grasps.json bytes of a done job, checked against its ``grasps_sha256``."""
        status = status or self.status(job_id)
        data = self._request("GET", f"/v1/plans/{job_id}/grasps")
        if hashlib.sha256(data).hexdigest() != status["grasps_sha256"]:
            raise ServiceError(f"the grasps of job {job_id} arrived damaged (their sha256 is "
                               "not the job's): download them again")
        return data

    def delete(self, job_id: str) -> None:
        """Cancel job ``job_id`` if it is planned, and remove it from the service."""
        self._request("DELETE", f"/v1/plans/{job_id}")

    def plan_bytes(self, package, gripper="franka_hand", params: PlanParams | None = None,
                   progress: Callable[[dict], None] | None = None,
                   submitted: Callable[[dict], None] | None = None) -> bytes:
        """Plan ``package`` on the service: submit, wait, download; the grasps.json bytes.
        ``submitted(status)`` is called once the job exists (its ``id`` resumes it)."""
        status = self.submit(package, gripper, params)
        if submitted is not None:
            submitted(status)
        done = self.wait(status["id"], progress)
        return self.grasps(status["id"], done)

    def plan(self, package, gripper="franka_hand", params: PlanParams | None = None,
             progress: Callable[[dict], None] | None = None):
        """:meth:`plan_bytes` as a :class:`~planner.service.plan.Plan` (whose ``to_json()``
        is the downloaded bytes)."""
        return Plan(json.loads(self.plan_bytes(package, gripper, params, progress)))
