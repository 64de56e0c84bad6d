"""Processes that need the same part body at once run coacd once: the others wait on the
entry's lock and reuse its pieces (sim/body.py, "Cache")."""

from __future__ import annotations

import fcntl
import subprocess
import sys

import trimesh

from planner.owner.part import load_part
from sim.body import DEFAULT_THRESHOLD, _entry_key, preprocess_mode, read_manifest

CHILD = """
import logging, sys
logging.basicConfig(level=logging.INFO, format="%(message)s")
from planner.owner.part import load_part
from sim.body import prepare_part_body
part = load_part(sys.argv[1], units="m")
print("asking", file=sys.stderr, flush=True)
body = prepare_part_body(part, cache_dir=sys.argv[2])
print(body.pieces, file=sys.stderr, flush=True)
"""


def test_two_processes_asking_at_once_decompose_the_part_once(tmp_path):
    mesh = tmp_path / "l.stl"
    arm = trimesh.creation.box((0.06, 0.02, 0.02))
    leg = trimesh.creation.box((0.02, 0.02, 0.04))
    leg.apply_translation((-0.02, 0.0, 0.03))
    trimesh.boolean.union([arm, leg], engine="manifold").export(mesh)  # concave: > 1 piece
    part = load_part(mesh, units="m")
    cache = tmp_path / "cache"
    entry = cache / "coacd" / _entry_key(part.sha256, DEFAULT_THRESHOLD, 0,
                                      preprocess_mode(part.mesh))
    entry.parent.mkdir(parents=True)
    with open(entry.parent / f".{entry.name}.lock", "a", encoding="utf-8") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # as if a third process were decomposing it
        children = [subprocess.Popen([sys.executable, "-c", CHILD, str(mesh), str(cache)],
                                     stderr=subprocess.PIPE, text=True) for _ in range(2)]
        for child in children:  # both past their imports and about to ask for the body
            assert child.stderr.readline().strip() == "asking"
        fcntl.flock(lock, fcntl.LOCK_UN)
    logs = [child.communicate(timeout=300)[1] for child in children]
    assert [child.returncode for child in children] == [0, 0], logs
    assert sum(log.count("decomposing") for log in logs) == 1, logs
    pieces = read_manifest(entry)["pieces"]
    assert pieces > 1
    assert all(log.strip().endswith(str(pieces)) for log in logs), logs
