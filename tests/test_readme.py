"""The README is the user's guide: its Quick start is what CI runs, and it stays short."""

from __future__ import annotations

import re

from tests.conftest import REPO

README = (REPO / "README.md").read_text()


def _quick_start_commands() -> list[str]:
    section = README.split("## Quick start", 1)[1].split("\n## ", 1)[0]
    block = section.split("```", 2)[1]
    return [line.strip() for line in block.splitlines() if line.strip()]


def test_quick_start_is_two_commands_and_ci_runs_them():
    install_and_demo, test_command = _quick_start_commands()
    install, demo = (part.strip() for part in install_and_demo.split("&&"))
    assert demo == "ppgp demo"
    ci = (REPO / ".ci" / "run").read_text().splitlines()
    assert install in ci, f"{install!r} is not a line of .ci/run"
    assert test_command in ci, f"{test_command!r} is not a line of .ci/run"
    assert "-c constraints.txt" in install and (REPO / "constraints.txt").is_file()


def test_constraints_pin_every_requirement():
    """Every dependency in pyproject.toml (and its extras) has a tested version pinned; the
    test extra takes in the others (``ppgp[gui]``), so the README's install gets them all."""
    import tomllib

    project = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]
    extras = project["optional-dependencies"]
    assert set(extras["test"]) >= {f"ppgp[{name}]" for name in extras if name != "test"}
    wanted = project["dependencies"] + [r for group in extras.values() for r in group
                                        if not r.startswith("ppgp[")]
    pinned = {}
    for line in (REPO / "constraints.txt").read_text().splitlines():
        if line and not line.startswith("#"):
            name, version = line.split("==")
            pinned[re.sub(r"[-_.]+", "-", name).lower()] = version
    for requirement in wanted:
        name = re.sub(r"[-_.]+", "-", re.split(r"[<>=!~\[ ]", requirement)[0]).lower()
        assert name in pinned, f"{name} has no tested version in constraints.txt"
        assert "<" in requirement, f"{requirement} has no upper bound in pyproject.toml"


def test_readme_is_short_and_its_links_exist():
    assert len(README.encode()) < 15_000
    for target in re.findall(r"\]\(([^)#]+)\)", README):
        assert (REPO / target).exists(), target


def test_readme_api_snippet_runs(tmp_path, coacd_cache):
    """The README's Python example runs as printed and leaves the files it names."""
    import os
    import subprocess
    import sys

    snippet = README.split("```python", 1)[1].split("```", 1)[0]
    env = {**os.environ, "PPGP_CACHE": str(coacd_cache), "PYTHONPATH": str(REPO)}
    out = subprocess.run([sys.executable, "-c", snippet], cwd=tmp_path, env=env,
                         capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    for name in ("part.ppgp", "grasps.json", "trials.jsonl"):
        assert (tmp_path / name).stat().st_size > 0, name
    # the summary of the trials it ran: the top 5 grasps of each pose that has grasps
    import json

    plan = json.loads((tmp_path / "grasps.json").read_text())
    trials = sum(min(5, len(pose["grasps"])) for pose in plan["poses"])
    rows = (tmp_path / "trials.jsonl").read_text().splitlines()
    assert trials >= 5 and len(rows) == trials
    assert f"'trials': {trials}," in out.stdout, out.stdout
