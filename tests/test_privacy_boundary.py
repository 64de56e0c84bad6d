"""The privacy boundary is structural: the service side cannot load a part file.

The planning service receives an upload package and nothing else. These tests prove it three
ways:

* statically: no service module imports the owner's side, the harness or the physics engine,
  by absolute or relative import (resolved against the module's package), nor uses the
  import machinery (importlib, imp, runpy, ``__import__``, exec, eval) that could do so
  unseen, nor calls a mesh-file loader;
* by import: importing every service module in a fresh interpreter loads none of those;
* at run time: a process that really plans (``ppgp plan`` on a package built here from a mesh
  file) ends with none of them in ``sys.modules``. trimesh itself does load there (the ray
  caster and collision meshes are trimesh's, and ``import trimesh`` imports its file loaders
  with it), so instead of "trimesh's loaders are absent" the test records every file the
  process opens (a ``sys.audit`` hook) and asserts that in the work folder it opened the
  package and its own output only, never the mesh file lying beside them.
"""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

import pytest

from tests.conftest import REPO
from tests.helpers import run_cli

SERVICE_FILES = sorted(
    [REPO / "planner" / f"{name}.py" for name in ("package", "coverage", "roles", "jsonio",
                                                   "errors", "units")]
    + list((REPO / "planner" / "service").rglob("*.py"))
)
FORBIDDEN = ("planner.owner", "sim", "pybullet", "matplotlib", "coacd")
"""What the planning side must never import (the owner's side and the harness's engines)."""
DYNAMIC_MODULES = ("importlib", "imp", "runpy")
DYNAMIC_NAMES = {"__import__", "import_module", "exec", "eval", "load_source", "load_module",
                 "spec_from_file_location", "run_module", "run_path"}
TRIMESH_LOADERS = {"load", "load_mesh", "load_path", "load_scene", "load_remote"}


def module_name(path: Path) -> tuple[str, bool]:
    """The dotted module name of a repository file, and whether it is a package."""
    parts = list(path.relative_to(REPO).with_suffix("").parts)
    if parts[-1] == "__init__":
        return ".".join(parts[:-1]), True
    return ".".join(parts), False


