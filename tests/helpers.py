"""Small helpers shared by the tests."""

from __future__ import annotations

import json

from click.testing import CliRunner


def run_cli(*args: str):
    """Run ``ppgp ARGS`` in-process; returns click's Result (exit_code, stdout, stderr)."""
    from ppgp.cli import main

    return CliRunner().invoke(main, [str(a) for a in args], prog_name="ppgp", catch_exceptions=False)


def assert_user_error(result, *fragments: str) -> None:
    """A user mistake: exit status 2 and exactly one line on stderr naming the problem."""
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert result.exit_code == 2, (result.exit_code, result.stderr)
    assert len(lines) == 1, lines
    assert lines[0].startswith("ppgp: error:"), lines
    for fragment in fragments:
        assert fragment.lower() in lines[0].lower(), (fragment, lines[0])


def trial_rows(log) -> list[dict]:
    """A trial log's rows without ``wall_time`` (seconds measured), in task order (the same
    trials give the same list whichever executor ran them)."""
    rows = [json.loads(line) for line in log.read_text().splitlines() if line.strip()]
    for row in rows:
        del row["wall_time"]
    return sorted(rows, key=lambda r: (r["pose_id"], r["grasp_id"], r["repeat"]))
