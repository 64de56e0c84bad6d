"""Loading a part file into the part frame (privacy side).

:func:`load_part` reads STL/OBJ/PLY/OFF/GLB through trimesh (or ``builtin:NAME``), applies the
length unit, makes the safe repairs (merge duplicate vertices, drop degenerate and duplicate
faces, make the winding consistent and outward), computes mass properties (see
:mod:`planner.owner.mass` for the open-mesh fallback) and expresses the mesh in the part frame:
origin at the centre of mass, axes along the principal axes.

``T_file_part`` is the rigid 4x4 transform, in metres, from the part frame to the file's frame:
file coordinates = (T_file_part @ [x, 1])[:3] / scale_to_m.

Everything a user can get wrong (missing file, a file that is not a readable mesh of its format
(truncated, random bytes: checked from its layout before trimesh parses it), empty mesh,
NaN/inf, zero area or volume, a size outside 5 mm - 1 m after units, too many faces) raises
PpgpError with one line.
"""

from __future__ import annotations

import hashlib
import io
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import trimesh

from planner.errors import PpgpError
from planner.owner.mass import mass_properties, principal_axes
from planner.owner.units import SCALE_TO_M, guess_units, scale_for

BUILTIN_PREFIX = "builtin:"
SUFFIXES = (".stl", ".obj", ".ply", ".off", ".glb")
TEXT_SUFFIXES = (".obj", ".off")
MAGIC = {".ply": b"ply", ".glb": b"glTF"}  # the bytes each binary-capable format starts with
STL_HEADER_BYTES = 84  # a binary STL: 80-byte header, uint32 triangle count, then triangles
STL_TRIANGLE_BYTES = 50  # normal, three corners (12 float32) and a uint16 attribute
DEFAULT_MAX_FACES = 500_000
MIN_SIZE_M = 0.005
MAX_SIZE_M = 1.0


@dataclass(frozen=True)
class Part:
    """A loaded part, in the part frame, in metres.

    name : str, the file's stem or the built-in name
    source : str, the path or ``builtin:NAME`` it was loaded from
    units : str, the unit used (``m``, ``cm``, ``mm``, ``in``)
    scale_to_m : float, metres per file unit
    mesh : trimesh.Trimesh, part frame (COM at the origin, principal axes), metres
    T_file_part : (4, 4) float, part frame to file frame, metres (see module docstring)
    source_faces : (F,) int, for each face of ``mesh`` the index of the face it came from in
        the file's mesh as trimesh read it (before repairs)
    watertight : bool, whether ``mesh`` is closed
    mass_source : str, ``closed`` | ``capped`` | ``convex_hull`` (planner.owner.mass)
    volume : float, m^3 (from ``mass_source``)
    inertia : (3, 3) float, about the COM in the part frame, per unit density (kg m^2 / (kg/m^3))
    bodies : int, connected components of faces (by shared edges)
    sha256 : str, hash of the loaded geometry (file-frame vertices, faces, scale); labels and
        packages made for a part carry it so they cannot be used with another part
    face_areas : (F,) float, m^2, each face's area from the file-frame vertices (in metres),
        which ``sha256`` pins: unlike ``mesh.area_faces`` it does not depend on the BLAS
        kernel that rotated the vertices into the part frame (the last bits do, per CPU)
    notes : tuple of str, what the loader guessed or repaired, for the user
    features : dict name -> (k,) int face indices of ``mesh`` (built-in parts only)
    """

    name: str
    source: str
    units: str
    scale_to_m: float
    mesh: trimesh.Trimesh
    T_file_part: np.ndarray
    source_faces: np.ndarray
    watertight: bool
    mass_source: str
    volume: float
    inertia: np.ndarray
    bodies: int
    sha256: str
    face_areas: np.ndarray
    notes: tuple[str, ...] = ()
    features: dict[str, np.ndarray] = field(default_factory=dict)

    def identity(self) -> dict:
        """The fields every owner-side file records to name the part it was made for."""
        return {"part": self.name, "part_sha256": self.sha256, "units": self.units,
                "scale_to_m": self.scale_to_m}

    def to_file_frame(self, points: np.ndarray) -> np.ndarray:
        """Map (n, 3) part-frame points in metres to the file's frame and units."""
        points = np.asarray(points, dtype=np.float64)
        return (points @ self.T_file_part[:3, :3].T + self.T_file_part[:3, 3]) / self.scale_to_m

    def from_file_frame(self, points: np.ndarray) -> np.ndarray:
        """Map (n, 3) file-frame points in file units to the part frame in metres."""
        points = np.asarray(points, dtype=np.float64) * self.scale_to_m
        return (points - self.T_file_part[:3, 3]) @ self.T_file_part[:3, :3]


