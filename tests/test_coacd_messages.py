"""The first coacd decomposition of a part is announced on stderr; a cached one is silent."""

from __future__ import annotations

import re

import trimesh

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
