"""The part-body cache and the gripper URDFs are written with the modes plain files get, so a
$PPGP_CACHE shared between users stays readable (mkstemp/mkdtemp would leave 0600/0700)."""

from __future__ import annotations

import os
import stat

import pytest
import trimesh

from grippers import load_gripper, urdf_string
from planner.owner.part import load_part
from sim.body import prepare_part_body
from sim.gripper_body import gripper_urdf_path


@pytest.fixture
def umask_022():
    old = os.umask(0o022)
    yield
    os.umask(old)


def _mode(path) -> int:
    return stat.S_IMODE(os.stat(path).st_mode)


def test_cache_entries_and_urdfs_are_readable_by_everyone(tmp_path, umask_022):
    mesh = tmp_path / "box.stl"
    trimesh.creation.box((0.05, 0.03, 0.02)).export(mesh)
    cache = tmp_path / "cache"
    body = prepare_part_body(load_part(mesh, units="m"), cache_dir=cache)
    entry = os.path.dirname(body.urdf_path)
    assert _mode(entry) == 0o755
    files = os.listdir(entry)
    assert {"manifest.json", "piece_000.obj", os.path.basename(body.urdf_path)} <= set(files)
    for name in files:
        assert _mode(os.path.join(entry, name)) == 0o644, name
    gripper = load_gripper("franka_hand")
    path = gripper_urdf_path(gripper, cache / "grippers")
    assert _mode(path) == 0o644
    with open(path, encoding="utf-8") as fh:
        assert fh.read() == urdf_string(gripper)
