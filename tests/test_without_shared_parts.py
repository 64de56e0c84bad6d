"""A checkout without the real parts (../shared/parts): the suite collects, the pure tests
run, the tests marked ``shared_parts`` skip with one line naming the missing folder; with
``PPGP_REQUIRE_SHARED_PARTS=1`` (set by .ci/run) a missing corpus is an error instead.

Each case runs pytest in a subprocess with ``PPGP_SHARED_PARTS`` pointed at a folder without
the parts."""

from __future__ import annotations

import ast
import os
import re
import subprocess
import sys
from pathlib import Path

from tests.conftest import MARKER, REPO, REQUIRE_ENV

CORPUS = {"shared_path", "shared_row", "MANIFEST", "SHARED_NAMES", "SHARED_PARTS"}
"""What a test module reads the real parts through (tests/conftest.py)."""

# pure tests beside shared ones, and a parametrization over SHARED_NAMES (empty here)
SELECTION = "tests/test_part_loading.py"


def _pytest(parts, *args, require: bool = False) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k != REQUIRE_ENV}
    env["PPGP_SHARED_PARTS"] = str(parts)
    if require:
        env[REQUIRE_ENV] = "1"
    return subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-n", "0", *args],
                          cwd=REPO, env=env, capture_output=True, text=True)


def _count(output: str, outcome: str) -> int:
    found = re.search(rf"(\d+) {outcome}", output.splitlines()[-1])
    return int(found.group(1)) if found else 0


def test_the_whole_suite_collects_without_the_parts(tmp_path):
    result = _pytest(tmp_path / "none", "--collect-only", "tests")
    assert result.returncode == 0, result.stdout[-2000:] + result.stderr[-2000:]
    ids = result.stdout.splitlines()
    assert re.search(r"^\d+ tests collected", ids[-1])
    # parametrizations over the (here empty) SHARED_NAMES collect as one skipped case each
    for test in ("test_part_loading.py::test_shared_part_loads_into_a_consistent_part_frame",
                 "test_stable_poses.py::test_agrees_with_trimesh_on_the_shared_parts"):
        assert any(test in line for line in ids), test


def test_pure_tests_run_and_the_others_skip_naming_the_folder(tmp_path):
    missing = tmp_path / "none"
    result = _pytest(missing, SELECTION)
    assert result.returncode == 0, result.stdout[-3000:]
    passed, skipped = _count(result.stdout, "passed"), _count(result.stdout, "skipped")
    marked = _pytest(missing, "--collect-only", "-m", "shared_parts", SELECTION)
    assert passed > 0 and skipped == sum("::" in line for line in marked.stdout.splitlines()) > 0
    reasons = [line for line in result.stdout.splitlines() if line.startswith("SKIPPED")]
    assert reasons and all(f"the shared parts folder {missing} is missing" in line
                           for line in reasons)
    assert f"{skipped} tests skipped: the shared parts folder {missing}" in result.stdout


def test_required_parts_that_are_missing_fail_the_run(tmp_path):
    result = _pytest(tmp_path / "none", SELECTION, require=True)
    assert result.returncode != 0
    assert f"{REQUIRE_ENV}=1 and the shared parts folder {tmp_path / 'none'}" in result.stderr
    assert "passed" not in result.stdout
    # a manifest whose files are not all there counts as missing too
    (tmp_path / "some").mkdir()
    (tmp_path / "some" / "MANIFEST.tsv").write_text("name\tfile\nghost\tghost.stl\n")
    result = _pytest(tmp_path / "some", SELECTION, require=True)
    assert result.returncode != 0
    assert "lacks 1 of the files its MANIFEST.tsv lists (first: ghost.stl)" in result.stderr


def _names(node: ast.AST) -> set[str]:
    return {n.id for n in ast.walk(node) if isinstance(n, ast.Name)}


def _unmarked(path: Path) -> list[str]:
    """Tests of one module that read the real parts in their body, or through a fixture of
    the module that does, without the marker (on the test or the module)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    functions = [n for n in tree.body if isinstance(n, ast.FunctionDef)]
    module_marked = any(isinstance(n, ast.Assign) and MARKER in ast.unparse(n.value)
                        and "pytestmark" in _names(n) for n in tree.body)
    reading = {f.name for f in functions
               if CORPUS & set().union(*(_names(statement) for statement in f.body))}
    found = []
    for f in functions:
        if not f.name.startswith("test") or module_marked:
            continue
        uses = f.name in reading or any(a.arg in reading for a in f.args.args)
        if uses and not any(MARKER in ast.unparse(d) for d in f.decorator_list):
            found.append(f"{path.name}:{f.lineno} {f.name}")
    return found


def test_every_test_that_reads_the_real_parts_is_marked():
    """A static check (the subprocess runs above cover one module): a test reading the parts
    unmarked would fail, not skip, in a checkout without them."""
    unmarked = [t for path in sorted((REPO / "tests").glob("test_*.py")) for t in _unmarked(path)]
    assert unmarked == [], f"add @pytest.mark.{MARKER} to: " + ", ".join(unmarked)
