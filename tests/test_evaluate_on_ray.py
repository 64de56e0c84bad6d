"""``ppgp evaluate --executor ray``: campaigns/ci.toml on a local Ray of 2 CPUs gives the bytes
of the local executor (the local run is the session's, shared with test_evaluate.py; the two
run side by side on pytest-xdist's two workers)."""

from __future__ import annotations

from tests.conftest import REPO
from tests.helpers import run_cli, trial_rows

CAMPAIGN = REPO / "campaigns" / "ci.toml"
REPORT_FILES = ("table1.csv", "per_part.csv", "coverage_poses.csv", "calibration.csv",
                "calibration_grasps.csv", "comparators.csv", "summary.md", "calibration.png",
                "figure6_privacy.png", "figure6_robustness.png", "figure7_flange.png",
                "figure7_valve_body.png")


def test_a_local_ray_of_two_cpus_gives_the_local_bytes(request, local_ray, coacd_cache,
                                                       tmp_path):
    """The campaign on Ray (a task per part, its trials tasks of a few each) against the local
    run of the session (2 processes): the same metrics.json, CSVs and figures, byte for byte,
    and the same trials in every log. The local run is asked for after the Ray run, so the
    other pytest-xdist worker makes it meanwhile."""
    report = tmp_path / "ray"
    result = run_cli("evaluate", CAMPAIGN, "--executor", "ray", "--cache", coacd_cache,
                     "-o", report)
    assert result.exit_code == 0, result.stderr
    local = request.getfixturevalue("ci_campaign_report")
    assert (report / "metrics.json").read_bytes() == (local / "metrics.json").read_bytes()
    for name in REPORT_FILES:
        assert (report / name).read_bytes() == (local / name).read_bytes(), name
    local_logs = sorted(p.relative_to(local) for p in (local / "work").rglob("*.trials.jsonl"))
    assert local_logs == sorted(p.relative_to(report)
                                for p in (report / "work").rglob("*.trials.jsonl"))
    for log in local_logs:
        assert trial_rows(report / log) == trial_rows(local / log), log
    assert "2 of 2 parts done" in result.stderr and "trials/s" in result.stderr
    assert "valve_body: calibration set" in result.stderr  # a part's messages, relayed
