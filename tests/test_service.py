"""The planning service over HTTP (``ppgp serve``) and its client, on loopback only.

Real servers in subprocesses (free ports, data folders under tmp_path), a real package
(builtin:flange masked with a hull over its bolt circle), real planning, small settings: the
plans of a few candidates take a fraction of a second each. Every wait has a deadline.
"""

from __future__ import annotations

import io
import json
import os
import re
import signal
import sqlite3
import subprocess
import sys
import time
import urllib.error
import urllib.request
import zipfile
from pathlib import Path

import numpy as np
import pytest

from planner.errors import PpgpError
from planner.owner.client import ServiceClient, ServiceError, _multipart
from planner.package import package_bytes, write_package
from planner.service.params import PlanParams, RobustnessParams
from planner.service.plan import plan_package
from tests.conftest import REPO
from tests.helpers import assert_user_error, run_cli

SMALL = PlanParams(n=3, min_prob=0.45, contact_cap=800, robustness=RobustnessParams(samples=5))
"""Plans of the top pose from 800 contacts: about 0.4 s."""
MEDIUM = PlanParams(n=5, seed=1, contact_cap=2000, robustness=RobustnessParams(samples=5))
"""Both poses from 2000 contacts: about 0.6 s."""
SLOW = PlanParams(n=5, seed=1, robustness=RobustnessParams(samples=5))
"""Both poses from every contact: about 3 s, long enough to stay queued or running while a
test looks (such jobs are deleted, not waited for)."""
FORBIDDEN_IN_SERVER = ("planner.owner", "sim", "pybullet", "matplotlib", "coacd", "trimesh",
                       "embreex", "manifold3d", "planner.service.plan")
"""What the server process never imports: the owner's side, the harness, any mesh loader
(trimesh and the geometry it brings are the workers' alone)."""

_SERVER = """
import json, sys
from ppgp.cli import main
try:
    main(sys.argv[2:], prog_name="ppgp")
finally:
    with open(sys.argv[1], "w") as fh:
        json.dump(sorted(sys.modules), fh)
"""


class Served:
    """``ppgp serve --data DATA --port 0 ARGS`` in a subprocess that records its sys.modules
    when it ends; ``url`` once it listens."""

    def __init__(self, data: Path, *args: str) -> None:
        self.data = data
        self.modules_file = data.parent / f"{data.name}.modules.json"
        self.log = data.parent / f"{data.name}.log"
        started = self._started()
        with open(self.log, "ab") as log:
            self.process = subprocess.Popen(
                [sys.executable, "-c", _SERVER, str(self.modules_file), "serve", "--data",
                 str(data), "--port", "0", *args], cwd=REPO, stdout=log,
                stderr=subprocess.STDOUT, env={**os.environ, "PYTHONUNBUFFERED": "1"})
        deadline = time.monotonic() + 60
        while len(self._started()) == len(started):
            if self.process.poll() is not None or time.monotonic() > deadline:
                raise AssertionError(f"the server did not start:\n{self.log.read_text()}")
            time.sleep(0.05)
        self.url = self._started()[-1]

    def _started(self) -> list[str]:
        """The URLs of the servers that have logged here so far."""
        text = self.log.read_text() if self.log.exists() else ""
        return re.findall(r"serving on (http://\S+)", text)

    def stop(self, sig: int = signal.SIGTERM) -> None:
        self.process.send_signal(sig)
        self.process.wait(timeout=30)

    def modules(self) -> list[str]:
        return json.loads(self.modules_file.read_text())


def add_token(data: Path, name: str) -> str:
    result = run_cli("serve", "--data", data, "--add-token", name)
    assert result.exit_code == 0, result.stderr
    return result.stdout.strip()


def wait_for(condition, what: str, seconds: float = 60.0):
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        value = condition()
        if value:
            return value
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


@pytest.fixture(scope="module")
def flange_hull(tmp_path_factory):
    """builtin:flange with its bolt circle masked by a hull: (package, its file)."""
    from planner.owner.labels import make_labels
    from planner.owner.masking import mask_part
    from planner.owner.part import load_part
    from planner.owner.stable_poses import part_stable_poses
    from planner.owner.upload import build_package

    part = load_part("builtin:flange")
    labels = make_labels(part, [{"kind": "feature", "name": "bolt_circle"}])
    package = build_package(part, mask_part(part, labels.private, "hull"),
                            part_stable_poses(part))
    path = tmp_path_factory.mktemp("package") / "flange.ppgp"
    write_package(path, package)
    return package, path


