"""Benchmark: what the browser labelling tool does on the server for a part of ~500,000 faces.

Run by hand: ``python benchmarks/bench_label_gui.py [--repeat N]``. The part is a UV sphere of
radius 50 mm with 496,000 faces (just under load_part's default --max-faces), written as a
binary STL and loaded as a user's file would be. Prints the best of N timings in ms of each
step of a session (:mod:`planner.owner.label_gui`): opening it, decimating the mesh to draw,
a rectangle's selection (plain and visible-only) on the full mesh, accepting it (labels and
gamma), the figures (connected components) and the lifted overlay sent to the page. The page
itself (drawing, in the browser) is not timed here.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
import trimesh

from planner.owner.camera import DEFAULT_FOV_Y
from planner.owner.label_gui import LabelSession, _lifted, display_mesh
from planner.owner.labels import view_camera
from planner.owner.part import load_part

RECT = [0.3, 0.3, 0.55, 0.6]


def best(repeat: int, step) -> tuple[float, object]:
    """Best time in ms of ``repeat`` calls of ``step()``, and its last result."""
    times, result = [], None
    for _ in range(repeat):
        start = time.perf_counter()
        result = step()
        times.append(1000.0 * (time.perf_counter() - start))
    return min(times), result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    repeat = parser.parse_args().repeat
    sphere = trimesh.creation.uv_sphere(radius=50.0, count=[250, 500])
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "sphere.stl"
        sphere.export(path)
        start = time.perf_counter()
        part = load_part(str(path), units="mm")
        print(f"load_part: {len(part.mesh.faces)} faces, {time.perf_counter() - start:.1f} s")
    vertices = part.to_file_frame(part.mesh.vertices)
    camera = view_camera(part, 30.0, 40.0, DEFAULT_FOV_Y, 1.6)
    rows = []
    ms, session = best(repeat, lambda: LabelSession(part))
    rows.append(("open the session", ms, ""))
    ms, shown = best(repeat, lambda: display_mesh(vertices, part.mesh.faces))
    rows.append(("decimate the mesh to draw", ms, f"{len(shown[1])} faces drawn"))
    for visible in (False, True):
        ms, step = best(repeat, lambda: session.propose(
            session.view_record(camera, RECT, visible, False)))
        rows.append((f"select a rectangle{' (visible only)' if visible else ''}", ms,
                     f"{int(step.faces.sum())} faces"))

    def accept():
        session.propose(session.view_record(camera, RECT, False, False))
        session.accept()
        session.undo()
        session.propose(session.view_record(camera, RECT, False, False))
        return session.accept()

    ms, _ = best(repeat, accept)
    rows.append(("accept (twice) and undo", ms, f"gamma {session.labels.gamma:.4f}"))
    ms, _ = best(repeat, session.figures)
    rows.append(("figures", ms, f"{session.components()} component(s)"))
    chosen = np.flatnonzero(session.labels.private)
    ms, overlay = best(repeat, lambda: _lifted(vertices, part.mesh.faces[chosen], 0.1))
    rows.append(("lifted overlay of the label", ms, f"{overlay[0].nbytes / 1e6:.1f} MB"))
    for name, ms, note in rows:
        print(f"{name:<40} {ms:9.1f} ms  {note}")


if __name__ == "__main__":
    main()
