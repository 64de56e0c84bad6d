"""Benchmark: coacd's voxel rebuild against decomposing a part's mesh as it is
(docs/physics.md, "coacd's voxel rebuild"; :func:`sim.body.preprocess_mode`).

Run by hand: ``OMP_NUM_THREADS=1 python benchmarks/bench_body.py [PART ...]``, PART a name of
the shared parts' MANIFEST.tsv (default: the two closed parts coacd's manifold check refuses
and two open ones). For each part and each coacd ``preprocess_mode`` (``auto``: check, and
rebuild from a 50-cell voxel grid where the check fails; ``off``: the mesh as it is), the raw
convex pieces (before sim.body's 1 mm shrink) at sim.body's threshold, seed and parameters,
and prints: pieces, coacd seconds, how far the pieces' vertices stand outside the true surface
(max and 99th percentile, mm: trimesh's signed distance), the pieces' summed volume over the
part's, and the fraction of 2,000 points 0.3 mm under the true surface (sampled on it, seed 0)
that no piece covers. Minutes per part; nothing is cached.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import trimesh

from bench_plan import shared_files
from planner.owner.part import load_part
from sim.body import DEFAULT_THRESHOLD, _decompose, preprocess_mode

PARTS = ["tm_octagonal_pocket_bracket", "tm_angle_block", "koch_gripper_moving",
         "ariac_piston_rod"]
DEPTH = 0.0003
"""m: how far under the true surface the coverage points lie."""


def outside_mm(mesh: trimesh.Trimesh, points: np.ndarray) -> np.ndarray:
    """(p,) how far (mm, >= 0) each of ``points`` (p, 3) lies outside ``mesh`` (trimesh's
    signed distance is positive inside)."""
    return np.maximum(-trimesh.proximity.signed_distance(mesh, points), 0.0) * 1000.0


def uncovered(pieces: list[tuple[np.ndarray, np.ndarray]], points: np.ndarray) -> np.ndarray:
    """(p,) bool: ``points`` (p, 3) inside no convex piece (each piece's faces as half-spaces
    n . (x - v) <= 1 micrometre)."""
    covered = np.zeros(len(points), dtype=bool)
    for vertices, faces in pieces:
        hull = trimesh.Trimesh(vertices, faces).convex_hull
        offsets = np.einsum("fj,fj->f", hull.face_normals, hull.vertices[hull.faces[:, 0]])
        covered |= np.all(points @ hull.face_normals.T - offsets <= 1e-6, axis=1)
    return ~covered


def measure(part, mode: str) -> str:
    start = time.perf_counter()
    pieces = _decompose(part.name, part.mesh.vertices, part.mesh.faces, DEFAULT_THRESHOLD, 0,
                        mode)
    seconds = time.perf_counter() - start
    out = outside_mm(part.mesh, np.concatenate([v for v, _ in pieces]))
    volume = sum(trimesh.Trimesh(v, f).convex_hull.volume for v, f in pieces)
    points, faces = trimesh.sample.sample_surface(part.mesh, 2000, seed=0)
    under = points - DEPTH * part.mesh.face_normals[faces]
    return (f"{mode:4s} {len(pieces):4d} pieces {seconds:6.1f} s  outside max "
            f"{out.max():5.2f} p99 {np.percentile(out, 99):5.2f} mm  volume "
            f"{volume / part.mesh.volume:4.2f}  uncovered at {DEPTH * 1000:g} mm "
            f"{uncovered(pieces, under).mean():6.2%}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("parts", nargs="*", default=PARTS, metavar="PART")
    args = parser.parse_args()
    files = shared_files()
    unknown = sorted(set(args.parts) - set(files))
    if unknown:
        raise SystemExit(f"no shared part named {', '.join(unknown)}")
    for name in args.parts:
        part = load_part(files[name])
        kind = "closed" if part.mesh.is_volume else "open"
        print(f"{name} ({kind}, sim.body uses {preprocess_mode(part.mesh)})", flush=True)
        for mode in ("auto", "off"):
            print("  " + measure(part, mode), flush=True)


if __name__ == "__main__":
    main()
