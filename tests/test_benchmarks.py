"""The benchmark scripts still import: they are run by hand, so nothing else notices when a
name they import moves (bench_trials.py once failed at import after ``roc_auc`` moved)."""

from __future__ import annotations

import runpy
from pathlib import Path

import pytest

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"


@pytest.mark.parametrize("script", sorted(p.name for p in BENCHMARKS.glob("bench_*.py")))
def test_a_benchmark_script_imports_and_has_a_main(script, monkeypatch):
    monkeypatch.syspath_prepend(str(BENCHMARKS))  # as ``python benchmarks/<script>`` runs it
    namespace = runpy.run_path(str(BENCHMARKS / script), run_name="benchmark_under_test")
    assert callable(namespace.get("main")), f"{script} has no main()"