@pytest.fixture(scope="module")
def local_small(flange_hull):
    """The bytes local planning writes for the package with SMALL."""
    return plan_package(flange_hull[0], "franka_hand", SMALL).to_json().encode()


@pytest.fixture(scope="module")
def service(tmp_path_factory):
    """A server with two tokens (alice, bob), a 400 kB upload limit and small queues:
    (served, {name: token file}, {name: token})."""
    root = tmp_path_factory.mktemp("service")
    data = root / "data"
    tokens = {name: add_token(data, name) for name in ("alice", "bob")}
    files = {}
    for name, token in tokens.items():
        files[name] = root / f"{name}.token"
        files[name].write_text(token + "\n")
    served = Served(data, "--max-upload", "400000", "--max-jobs-per-token", "3",
                    "--max-jobs", "4")
    yield served, files, tokens
    if served.process.poll() is None:
        served.stop()


def client(service, name: str = "alice", **options) -> ServiceClient:
    served, _, tokens = service
    return ServiceClient(served.url, tokens[name], poll=0.05, **options)


def post(url: str, token: str | None, body: bytes, kind: str, headers: dict | None = None):
    """(status, JSON body, headers) of a raw POST /v1/plans."""
    headers = {"Content-Type": kind, **(headers or {})}
    if token is not None:
        headers["Authorization"] = f"Bearer {token}"
    request = urllib.request.Request(url + "/v1/plans", data=body, method="POST",
                                     headers=headers)
    try:
        with urllib.request.urlopen(request, timeout=60) as response:
            return response.status, json.loads(response.read()), response.headers
    except urllib.error.HTTPError as err:
        return err.code, json.loads(err.read()), err.headers


def upload(package: bytes, params: dict | None = None, package_type="application/octet-stream"):
    """A multipart body (and its Content-Type) of a package and a planning request."""
    return _multipart([("params", None, "application/json",
                        json.dumps(params if params is not None else {}).encode()),
                       ("package", "part.ppgp", package_type, package)])


# ------------------------------------------------------------------------------ end to end


def test_ppgp_plan_through_the_service_writes_the_bytes_of_local_planning(service, flange_hull,
                                                                          tmp_path):
    served, files, _ = service
    _, path = flange_hull
    options = ["--n", "3", "--samples", "5", "--min-prob", "0.45", "--seed", "2"]
    local, remote, resumed = tmp_path / "local.json", tmp_path / "remote.json", tmp_path / "r.json"
    assert run_cli("plan", path, *options, "-o", local).exit_code == 0
    result = run_cli("plan", path, *options, "--service", served.url, "--token-file",
                     files["alice"], "-o", remote)
    assert result.exit_code == 0, result.stderr
    assert remote.read_bytes() == local.read_bytes()
    job = re.search(r"job (\w+) submitted", result.stderr).group(1)
    again = run_cli("plan", path, "--service", served.url, "--token-file", files["alice"],
                    "--job", job, "-o", resumed)
    assert again.exit_code == 0, again.stderr
    assert resumed.read_bytes() == local.read_bytes()


def test_the_python_client_plans_as_plan_package_and_a_key_makes_one_job(service, flange_hull,
                                                                         local_small):
    package, _ = flange_hull
    alice = client(service)
    plan = alice.plan(package, "franka_hand", SMALL)
    assert plan.to_json().encode() == local_small
    first = alice.submit(package, "franka_hand", SMALL, key="retry-me")
    second = alice.submit(package, "franka_hand", SMALL, key="retry-me")
    assert first["id"] == second["id"]
    with pytest.raises(ServiceError, match=r"\(422\).*Idempotency-Key"):
        alice.submit(package, "franka_hand", PlanParams(n=4, min_prob=0.45), key="retry-me")
    done = alice.wait(first["id"])
    assert done["progress"] == {"poses_done": 1, "poses_total": 1}
    assert done["attempts"] == 1 and done["seconds"]["running"] > 0
    assert alice.grasps(first["id"]) == local_small
    assert {g["name"] for g in alice.grippers()} >= {"franka_hand", "robotiq_2f85"}