def _absolute(module: str, is_package: bool, node: ast.ImportFrom) -> str | None:
    """The absolute module an ImportFrom names (relative ones resolved), None if it climbs
    above the top-level package."""
    if node.level == 0:
        return node.module
    base = module.split(".") if is_package else module.split(".")[:-1]
    if node.level - 1 >= len(base):
        return None
    base = base[: len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def _matches(name: str, prefixes) -> bool:
    return any(name == p or name.startswith(p + ".") for p in prefixes)


def boundary_offenders(source: str, module: str, is_package: bool = False) -> list[str]:
    """What in ``source`` (the text of module ``module``) breaks the service side's rules:
    imports of :data:`FORBIDDEN` (absolute or relative, anywhere, also inside functions),
    the import machinery (:data:`DYNAMIC_MODULES`, :data:`DYNAMIC_NAMES`) and calls of a
    mesh-file loader (``load_part``, ``trimesh.load*``). One ``module:line what`` each."""
    offenders = []
    for node in ast.walk(ast.parse(source)):
        where = f"{module}:{getattr(node, 'lineno', '?')}"
        imported: list[str] = []
        if isinstance(node, ast.Import):
            imported = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = _absolute(module, is_package, node)
            if base is None:
                offenders.append(f"{where} relative import beyond the top-level package")
                continue
            imported = [base] + [f"{base}.{alias.name}" for alias in node.names]
            offenders += [f"{where} imports {alias.name} from {base}" for alias in node.names
                          if alias.name in DYNAMIC_NAMES]
        offenders += [f"{where} imports {name}" for name in dict.fromkeys(imported)
                      if _matches(name, FORBIDDEN + DYNAMIC_MODULES)]
        if isinstance(node, ast.Name) and node.id in DYNAMIC_NAMES:
            offenders.append(f"{where} uses {node.id}")
        if isinstance(node, ast.Attribute) and node.attr in DYNAMIC_NAMES:
            offenders.append(f"{where} uses .{node.attr}")
        if isinstance(node, ast.Call):
            func = node.func
            name = func.id if isinstance(func, ast.Name) else getattr(func, "attr", None)
            if name == "load_part":
                offenders.append(f"{where} calls load_part")
            if (isinstance(func, ast.Attribute) and func.attr in TRIMESH_LOADERS
                    and isinstance(func.value, ast.Name) and func.value.id == "trimesh"):
                offenders.append(f"{where} calls trimesh.{func.attr}")
    return offenders


def test_no_service_module_imports_the_owner_side_or_loads_a_mesh_file():
    assert len(SERVICE_FILES) > 10
    offenders = []
    for path in SERVICE_FILES:
        offenders += boundary_offenders(path.read_text(), *module_name(path))
    assert offenders == []


@pytest.mark.parametrize("source, found", [
    ("def f():\n    from ..owner.part import load_part\n", "imports planner.owner.part"),
    ("from .. import owner\n", "imports planner.owner"),
    ("def f():\n    from ...sim import trial\n", "relative import beyond the top-level"),
    ("from . import robustness\nfrom .. import errors\n", None),
    ("import importlib\nm = importlib.import_module('planner.owner.part')\n",
     "imports importlib"),
    ("from importlib import import_module\n", "imports import_module from importlib"),
    ("m = __import__('planner.owner.part')\n", "uses __import__"),
    ("import imp\n", "imports imp"),
    ("exec('from planner.owner import part')\n", "uses exec"),
    ("import trimesh\nmesh = trimesh.load('part.stl')\n", "calls trimesh.load"),
])
def test_the_static_check_catches_a_service_module_that_reaches_the_owner(tmp_path, source,
                                                                          found):
    """The checker on a temporary file posing as planner/service/evil.py."""
    path = tmp_path / "evil.py"
    path.write_text(source)
    offenders = boundary_offenders(path.read_text(), "planner.service.evil")
    if found is None:
        assert offenders == []
    else:
        assert any(found in o for o in offenders), offenders


def test_service_modules_import_nothing_from_the_owner_side():
    names = [module_name(p)[0] for p in SERVICE_FILES]
    code = (
        "import importlib, sys\n"
        f"for name in {names!r}:\n"
        "    importlib.import_module(name)\n"
        "print(' '.join(sorted(sys.modules)))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True,
                         text=True, check=True)
    loaded = out.stdout.split()
    assert "planner.service.plan" in loaded
    assert [m for m in loaded if _matches(m, FORBIDDEN)] == []


# ------------------------------------------------------------------------ the running planner

_PLANNING_PROCESS = """
import json, os, sys

opened = []


def record(event, args):
    if event == "open" and isinstance(args[0], (str, bytes)):
        opened.append(os.path.abspath(os.fsdecode(args[0])))


sys.addaudithook(record)
from ppgp.cli import main

try:
    main(sys.argv[1:], prog_name="ppgp")
    status = 0
except SystemExit as stop:
    status = stop.code
print(json.dumps({"status": status, "modules": sorted(sys.modules), "opened": opened}))
"""


def test_the_process_that_plans_loads_nothing_of_the_owner_and_opens_no_mesh(tmp_path):
    """A real plan: the part exported to an STL file here, labelled, masked and packaged by
    the owner's code in this process; then ``ppgp plan`` in a fresh interpreter."""
    from planner.owner.labels import file_centroids, make_labels
    from planner.owner.masking import mask_part
    from planner.owner.part import load_part
    from planner.owner.stable_poses import part_stable_poses
    from planner.owner.upload import build_package
    from planner.package import write_package

    mesh_file = tmp_path / "part.stl"
    assert run_cli("parts", "export", "flange", "-o", mesh_file).exit_code == 0
    part = load_part(mesh_file, units="mm")
    centroids = file_centroids(part)
    lower, upper = centroids.min(axis=0), centroids.max(axis=0)
    middle = (lower + upper) / 2  # private: the faces on the low-x half, in file mm
    labels = make_labels(part, [{"kind": "box", "min": (lower - 1).tolist(),
                                 "max": [float(middle[0]), *(upper[1:] + 1).tolist()]}])
    assert 0 < labels.count < len(part.mesh.faces)
    poses = part_stable_poses(part)
    package_file = tmp_path / "part.ppgp"
    write_package(package_file, build_package(part, mask_part(part, labels.private, "delete"),
                                              poses))
    grasps_file = tmp_path / "grasps.json"

    out = subprocess.run(
        [sys.executable, "-c", _PLANNING_PROCESS, "plan", str(package_file), "--n", "5",
         "--min-prob", repr(poses[0].probability), "-o", str(grasps_file)],
        cwd=REPO, capture_output=True, text=True)
    result = json.loads(out.stdout.splitlines()[-1])
    assert result["status"] == 0, out.stderr
    grasps = json.loads(grasps_file.read_text())
    assert grasps["part_sha256"] == part.sha256 and grasps["poses"][0]["grasps"]

    assert "planner.service.plan" in result["modules"]
    assert [m for m in result["modules"] if _matches(m, FORBIDDEN)] == []
    work = {Path(p) for p in result["opened"] if Path(p).is_relative_to(tmp_path)}
    temporary = {p for p in work if p.name.startswith(f".{grasps_file.name}.")}
    assert package_file in work and work - temporary <= {package_file, grasps_file}
    assert mesh_file not in work
    assert [p for p in result["opened"]
            if Path(p).suffix.lower() in (".stl", ".obj", ".ply", ".off", ".glb")] == []
