"""The command line: help and version, ppgp poses on every real and built-in part, the demo."""

from __future__ import annotations

import json

import numpy as np
import pytest

from planner.owner.builtin import BUILTIN_NAMES, DEFAULT_PART
from planner.owner.part import load_part
from ppgp.cli.app import COMMANDS as COMMAND_TABLE
from tests.conftest import SHARED_NAMES, shared_param, shared_path
from tests.helpers import assert_user_error, run_cli

COMMANDS = sorted(COMMAND_TABLE)


def test_version():
    result = run_cli("--version")
    assert result.exit_code == 0 and "0.1.0" in result.stdout


@pytest.mark.parametrize("command", COMMANDS)
def test_every_subcommand_has_help(command):
    result = run_cli(command, "--help")
    assert result.exit_code == 0
    assert f"Usage: ppgp {command}" in result.stdout


def test_parts_export_has_help():
    assert run_cli("parts", "export", "--help").exit_code == 0


def _check_poses_document(document, part):
    assert document["format"] == "ppgp.poses/1"
    assert document["part_sha256"] == part.sha256
    assert np.allclose(document["T_file_part"], part.T_file_part, rtol=0, atol=0)
    assert document["scale_to_m"] == part.scale_to_m and document["units"] == part.units
    probabilities = [p["probability"] for p in document["poses"]]
    assert all(p >= document["min_prob"] for p in probabilities)
    assert np.all(np.diff(probabilities) <= 1e-12)  # descending (ties ordered by normal)
    assert sum(probabilities) <= 1.0 + 1e-9
    assert [p["id"] for p in document["poses"]] == list(range(len(probabilities)))
    for pose in document["poses"]:
        T = np.array(pose["T_table_part"])
        assert np.allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-12)
        assert np.allclose(T[:3, :3] @ pose["normal"], [0, 0, -1], atol=1e-9)
        lowest = (part.mesh.vertices @ T[:3, :3].T + T[:3, 3])[:, 2].min()
        assert abs(lowest) < 1e-9 and pose["margin"] > 0


@pytest.mark.parametrize("spec", [shared_param(str(shared_path(n))) for n in SHARED_NAMES]
                         + [f"builtin:{n}" for n in BUILTIN_NAMES])
def test_poses_runs_with_auto_units_on_every_part(tmp_path, spec):
    out = tmp_path / "poses.json"
    result = run_cli("poses", spec, "-o", out)
    assert result.exit_code == 0, result.stderr
    if not spec.startswith("builtin:"):
        assert "units: guessed" in result.stderr
    document = json.loads(out.read_text())
    _check_poses_document(document, load_part(spec))
    assert document["poses"], "every part here has a pose above p = 0.01"


@pytest.mark.shared_parts
def test_poses_output_is_byte_identical_across_runs(tmp_path):
    spec = str(shared_path("gello_franka_l6"))
    run_cli("poses", spec, "-o", tmp_path / "a.json")
    run_cli("poses", spec, "-o", tmp_path / "b.json")
    assert (tmp_path / "a.json").read_bytes() == (tmp_path / "b.json").read_bytes()


def test_min_prob_filters_and_keeps_ids(tmp_path):
    spec = f"builtin:{DEFAULT_PART}"
    run_cli("poses", spec, "--min-prob", "0", "-o", tmp_path / "all.json")
    run_cli("poses", spec, "--min-prob", "0.3", "-o", tmp_path / "top.json")
    every = json.loads((tmp_path / "all.json").read_text())
    top = json.loads((tmp_path / "top.json").read_text())
    assert len(every["poses"]) == every["sinks"]
    assert sum(p["probability"] for p in every["poses"]) == pytest.approx(1.0, abs=1e-9)
    assert top["poses"] == [p for p in every["poses"] if p["probability"] >= 0.3]
    assert 0 < len(top["poses"]) < len(every["poses"])


@pytest.mark.parametrize("args, fragment", [
    (["--min-prob", "1.5"], "--min-prob"),
    (["--units", "furlong"], "--units"),
    ([], "--output"),
])
def test_bad_options_give_one_line_and_exit_2(tmp_path, args, fragment):
    extra = [] if fragment == "--output" else ["-o", tmp_path / "p.json"]
    assert_user_error(run_cli("poses", f"builtin:{DEFAULT_PART}", *args, *extra), fragment)


def test_unknown_builtin_part_is_one_line(tmp_path):
    assert_user_error(run_cli("poses", "builtin:nonesuch", "-o", tmp_path / "p.json"),
                      "nonesuch", "flange")


def test_plan_process_loads_only_the_planning_side():
    """`ppgp plan` runs in a process that never imports the owner's side, the harness or a
    plotting library: commands are imported lazily, and plan_cmd imports only the service."""
    import subprocess
    import sys

    from tests.conftest import REPO
    code = ("import sys\nfrom ppgp.cli import main\n"
            "try:\n    main(['plan', '--help'], prog_name='ppgp')\nexcept SystemExit:\n    pass\n"
            "print(' '.join(sorted(sys.modules)))")
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True,
                         check=True)
    loaded = set(out.stdout.splitlines()[-1].split())
    assert "planner.service.plan" in loaded
    for forbidden in ("planner.owner", "sim", "pybullet", "matplotlib", "coacd"):
        assert not any(m == forbidden or m.startswith(forbidden + ".") for m in loaded), forbidden