def test_a_job_is_its_token_s_alone_and_a_bad_token_gets_401(service, flange_hull):
    package, _ = flange_hull
    served, _, tokens = service
    job = client(service).submit(package, "franka_hand", SMALL)["id"]
    body, kind = upload(package_bytes(package))
    assert post(served.url, None, body, kind)[:2] == (401, {
        "status": 401, "error": "no bearer token: send 'Authorization: Bearer <token>' (ppgp "
                                "serve --add-token NAME makes one)"})
    status, answer, headers = post(served.url, "ppgp_not-a-token", body, kind)
    assert (status, answer["error"], headers["WWW-Authenticate"]) == (
        401, "unknown or revoked token", "Bearer")
    bob = client(service, "bob")
    for call in (bob.status, bob.grasps, bob.delete):
        with pytest.raises(ServiceError, match=rf"\(404\): no job {job}") as err:
            call(job)
        assert err.value.status == 404
    client(service).wait(job)  # still there for alice


def test_delete_cancels_a_running_job_and_removes_its_files(service, flange_hull):
    package, _ = flange_hull
    served, _, _ = service
    alice = client(service)
    job = alice.submit(package, "franka_hand", SLOW)["id"]
    wait_for(lambda: alice.status(job)["state"] == "running", "the job to run")
    alice.delete(job)
    with pytest.raises(ServiceError, match="404"):
        alice.status(job)
    assert not (served.data / "packages" / f"{job}.ppgp").exists()
    assert not (served.data / "results" / f"{job}.json").exists()


def test_queues_are_bounded_per_token_and_in_all(service, flange_hull):
    """alice may have 3 jobs queued or running, the server 4: alice's 4th gets 429, bob's
    2nd 503, both with Retry-After; cancelled, the room is back."""
    package, _ = flange_hull
    served, _, tokens = service
    alice, bob = client(service, queue_wait=0), client(service, "bob", queue_wait=0)
    jobs = [alice.submit(package, "franka_hand", SLOW)["id"] for _ in range(3)]
    body, kind = upload(package_bytes(package), {"n": 5})
    status, answer, headers = post(served.url, tokens["alice"], body, kind)
    assert status == 429 and "this token has 3 jobs" in answer["error"]
    assert 1 <= int(headers["Retry-After"]) <= 60
    jobs.append(bob.submit(package, "franka_hand", SLOW)["id"])
    status, answer, headers = post(served.url, tokens["bob"], body, kind)
    assert status == 503 and "the service has 4 jobs" in answer["error"]
    assert int(headers["Retry-After"]) >= 1
    for job in jobs[:3]:
        alice.delete(job)
    bob.delete(jobs[3])
    assert alice.submit(package, "franka_hand", SMALL)["state"] in ("queued", "running")


# ------------------------------------------------------------------------------ bad uploads


def _members(data: bytes) -> dict[str, bytes]:
    with zipfile.ZipFile(io.BytesIO(data)) as archive:
        return {name: archive.read(name) for name in archive.namelist()}


def _zip(members: dict[str, bytes], deflated: tuple[str, ...] = ()) -> bytes:
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as archive:
        for name, data in members.items():
            archive.writestr(name, data, zipfile.ZIP_DEFLATED if name in deflated
                             else zipfile.ZIP_STORED)
    return buffer.getvalue()


def _with_array(data: bytes, name: str, array: np.ndarray) -> bytes:
    """The package with member ``name`` replaced by ``array`` and the manifest's sha256 of it
    updated (a consistent package whose values are wrong)."""
    import hashlib

    members = _members(data)
    npy = io.BytesIO()
    np.save(npy, array)
    members[name] = npy.getvalue()
    manifest = json.loads(members["manifest.json"])
    manifest["arrays"][name] = hashlib.sha256(members[name]).hexdigest()
    members["manifest.json"] = json.dumps(manifest).encode()
    return _zip(members)


