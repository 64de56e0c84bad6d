"""The Ray executor (sim.executor) on a local Ray of 2 CPUs: real PyBullet trials of a planned
flange, a worker process killed mid-task, retried, and the rows of the local run."""

from __future__ import annotations

import dataclasses
import functools
import json
import os
import signal
from pathlib import Path

import numpy as np
import pytest

from grippers import load_gripper
from planner.errors import PpgpError
from planner.jsonio import write_json_atomic
from planner.owner.masking import mask_part
from planner.owner.part import load_part
from planner.owner.stable_poses import part_stable_poses
from planner.owner.upload import build_package
from planner.service.plan import PlanParams, plan_grasps
from sim.body import ShippedBody, landed_body, prepare_part_body, ship_body
from sim.executor import RayExecutor, WorkerCrashed, in_order
from sim.simulate import Physics, read_grasps, simulate
from sim.trial import TrialSettings, run_trial, settle_pose
from tests.conftest import REPO
from tests.helpers import assert_user_error, run_cli

RUN = {"max_grasps": 2, "repeats": 2, "noise": "plan", "seed": 3}
"""4 trials of the top pose: 2 grasps, each twice under the plan's noise."""


def kill_once(marker: str, *args, **kwargs) -> dict:
    """:func:`sim.trial.run_trial`, except that the first call anywhere (the one that creates
    ``marker``, holding its process id) kills its own process with SIGKILL instead."""
    try:
        fd = os.open(marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
    except FileExistsError:
        return run_trial(*args, **kwargs)
    os.write(fd, str(os.getpid()).encode())
    os.close(fd)
    os.kill(os.getpid(), signal.SIGKILL)
    raise AssertionError("unreachable: the process was killed")


@pytest.fixture(scope="module")
def flange(tmp_path_factory, coacd_cache):
    """The flange, a plan of its unmasked package (top pose), and its 4 trials run here."""
    folder = tmp_path_factory.mktemp("ray")
    part = load_part("builtin:flange", units="m")
    package = build_package(part, mask_part(part, np.zeros(len(part.mesh.faces), bool),
                                            "delete"), part_stable_poses(part), 0.05)
    plan = plan_grasps(package, load_gripper("franka_hand"), PlanParams(n=20))
    write_json_atomic(folder / "top.grasps.json", {**plan, "poses": plan["poses"][:1]})
    top = read_grasps(folder / "top.grasps.json")
    local = simulate(part, top, folder / "local.jsonl", cache_dir=coacd_cache, **RUN)
    return {"part": part, "grasps": top, "folder": folder, "local": local}


def _without_wall_time(rows) -> list[dict]:
    return [{k: v for k, v in row.items() if k != "wall_time"} for row in rows]


def _killing_physics(marker) -> Physics:
    return Physics(prepare_part_body, TrialSettings, settle_pose,
                   functools.partial(kill_once, str(marker)))


def test_a_killed_ray_worker_is_retried_and_the_rows_are_the_local_ones(
        local_ray, flange, coacd_cache):
    marker = flange["folder"] / "killed-retried"
    output = flange["folder"] / "ray.jsonl"
    run = simulate(flange["part"], flange["grasps"], output, cache_dir=coacd_cache,
                   physics=_killing_physics(marker), executor=RayExecutor(batch=2), **RUN)
    assert int(marker.read_text()) != os.getpid()  # a worker process was killed, not this one
    assert run.recorded == run.tasks == 4
    # the same trials, in task order (a Ray run's log is in task order, as a 1-process run's)
    assert _without_wall_time(run.rows) == _without_wall_time(flange["local"].rows)
    lines = [json.loads(line) for line in output.read_text().splitlines()]
    assert _without_wall_time(lines) == _without_wall_time(flange["local"].rows)


def test_without_retries_the_crash_names_its_trials_and_a_rerun_resumes(
        local_ray, flange, coacd_cache):
    marker = flange["folder"] / "killed-once"
    output = flange["folder"] / "crashed.jsonl"
    crash = r"retried 0 times\) while running one of the trials \(pose \d+, grasp \d+, repeat 0\)"
    with pytest.raises(WorkerCrashed, match=crash):
        simulate(flange["part"], flange["grasps"], output, cache_dir=coacd_cache,
                 physics=_killing_physics(marker), executor=RayExecutor(batch=2, retries=0),
                 **RUN)
    kept = [json.loads(line) for line in output.read_text().splitlines()] \
        if output.exists() else []
    assert len(kept) < 4
    rerun = simulate(flange["part"], flange["grasps"], output, cache_dir=coacd_cache,
                     executor=RayExecutor(), **RUN)
    assert rerun.resumed == len(kept) and rerun.recorded == 4 - len(kept)
    by_key = sorted(rerun.rows, key=lambda r: (r["pose_id"], r["grasp_id"], r["repeat"]))
    assert _without_wall_time(by_key) == _without_wall_time(flange["local"].rows)


def part_once(say, progress, marker: str, part, grasps, output, cache) -> list[dict]:
    """A coarse unit of work as a campaign part is one: its trials as nested Ray tasks; the
    first attempt anywhere kills its own worker process before it starts them."""
    say(f"{part.name}: started")
    try:
        os.close(os.open(marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY))
    except FileExistsError:
        run = simulate(part, grasps, output, cache_dir=cache, executor=RayExecutor(),
                       progress=progress, **{**RUN, "max_grasps": 1})
        return _without_wall_time(run.rows)
    os.kill(os.getpid(), signal.SIGKILL)
    raise AssertionError("unreachable: the process was killed")


def test_a_killed_coarse_task_is_retried_and_its_nested_trials_are_the_local_ones(
        local_ray, flange, coacd_cache):
    marker = flange["folder"] / "part-killed"
    said, counted = [], []
    results = list(RayExecutor().each(
        part_once, (str(marker),), [(flange["part"], flange["grasps"],
                                    flange["folder"] / "part.jsonl", coacd_cache)],
        said.append, lambda done, total: counted.append((done, total))))
    assert marker.exists()
    assert results == [(0, _without_wall_time(flange["local"].rows[:2]))]
    assert "flange: started" in said and any(m.startswith("1 of 1 parts done") for m in said)
    assert counted[0] == (0, 2) and sum(done for done, _ in counted) == 2


def test_a_shipped_body_lands_in_a_cache_without_it_and_gives_the_same_trial(
        flange, coacd_cache, tmp_path):
    """Another machine's cache, lacking the part's entry: the shipped files land there, the
    same bytes, and a trial on the landed body is the trial on the original."""
    body = prepare_part_body(flange["part"], cache_dir=coacd_cache)
    shipped = ship_body(body)
    entry = Path(body.urdf_path).parent
    elsewhere = tmp_path / "coacd" / entry.name / Path(body.urdf_path).name
    moved = ShippedBody(dataclasses.replace(body, urdf_path=str(elsewhere)), shipped.files)
    landed = landed_body(moved)
    assert landed.urdf_path == str(elsewhere)
    assert sorted(p.name for p in elsewhere.parent.iterdir()) == sorted(
        name for name, _ in shipped.files)
    for name, data in shipped.files:
        assert (elsewhere.parent / name).read_bytes() == data == (entry / name).read_bytes()
    pose = flange["grasps"].poses[0]
    grasp = pose["grasps"][0]
    gripper = flange["grasps"].gripper_dict
    trials = [{k: v for k, v in run_trial(b, gripper, pose["pose_id"], pose["T_table_part"],
                                          grasp, TrialSettings(), 7).items()
               if k != "wall_time"} for b in (body, landed)]
    assert trials[0] == trials[1]
    assert landed_body(moved) == landed  # landed before: nothing written again


def test_ppgp_simulate_on_ray_records_the_local_trials(local_ray, flange, coacd_cache):
    output = flange["folder"] / "cli.jsonl"
    result = run_cli("simulate", "builtin:flange", "--units", "m", "--grasps",
                     flange["folder"] / "top.grasps.json", "--max-grasps", "1", "--repeats",
                     "2", "--noise", "plan", "--seed", "3", "--cache", coacd_cache,
                     "--executor", "ray", "-o", output)
    assert result.exit_code == 0, result.stderr
    rows = [json.loads(line) for line in output.read_text().splitlines()]
    assert _without_wall_time(rows) == _without_wall_time(flange["local"].rows[:2])


def test_a_user_mistake_in_a_ray_task_is_raised_as_itself(local_ray, tmp_path):
    missing = tmp_path / "missing.grasps.json"
    with pytest.raises(PpgpError) as err:
        list(RayExecutor().map(read_grasps, (), [(missing,)]))
    assert type(err.value) is PpgpError and str(err.value).startswith(f"grasps file {missing}")


def test_results_in_order_each_as_soon_as_its_predecessors_are_in():
    arrived = []

    def results():
        for pair in ((2, "c"), (0, "a"), (3, "d"), (1, "b")):
            arrived.append(pair[0])
            yield pair

    assert [(value, list(arrived)) for value in in_order(results())] == [
        ("a", [2, 0]), ("b", [2, 0, 3, 1]), ("c", [2, 0, 3, 1]), ("d", [2, 0, 3, 1])]


def test_a_ray_address_needs_the_ray_executor(tmp_path):
    assert_user_error(run_cli("evaluate", REPO / "campaigns" / "ci.toml", "--ray-address",
                              "auto", "-o", tmp_path / "out"), "--ray-address", "--executor ray")
    assert not (tmp_path / "out").exists()
