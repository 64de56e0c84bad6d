"""ppgp regress: the regression gate, through the command line."""

from __future__ import annotations

import copy
import json

import pytest

from planner.jsonio import write_json_atomic
from tests.helpers import assert_user_error, run_cli


def _method(lift, coverage):
    return {"grasps": 10, "coverage_top_pose": coverage, "lift_success": lift, "trials": 10}


def _metrics():
    """A small ppgp.metrics/1 document: two parts, two methods."""
    return {
        "format": "ppgp.metrics/1",
        "campaign": {"name": "ci", "seed": 0},
        "table1": {"unmasked": {"mean_coverage": 0.8, "lift_success": 0.6, "parts": 2},
                   "hull": {"mean_coverage": 0.7, "lift_success": 0.55, "parts": 2}},
        "per_part": [
            {"name": "gearbox", "methods": {"unmasked": _method(0.7, 0.85),
                                            "hull": _method(0.6, 0.75)}},
            {"name": "nozzle", "methods": {"unmasked": _method(0.5, 0.75),
                                           "hull": _method(0.5, 0.65)}},
        ],
    }


@pytest.fixture
def write(tmp_path):
    def write(name, doc):
        path = tmp_path / name
        write_json_atomic(path, doc)
        return path
    return write


def _regress(current, baseline, *extra):
    return run_cli("regress", current, "--baseline", baseline, *extra)


def _regression_lines(result):
    return [line for line in result.stdout.splitlines() if line.startswith("regression:")]


def test_identical_and_within_tolerance_pass(write):
    baseline = write("baseline.json", _metrics())
    result = _regress(write("same.json", _metrics()), baseline)
    assert result.exit_code == 0, result.stdout
    assert result.stdout.splitlines()[-1].startswith("ppgp regress: OK: 0 regressions")
    current = _metrics()
    current["table1"]["unmasked"]["mean_coverage"] = 0.75  # 0.8 - 0.75 > 0.05 in floats
    current["table1"]["hull"]["mean_coverage"] = 0.66
    result = _regress(write("current.json", current), baseline)
    assert result.exit_code == 0, result.stdout
    assert _regression_lines(result) == []


def test_a_lift_drop_fails_naming_part_method_and_metric(write):
    current = _metrics()
    current["per_part"][1]["methods"]["hull"]["lift_success"] = 0.3
    result = _regress(write("current.json", current), write("baseline.json", _metrics()))
    assert result.exit_code == 1
    assert _regression_lines(result) == [
        "regression: part nozzle, method hull: lift_success baseline 0.5, current 0.3 "
        "(down 0.2, tolerance 0.05)"]
    assert result.stdout.splitlines()[-1].startswith("ppgp regress: FAIL: 1 regression in ")
    # a looser tolerance lets the same drop pass
    assert _regress(write("c2.json", current), write("b2.json", _metrics()),
                    "--tolerance", "0.25").exit_code == 0


def test_coverage_and_table1_drops_fail(write):
    current = _metrics()
    current["per_part"][0]["methods"]["unmasked"]["coverage_top_pose"] = 0.7
    current["table1"]["hull"]["lift_success"] = 0.4
    result = _regress(write("current.json", current), write("baseline.json", _metrics()))
    assert result.exit_code == 1
    lines = _regression_lines(result)
    assert len(lines) == 2
    assert lines[0].startswith("regression: part gearbox, method unmasked: coverage_top_pose "
                               "baseline 0.85, current 0.7")
    assert lines[1].startswith("regression: table1, method hull: lift_success baseline 0.55, "
                               "current 0.4")


def test_a_rise_is_reported_but_passes(write):
    current = _metrics()
    current["per_part"][0]["methods"]["hull"]["lift_success"] = 0.9
    result = _regress(write("current.json", current), write("baseline.json", _metrics()))
    assert result.exit_code == 0
    assert "improved: part gearbox, method hull: lift_success baseline 0.6, current 0.9" \
        in result.stdout
    assert "1 improved beyond the tolerance" in result.stdout.splitlines()[-1]


def test_a_missing_part_or_method_fails(write):
    current = _metrics()
    del current["per_part"][1]
    del current["per_part"][0]["methods"]["hull"]
    result = _regress(write("current.json", current), write("baseline.json", _metrics()))
    assert result.exit_code == 1
    assert _regression_lines(result) == [
        "regression: part gearbox, method hull: missing from the current metrics",
        "regression: part nozzle: missing from the current metrics"]
    # parts only the current run has are not compared
    current = _metrics()
    current["per_part"].append({"name": "extra", "methods": {"hull": _method(0.0, 0.0)}})
    assert _regress(write("c2.json", current), write("b2.json", _metrics())).exit_code == 0


def test_a_null_where_the_baseline_had_a_number_fails(write):
    current = _metrics()
    current["per_part"][0]["methods"]["hull"]["coverage_top_pose"] = None
    result = _regress(write("current.json", current), write("baseline.json", _metrics()))
    assert result.exit_code == 1
    assert _regression_lines(result) == [
        "regression: part gearbox, method hull: coverage_top_pose baseline 0.75, current null "
        "(no value now)"]
    # a null in the baseline holds nothing
    baseline = copy.deepcopy(current)
    current["per_part"][0]["methods"]["hull"]["coverage_top_pose"] = 0.0
    assert _regress(write("c2.json", current), write("b2.json", baseline)).exit_code == 0


def test_malformed_baseline_is_a_user_error(tmp_path, write):
    current = write("current.json", _metrics())
    bad = tmp_path / "bad.json"
    bad.write_text('{"format": "ppgp.metrics/1", "per_part": [', encoding="utf-8")
    assert_user_error(_regress(current, bad), "baseline", "bad.json", "not valid JSON")
    assert_user_error(_regress(current, tmp_path / "absent.json"), "cannot read", "absent.json")
    doc = _metrics()
    doc["per_part"][0]["methods"]["hull"]["lift_success"] = "high"
    assert_user_error(_regress(current, write("b.json", doc)),
                      "per_part[0].methods.hull.lift_success", "a number or null")
    doc = _metrics()
    del doc["table1"]["hull"]["mean_coverage"]
    assert_user_error(_regress(current, write("b2.json", doc)), "table1.hull", "mean_coverage")
    doc = _metrics()
    doc["per_part"].append(copy.deepcopy(doc["per_part"][0]))
    assert_user_error(_regress(current, write("b3.json", doc)), "gearbox", "twice")
    nan = tmp_path / "nan.json"
    nan.write_text(json.dumps(_metrics()).replace("0.85", "NaN"), encoding="utf-8")
    assert_user_error(_regress(current, nan), "not valid JSON", "NaN")


def test_wrong_format_is_a_user_error(write):
    current = write("current.json", _metrics())
    trials = write("grasps.json", {"format": "ppgp.grasps/1", "poses": []})
    assert_user_error(_regress(current, trials), "format", "ppgp.grasps/1", "ppgp.metrics/1")
    assert_user_error(_regress(trials, current), "metrics file", "ppgp.grasps/1")
    assert_user_error(_regress(current, write("list.json", [1, 2])), "a JSON object")


def test_tolerance_outside_0_1_is_a_user_error(write):
    path = write("m.json", _metrics())
    assert_user_error(_regress(path, path, "--tolerance", "1.5"), "--tolerance")