def _layout_problem(data: bytes, suffix: str) -> str | None:
    """Why ``data`` cannot be a file of the format of ``suffix``, judged from its layout, or None.

    A binary STL is exactly 84 + 50 T bytes for the T triangles its header declares, an ASCII
    STL is text from ``solid`` to ``endsolid``; OBJ and OFF are text (no NUL byte); a PLY starts
    with ``ply`` and a GLB with ``glTF``. This catches truncated and random files before
    trimesh, which would take them for text in an unknown encoding.
    """
    text = b"\0" not in data
    if suffix == ".stl":
        if len(data) >= STL_HEADER_BYTES:
            count = int.from_bytes(data[80:STL_HEADER_BYTES], "little")
            expected = STL_HEADER_BYTES + STL_TRIANGLE_BYTES * count
            if len(data) == expected:
                return None
        if text and data.lstrip()[:5].lower() == b"solid":
            if b"endsolid" in data.lower():
                return None
            return "an ASCII STL that stops before its 'endsolid' line"
        if len(data) < STL_HEADER_BYTES:
            return (f"{len(data)} bytes, shorter than the {STL_HEADER_BYTES}-byte header of a "
                    "binary STL, and not ASCII STL text")
        return (f"not ASCII STL text, and as a binary STL its header declares {count} "
                f"triangles, which take {expected} bytes, but the file has {len(data)}")
    if suffix in TEXT_SUFFIXES:
        return None if text else "binary data where the format is text"
    magic = MAGIC[suffix]
    return None if data.startswith(magic) else f"it does not start with {magic.decode()!r}"


def _unreadable(path: Path, why: str) -> PpgpError:
    kind = path.suffix[1:].upper()
    return PpgpError(
        f"{path} is not a readable {kind} mesh ({why}): check that the file is complete (not "
        f"cut short by a copy or download) and really {kind}, or export the part again"
    )


def _read_file(path: Path, max_faces: int) -> trimesh.Trimesh:
    """Read a mesh file as one triangle mesh (all bodies of a scene concatenated)."""
    if not path.exists():
        raise PpgpError(
            f"part file not found: {path}; give a mesh file ({'/'.join(s[1:].upper() for s in SUFFIXES)}) "
            "or builtin:NAME (see 'ppgp parts')"
        )
    if path.is_dir():
        raise PpgpError(f"{path} is a folder, not a mesh file")
    suffix = path.suffix.lower()
    if suffix not in SUFFIXES:
        raise PpgpError(
            f"unsupported mesh format {path.suffix or '(no suffix)'!r} for {path}: "
            f"use one of {', '.join(SUFFIXES)}"
        )
    try:
        data = path.read_bytes()
    except OSError as err:
        raise PpgpError(f"cannot read {path}: {err.strerror or err}") from None
    problem = _layout_problem(data, suffix)
    if problem is not None:
        raise _unreadable(path, problem)
    source: str | io.BytesIO = str(path)
    if b"\0" not in data and suffix in (*TEXT_SUFFIXES, ".stl"):
        try:
            data.decode("utf-8")
        except UnicodeDecodeError:  # e.g. Latin-1 comments: trimesh would guess the encoding
            source = io.BytesIO(data.decode("latin-1").encode("utf-8"))
    try:
        loaded = trimesh.load(source, file_type=suffix[1:], force="mesh", process=False)
    except Exception as err:  # trimesh raises many kinds for a corrupt file
        reason = " ".join(str(err).split()) or type(err).__name__
        raise _unreadable(path, f"trimesh: {reason[:120]}") from None
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        raise PpgpError(f"{path} holds no triangles: give a mesh with faces")
    if len(loaded.faces) > max_faces:
        raise PpgpError(
            f"{path} has {len(loaded.faces)} faces, more than the limit of {max_faces}: "
            "decimate it or raise --max-faces"
        )
    return loaded


def _read_builtin(name: str) -> tuple[trimesh.Trimesh, dict[str, np.ndarray]]:
    from planner.owner.builtin import build_part

    built = build_part(name)
    mesh = trimesh.Trimesh(
        np.array(built.mesh.vertices), np.array(built.mesh.faces), process=False
    )
    return mesh, {k: np.asarray(v) for k, v in built.features.items()}


def _repair(mesh: trimesh.Trimesh, notes: list[str]) -> np.ndarray:
    """Safe repairs in place; returns (F,) int source face index of each remaining face.

    Merging coincident vertices is not reported: STL files repeat every vertex by design.
    """
    source = np.arange(len(mesh.faces))
    mesh.merge_vertices()
    keep = mesh.nondegenerate_faces()
    mesh.update_faces(keep)
    source = source[keep]
    degenerate = int((~keep).sum())
    unique = np.zeros(len(mesh.faces), dtype=bool)
    unique[mesh.unique_faces()] = True
    mesh.update_faces(unique)
    source = source[unique]
    duplicate = int((~unique).sum())
    mesh.remove_unreferenced_vertices()
    if len(mesh.faces) == 0:
        raise PpgpError("every face of the mesh is degenerate: give a mesh with real triangles")
    consistent = mesh.is_winding_consistent
    trimesh.repair.fix_normals(mesh, multibody=True)
    done = []
    if degenerate:
        done.append(f"dropped {degenerate} degenerate faces")
    if duplicate:
        done.append(f"dropped {duplicate} duplicate faces")
    if not consistent:
        done.append("made the winding consistent")
    if done:
        notes.append("repaired: " + ", ".join(done))
    return source


