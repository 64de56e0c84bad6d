"""The first coacd decomposition of a part is announced on stderr; a cached one is silent; a
coacd crash is a one-line error."""

from __future__ import annotations

import re

import pytest
import trimesh

import sim.body
from tests.conftest import shared_path
from tests.helpers import run_cli


def test_a_decomposition_is_announced_the_first_time_only(tmp_path):
    part = tmp_path / "box.stl"
    trimesh.creation.box([0.04, 0.04, 0.08]).export(part)  # convex: coacd is quick
    cache = tmp_path / "cache"
    args = ["drop", part, "--units", "m", "--n", 1, "--cache", cache]
    first = run_cli(*args, "-o", tmp_path / "first.json")
    assert first.exit_code == 0, first.stderr
    assert (f"ppgp: decomposing box into convex pieces with coacd (threshold 0.02; first time "
            f"for this part, cached in {cache})...\n") in first.stderr
    assert re.search(r"^ppgp: decomposed into 1 piece in \d+\.\d s$", first.stderr, re.M)
    assert first.stderr.index("decomposing") < first.stderr.index("decomposed")
    assert list((cache / "coacd").iterdir())  # it was cached there
    again = run_cli(*args, "-o", tmp_path / "again.json")
    assert again.exit_code == 0, again.stderr
    assert "ppgp: decomposing" not in again.stderr and "ppgp: decomposed" not in again.stderr
    coarse = run_cli(*args, "--coacd-threshold", 0.1, "-o", tmp_path / "coarse.json")
    assert "with coacd (threshold 0.1; first time" in coarse.stderr  # another cache entry


@pytest.mark.shared_parts
def test_a_part_coacd_crashes_on_is_one_line_and_exit_2_not_a_dead_process(tmp_path, monkeypatch):
    """coacd aborts its process on so_d435_wrist_mount when it checks the mesh for
    manifoldness (an assertion in its triangle intersection test; preprocess ``auto``); the
    decomposition runs in a child, so ppgp says so in one line and writes nothing to the cache.
    A closed volume such as this part now skips coacd's check (``sim.body.preprocess_mode``,
    with which it decomposes into 73 pieces), so the check is asked for here, as for an open
    mesh."""
    monkeypatch.setattr(sim.body, "preprocess_mode", lambda mesh: "auto")
    cache = tmp_path / "cache"
    result = run_cli("drop", shared_path("so_d435_wrist_mount"), "--units", "mm", "--n", 1,
                     "--cache", cache, "-o", tmp_path / "drops.json")
    lines = [line for line in result.stderr.splitlines() if line.startswith("ppgp: error")]
    assert result.exit_code == 2 and len(lines) == 1, result.stderr
    assert "coacd crashed decomposing part so_d435_wrist_mount" in lines[0]
    assert "--coacd-threshold" in lines[0]
    assert not (tmp_path / "drops.json").exists()
    assert not [p for p in (cache / "coacd").iterdir() if not p.name.startswith(".")]
    # ppgp poses (and ppgp mask) decompose it only for their stand check, and say so
    result = run_cli("poses", shared_path("so_d435_wrist_mount"), "--units", "mm", "--cache",
                     cache, "-o", tmp_path / "poses.json")
    lines = [line for line in result.stderr.splitlines() if line.startswith("ppgp: error")]
    assert result.exit_code == 2 and len(lines) == 1, result.stderr
    assert "coacd crashed" in lines[0] and "--no-stand-check, check_standing=False, skips it" \
        in lines[0]
    assert not (tmp_path / "poses.json").exists()