def _bad_uploads(data: bytes) -> dict:
    """name -> (body, content type, status, fragment of the message)."""
    members = _members(data)
    damaged = bytearray(data)
    damaged[data.index(b"\x93NUMPY", data.index(b"vertices.npy")) + 200] ^= 0xFF
    vertices_bytes = bytearray(members["vertices.npy"])
    vertices_bytes[200] ^= 0xFF  # a new vertex, in a well-formed archive (its CRC updated)
    tampered = _zip(dict(members, **{"vertices.npy": bytes(vertices_bytes)}))
    bomb = dict(members, **{"vertices.npy": bytes(60_000_000)})
    vertices = np.load(io.BytesIO(members["vertices.npy"]))
    vertices[7, 1] = np.nan
    cases = {
        "truncated": (data[: len(data) // 2], 422, "truncated"),
        "damaged member": (bytes(damaged), 422, "vertices.npy is damaged or truncated"),
        "tampered member": (tampered, 422, "vertices.npy does not match its sha256"),
        "zip bomb": (_zip(bomb, deflated=("vertices.npy",)), 422,
                     "member vertices.npy is compressed"),
        "over the size limit": (data + bytes(300_000), 413, "limit of 400000"),
        "not a zip": (b"solid part\nfacet normal 0 0 1\n" * 100, 422, "not a ZIP"),
        "nan vertices": (_with_array(data, "vertices.npy", vertices), 422,
                         "vertex 7 is not finite"),
    }
    out = {name: (*upload(body), status, fragment) for name, (body, status, fragment)
           in cases.items()}
    body, kind = upload(data, {"tau": 2})
    out["bad tau"] = (body, kind, 422, "--tau 2: give the robustness threshold")
    body, kind = upload(data, {"n": 3, "grip": 1})
    out["unknown parameter"] = (body, kind, 422, "unknown planning parameter 'grip'")
    body, kind = upload(data, {"gripper": "../../etc/passwd"})
    out["gripper path"] = (body, kind, 422, "unknown gripper preset '../../etc/passwd'")
    body, kind = upload(data, {"min_prob": 0.9})
    out["no pose planned"] = (body, kind, 422, "no stable pose of the package has probability")
    body, kind = _multipart([("params", None, "application/json", b"{n: 3}"),
                             ("package", "part.ppgp", "application/octet-stream", data)])
    out["params not json"] = (body, kind, 400, "params is not valid JSON")
    out["json body"] = (json.dumps({"package": "x"}).encode(), "application/json", 415,
                        "send multipart/form-data")
    out["package as text"] = (*upload(data, package_type="text/plain"), 415,
                              "the package part is text/plain")
    body, kind = _multipart([("params", None, "application/json", b"{}")])
    out["no package"] = (body, kind, 400, "no file part 'package'")
    return out


def test_bad_uploads_are_refused_with_their_status_and_the_server_stays_up(service,
                                                                           flange_hull):
    package, _ = flange_hull
    served, _, tokens = service
    for name, (body, kind, status, fragment) in _bad_uploads(package_bytes(package)).items():
        got, answer, _ = post(served.url, tokens["alice"], body, kind)
        assert (got, answer["status"]) == (status, status), (name, answer)
        assert fragment in answer["error"] and "\n" not in answer["error"], (name, answer)
    got, answer, _ = post(served.url, tokens["alice"], b"x" * 10, "multipart/form-data",
                          {"Content-Length": "999999999"})
    assert got == 413 and "999999999 bytes" in answer["error"]
    body, kind = upload(package_bytes(package) + bytes(300_000))
    chunks = (body[k:k + 65536] for k in range(0, len(body), 65536))  # no Content-Length
    got, answer, _ = post(served.url, tokens["alice"], chunks, kind)
    assert got == 413 and "passed this service's limit of 400000 bytes" in answer["error"]
    got, answer, _ = post(served.url, tokens["alice"], *upload(package_bytes(package), {}),
                          {"Idempotency-Key": "no spaces allowed"})
    assert got == 400 and "Idempotency-Key" in answer["error"]
    for method, path, status in (("GET", "/v1/nothing", 404), ("PUT", "/v1/health", 405)):
        with pytest.raises(urllib.error.HTTPError) as err:
            urllib.request.urlopen(urllib.request.Request(served.url + path, method=method),
                                   timeout=30)
        assert err.value.code == status and json.loads(err.value.read())["status"] == status
    assert client(service).health()["status"] == "ok"
    with urllib.request.urlopen(served.url + "/v1/openapi.json", timeout=30) as response:
        paths = json.loads(response.read())["paths"]
    assert {"/v1/plans", "/v1/plans/{job_id}", "/v1/plans/{job_id}/grasps", "/v1/health",
            "/v1/grippers"} <= set(paths)


def test_the_client_refuses_with_one_line_and_exit_2(service, flange_hull, tmp_path):
    served, files, _ = service
    _, path = flange_hull
    out = tmp_path / "g.json"
    assert_user_error(run_cli("plan", path, "--service", "http://127.0.0.1:9", "--token-file",
                              files["alice"], "-o", out), "cannot reach the planning service")
    wrong = tmp_path / "wrong.token"
    wrong.write_text("ppgp_wrong\n")
    assert_user_error(run_cli("plan", path, "--service", served.url, "--token-file", wrong,
                              "-o", out), "(401): unknown or revoked token")
    assert_user_error(run_cli("plan", path, "--service", served.url, "--token-file",
                              files["alice"], "--job", "0" * 32, "-o", out), "(404)")
    assert_user_error(run_cli("plan", path, "--service", served.url, "--token-file",
                              files["alice"], "--workers", "2", "-o", out), "--workers")
    assert_user_error(run_cli("plan", path, "--service", "ftp://x", "--token-file",
                              files["alice"], "-o", out), "http://HOST:PORT")
    assert not out.exists()


def test_tokens_are_stored_hashed_shown_once_and_revocable(service, tmp_path):
    served, _, tokens = service
    text = (served.data / "tokens.json").read_text()
    assert all(token not in text for token in tokens.values())
    assert (served.data / "tokens.json").stat().st_mode & 0o777 == 0o600
    assert_user_error(run_cli("serve", "--data", served.data, "--add-token", "alice"),
                      "a token named 'alice' exists")
    carol = add_token(served.data, "carol")
    assert ServiceClient(served.url, carol).grippers()
    assert run_cli("serve", "--data", served.data, "--revoke-token", "carol").exit_code == 0
    with pytest.raises(ServiceError, match=r"\(401\)"):
        ServiceClient(served.url, carol).grippers()


# ------------------------------------------------------------------------------ faults


def _alive_workers(server_pid: int) -> list[int]:
    """Pids of worker processes started by the server ``server_pid`` (Linux /proc)."""
    found = []
    for entry in Path("/proc").iterdir():
        try:
            argv = (entry / "cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        if b"planner.service.http.worker" in argv and str(server_pid).encode() in argv:
            found.append(int(entry.name))
    return found


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_a_server_killed_with_jobs_queued_and_running_finishes_each_once(tmp_path, flange_hull,
                                                                         local_small):
    package, _ = flange_hull
    data = tmp_path / "data"
    token = add_token(data, "alice")
    served = Served(data)
    alice = ServiceClient(served.url, token, poll=0.05)
    slow = alice.submit(package, "franka_hand", MEDIUM)["id"]
    quick = [alice.submit(package, "franka_hand", SMALL, key=f"k{k}")["id"] for k in range(2)]
    wait_for(lambda: alice.status(slow)["state"] == "running", "the slow job to run")
    assert [alice.status(j)["state"] for j in quick] == ["queued", "queued"]
    served.stop(signal.SIGKILL)
    wait_for(lambda: not _alive_workers(served.process.pid), "the worker to die", 10)

    served = Served(data)
    alice = ServiceClient(served.url, token, poll=0.05)
    assert alice.submit(package, "franka_hand", SMALL, key="k0")["id"] == quick[0]
    for job in (slow, *quick):
        alice.wait(job, timeout=120)
    assert alice.grasps(slow) == plan_package(package, "franka_hand", MEDIUM).to_json().encode()
    assert [alice.grasps(j) for j in quick] == [local_small, local_small]
    served.stop()
    with sqlite3.connect(data / "jobs.sqlite") as db:
        events = {job: [e for e, in db.execute("SELECT event FROM events WHERE job = ? ORDER "
                                               "BY seq", (job,))] for job in (slow, *quick)}
        assert db.execute("SELECT COUNT(*) FROM jobs").fetchone() == (3,)
    assert events[slow] == ["submitted", "started", "requeued", "started", "done"]
    assert all(events[j] == ["submitted", "started", "done"] for j in quick)
    assert sorted(p.name for p in (data / "results").iterdir()) == sorted(
        f"{j}.json" for j in (slow, *quick))


def test_the_campaign_plans_through_the_service_as_it_plans_here(service, flange_hull,
                                                                 tmp_path):
    """sim.evaluation's plan step (every plan of a campaign goes through it): the same file
    here and through a service."""
    from grippers import load_gripper
    from sim.evaluation.evaluate import RunOptions, _plan

    package, _ = flange_hull
    hand = load_gripper("franka_hand")
    here = _plan(tmp_path / "here", "hull", package, hand, SMALL, RunOptions())
    there = _plan(tmp_path / "there", "hull", package, hand, SMALL,
                  RunOptions(service=client(service)))
    assert here[0] == there[0]
    assert here[1].read_bytes() == there[1].read_bytes()


def test_serve_refuses_to_start_without_a_token_or_a_data_folder(tmp_path):
    assert_user_error(run_cli("serve", "--data", tmp_path / "data", "--port", "0"),
                      "holds no token", "--add-token")
    (tmp_path / "file").write_text("")
    add_token(tmp_path / "d2", "alice")
    assert_user_error(run_cli("serve", "--data", tmp_path / "file" / "data", "--tokens",
                              tmp_path / "d2" / "tokens.json", "--port", "0"),
                      "cannot keep jobs in")
    assert_user_error(run_cli("serve", "--data", tmp_path / "d2", "--add-token", "no spaces"),
                      "token name 'no spaces'")


def test_a_campaign_names_its_service_and_token_file(tmp_path):
    from sim.evaluation.campaign import read_campaign

    text = '[[part]]\nname = "flange"\nfile = "builtin:flange"\nfeatures = [["bolt_circle"]]\n'
    path = tmp_path / "c.toml"
    path.write_text(text + '[service]\nurl = "http://127.0.0.1:8700"\ntoken_file = "t.tok"\n')
    service = read_campaign(path).service
    assert (service.url, service.token_file) == ("http://127.0.0.1:8700", tmp_path / "t.tok")
    path.write_text(text + '[service]\nurl = "planner.example"\n')
    with pytest.raises(PpgpError, match="give http://HOST:PORT"):
        read_campaign(path)


def test_a_token_file_must_hold_a_token(tmp_path):
    empty = tmp_path / "empty.token"
    empty.write_text("\n")
    with pytest.raises(PpgpError, match="is empty"):
        ServiceClient.connect("http://127.0.0.1:9", empty)


def test_the_server_process_never_imported_the_owner_side_or_a_mesh_loader(service):
    """Last in this file: stops the module's server (which planned every job above in its
    workers) and lists the modules it had loaded."""
    served, _, _ = service
    served.stop()
    modules = served.modules()
    assert "planner.service.http.app" in modules and "planner.package" in modules
    assert [m for m in modules if any(m == f or m.startswith(f + ".")
                                      for f in FORBIDDEN_IN_SERVER)] == []


# ------------------------------------------------------------------------------ load


def test_sixteen_clients_of_four_jobs_each_get_every_result_once(tmp_path, flange_hull):
    """16 concurrent clients, each with its own token, plan 4 jobs one after the other (4
    seeds in turn): all 64 done, each result the bytes of local planning for its seed, 64
    distinct jobs in the table, each done exactly once. Timing is bench_service.py's."""
    import threading
    from dataclasses import replace

    package, _ = flange_hull
    data = tmp_path / "data"
    tokens = [add_token(data, f"client{k}") for k in range(16)]
    expected = {seed: plan_package(package, "franka_hand", replace(SMALL, seed=seed))
                .to_json().encode() for seed in range(4)}
    served = Served(data, "--workers", "2")
    results, errors = [], []

    def work(token: str) -> None:
        service = ServiceClient(served.url, token, poll=0.05)
        try:
            for seed in range(4):
                job = service.submit(package, "franka_hand", replace(SMALL, seed=seed))
                results.append((job["id"], seed, service.grasps(job["id"],
                                                                service.wait(job["id"]))))
        except Exception as err:  # noqa: BLE001  (reported below, with its client)
            errors.append(f"{token[:12]}: {err}")

    try:
        threads = [threading.Thread(target=work, args=(t,)) for t in tokens]
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join(timeout=300)
    finally:
        served.stop()
    assert not errors, errors
    assert len(results) == 64 and len({job for job, _, _ in results}) == 64
    assert all(body == expected[seed] for _, seed, body in results)
    with sqlite3.connect(data / "jobs.sqlite") as db:
        assert db.execute("SELECT COUNT(*), SUM(state = 'done') FROM jobs").fetchone() == (64, 64)
        done = dict(db.execute("SELECT job, COUNT(*) FROM events WHERE event = 'done' "
                               "GROUP BY job"))
    assert sorted(done) == sorted(job for job, _, _ in results)
    assert set(done.values()) == {1}