def _count_bodies(mesh: trimesh.Trimesh) -> int:
    components = trimesh.graph.connected_components(
        mesh.face_adjacency, nodes=np.arange(len(mesh.faces)), min_len=1
    )
    return len(components)


def _geometry_hash(vertices: np.ndarray, faces: np.ndarray, scale_to_m: float) -> str:
    digest = hashlib.sha256()
    digest.update(np.ascontiguousarray(vertices, dtype="<f8").tobytes())
    digest.update(np.ascontiguousarray(faces, dtype="<i8").tobytes())
    digest.update(np.float64(scale_to_m).tobytes())
    return digest.hexdigest()


def load_part(
    spec: str | Path, units: str = "auto", max_faces: int = DEFAULT_MAX_FACES
) -> Part:
    """Load a part file (or ``builtin:NAME``) into the part frame.

    spec : path of a STL/OBJ/PLY/OFF/GLB file, or ``builtin:NAME``
    units : ``auto`` (guess, see planner.owner.units) or ``m`` | ``cm`` | ``mm`` | ``in``
    max_faces : refuse files with more faces than this
    """
    notes: list[str] = []
    spec = str(spec)
    features: dict[str, np.ndarray] = {}
    if spec.startswith(BUILTIN_PREFIX):
        name = spec[len(BUILTIN_PREFIX):]
        if units not in ("auto", "m"):
            raise PpgpError(f"built-in parts are in metres: drop --units {units} for {spec}")
        mesh, features = _read_builtin(name)
        units = "m"
    else:
        if units != "auto":
            scale_for(units)
        path = Path(spec)
        name = path.stem
        mesh = _read_file(path, max_faces)
    vertices = np.asarray(mesh.vertices, dtype=np.float64)
    if not np.all(np.isfinite(vertices)):
        raise PpgpError(f"{spec} has NaN or infinite vertex coordinates: fix the export")
    source_faces = _repair(mesh, notes)
    if float(mesh.area) <= 0.0:
        raise PpgpError(f"{spec} has zero surface area: give a solid part")
    extent = float(np.max(mesh.extents))
    if units == "auto":
        units = guess_units(extent)
        notes.append(
            f"units: guessed {units} from the largest extent {extent:.6g} "
            "(pass --units m|cm|mm|in if that is wrong)"
        )
    scale_to_m = SCALE_TO_M[units]
    size_m = extent * scale_to_m
    if size_m > MAX_SIZE_M or size_m < MIN_SIZE_M:
        which = "larger than 1 m" if size_m > MAX_SIZE_M else "smaller than 5 mm"
        raise PpgpError(
            f"{spec} is {size_m * 1000:.4g} mm across in {units}, {which}: "
            "pass the file's real unit with --units m|cm|mm|in"
        )
    file_vertices = np.asarray(mesh.vertices, dtype=np.float64)
    faces = np.asarray(mesh.faces, dtype=np.int64)
    sha256 = _geometry_hash(file_vertices, faces, scale_to_m)
    metric = trimesh.Trimesh(file_vertices * scale_to_m, faces, process=False)
    watertight = bool(metric.is_watertight)
    bodies = _count_bodies(metric)
    if bodies > 1:
        notes.append(f"the file holds {bodies} separate bodies: treated as one part")
    props = mass_properties(metric)
    if props.source != "closed":
        fallback = {
            "capped": "its holes capped by fans to the hole centroids",
            "convex_hull": "its convex hull (the centre of mass may be off)",
        }[props.source]
        notes.append(f"the mesh is not watertight: mass properties from {fallback}")
    centered = metric.vertices - props.center_mass
    moments, axes = principal_axes(
        props.inertia, metric.triangles_center - props.center_mass, metric.area_faces
    )
    part_vertices = centered @ axes
    T_file_part = np.eye(4)
    T_file_part[:3, :3] = axes
    T_file_part[:3, 3] = props.center_mass
    part_mesh = trimesh.Trimesh(part_vertices, faces, process=False)
    if features:
        position = np.full(int(source_faces.max()) + 1 if len(source_faces) else 0, -1)
        position[source_faces] = np.arange(len(source_faces))
        features = {
            k: np.sort(position[v[v < len(position)]][position[v[v < len(position)]] >= 0])
            for k, v in features.items()
        }
    return Part(
        name=name,
        source=spec,
        units=units,
        scale_to_m=scale_to_m,
        mesh=part_mesh,
        T_file_part=T_file_part,
        source_faces=source_faces,
        watertight=watertight,
        mass_source=props.source,
        volume=props.volume,
        inertia=np.diag(moments),
        bodies=bodies,
        sha256=sha256,
        face_areas=metric.area_faces,
        notes=tuple(notes),
        features=features,
    )
