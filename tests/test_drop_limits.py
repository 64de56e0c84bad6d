"""``ppgp drop``: a huge --n is refused at once (before the convex decomposition), and a run
says up front how long it will take."""

from __future__ import annotations

import re

import trimesh

from ppgp.cli.drop_cmd import MAX_DROPS
from tests.helpers import assert_user_error, run_cli


def _cube(tmp_path):
    path = tmp_path / "cube.stl"
    trimesh.creation.box((0.04, 0.04, 0.04)).export(path)
    return path


def test_a_huge_n_is_one_line_before_any_work(tmp_path):
    cache = tmp_path / "cache"
    for n in (10**12, MAX_DROPS + 1):
        result = run_cli("drop", _cube(tmp_path), "--units", "m", "--n", n, "--cache", cache,
                         "-o", tmp_path / "drops.json")
        assert_user_error(result, f"--n {n}", f"at most {MAX_DROPS}")
    assert not (tmp_path / "drops.json").exists()
    assert not cache.exists() or not any(cache.iterdir())  # no decomposition was started


def test_the_help_says_why_n_is_bounded():
    result = run_cli("drop", "--help")
    assert result.exit_code == 0
    assert f"at most {MAX_DROPS}" in " ".join(result.stdout.split())


def test_a_run_prints_its_estimate_before_the_drops(tmp_path):
    out = tmp_path / "drops.json"
    result = run_cli("drop", _cube(tmp_path), "--units", "m", "--n", 12, "--cache",
                     tmp_path / "cache", "-o", out)
    assert result.exit_code == 0, result.stderr
    lines = [line.removeprefix("ppgp: ") for line in result.stderr.splitlines()]
    estimate = next(i for i, line in enumerate(lines) if line.startswith("12 drops: about"))
    done = next(i for i, line in enumerate(lines) if line.startswith("12 drops in"))
    assert estimate < done
    assert re.search(r"about [0-9.]+ (s|min|h|days) \([0-9]+ ms per drop", lines[estimate])
