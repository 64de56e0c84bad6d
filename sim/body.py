"""The TRUE part as a PyBullet body: coacd convex decomposition, cached on disk, and its URDF.

PyBullet treats a moving body's mesh as its convex hull, so the true (concave) part is split
into convex pieces with coacd and loaded as a URDF with one ``<collision>`` per piece (a URDF
has no piece limit; ``createCollisionShapeArray`` silently keeps only 16).

:func:`prepare_part_body` does the expensive work once per part and returns a
:class:`PartBody`: a small, picklable record (paths and a hash, no mesh) that any worker
process can load with :func:`load_part_body`.

Cache
-----
Folder: ``cache_dir`` if given, else ``$PPGP_CACHE``, else ``~/.cache/ppgp``. One entry per
decomposition, ``<cache>/coacd/<key>/``, where ``key`` hashes (part.sha256, threshold, seed,
coacd version, the other coacd parameters and this module's format version). An entry holds
``piece_000.obj ...`` (one convex piece each, part frame, metres), ``manifest.json``
(``ppgp.part_body/1``: parameters, piece count, coacd seconds) and one
``part_d<density>.urdf`` per density asked for. An entry is built in a temporary folder beside
it and renamed into place, so a reader never sees a half-built entry; a process that needs an
entry another process is building waits for it (``.<key>.lock`` beside it, flock) and reuses
its pieces, so coacd runs once per entry however many processes ask at once. Folders and files
get the modes a plain ``mkdir`` and ``open`` give (0755 and 0644 under umask 022), so a cache shared through
``$PPGP_CACHE`` is readable by every user. Delete the folder to clear it.

Physical model
--------------
- Frame: the URDF link frame IS the part frame (origin at the centre of mass, principal axes),
  so ``getBasePositionAndOrientation`` gives ``T_world_part`` directly.
- Mass ``density * part.volume`` (default density 1200 kg/m^3, a filled plastic); inertia
  ``density * diag(part.inertia)`` with the inertial frame at the link origin (the part frame is
  the principal frame), loaded with ``URDF_USE_INERTIA_FROM_FILE`` (PyBullet otherwise guesses
  a padded bounding box).
- Friction: PyBullet multiplies the two bodies' coefficients. The part carries the effective
  coefficient ``mu`` (default 0.5, set at load time); fingers and table carry 1.0. The grasp
  trials turn friction anchors on (``frictionAnchor=1``: positional friction correction for
  all the part's contacts, :func:`load_part_body`): without them a 40 x 40 x 80 mm box
  squeezed with 70 N (46 times its weight in friction) crept 10 mm down the fingers in the
  1 s hold; with them 0.0-0.2 mm.
- No visual shapes (the harness runs DIRECT, without rendering; loaded with
  ``URDF_IGNORE_VISUAL_SHAPES``); a GUI shows the collision shapes in wireframe only.
- Contacts: PyBullet's GJK/EPA contacts pad every convex hull by its collision margin (0.001 m
  for URDF meshes; a compound's children ignore ``changeDynamics(collisionMargin=...)``), which
  would make the part 1 mm larger all round; boxes (the fingers) keep their size. So each
  coacd piece is shrunk by :data:`PIECE_SHRINK` = the margin (its face planes moved inward,
  :func:`shrink_hull`) before it is written: piece plus margin is the piece with edges rounded
  by 1 mm, and a 40 mm box is squeezed at 40.0 mm and rests with its centre 20.0 mm up. A piece
  thinner than twice the margin is shrunk by half its inradius only (``thin_pieces`` in the
  manifest), so it ends up at most 1 mm thicker. SAT contacts (exact polyhedra, no margin)
  are not used (the docs say why).
"""

from __future__ import annotations

import fcntl
import hashlib
import importlib.metadata
import json
import logging
import math
import multiprocessing
import os
import shutil
import tempfile
import time
from contextlib import contextmanager
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from planner.errors import PpgpError
from planner.jsonio import current_umask, write_bytes_atomic
from planner.validate import check_int, check_real
from sim.threads import single_threaded_children

FORMAT = "ppgp.part_body/1"
DEFAULT_DENSITY = 1200.0
"""kg/m^3: a filled engineering plastic (PA, POM, ABS are 1000-1450)."""

DEFAULT_THRESHOLD = 0.02
"""coacd concavity threshold: smaller gives more, tighter pieces. It decides how well bores,
slots and fins are represented, and how far the pieces bulge past the true surface (the
measurements behind the default are in the docs, "Choosing the coacd threshold")."""

_log = logging.getLogger(__name__)
"""Says when coacd runs (INFO): the CLI shows sim's INFO records on stderr."""

DEFAULT_MU = 0.5
"""Effective part friction coefficient (Dex-Net's mean, DESIGN.md)."""

DEFAULT_TUG_K = 2.0
"""The success test's tug force in weights of the part (GraspDataGen's k in k m g;
:class:`sim.trial.TrialSettings` ``tug_k``)."""

CACHE_ENV = "PPGP_CACHE"

LOAD_FLAGS = ("URDF_USE_INERTIA_FROM_FILE", "URDF_IGNORE_VISUAL_SHAPES")
"""loadURDF flags of the part and the gripper: inertia from the URDF (module docstring), and
no visual shapes (DIRECT clients render nothing; building them cost 3 ms per part load)."""

PIECE_SHRINK = 0.001
"""m: each coacd piece is shrunk by PyBullet's collision margin of URDF meshes (module
docstring, "Contacts")."""

_COACD_PARAMS = {"max_convex_hull": -1, "resolution": 1000, "mcts_nodes": 20,
                 "mcts_iterations": 50, "mcts_max_depth": 2, "merge": True}
"""coacd parameters other than threshold, seed and preprocess mode (part of the cache key);
lighter than coacd's defaults (resolution 2000, mcts_iterations 150, mcts_max_depth 3),
measured in the docs."""


def preprocess_mode(mesh) -> str:
    """coacd's ``preprocess_mode`` for a part mesh (trimesh.Trimesh): ``"off"`` for a closed,
    consistently wound volume, else ``"auto"``.

    coacd's ``auto`` runs its own manifold check and, where that fails, rebuilds the mesh from
    a voxel grid of ``preprocess_resolution`` (50) cells a side before decomposing. Its check
    also fails closed volumes with nearly touching triangles ("Triangle self-intersection":
    tm_octagonal_pocket_bracket, tm_angle_block), and the 50-cell rebuild of a 229 mm bracket
    grew its pieces 3.2 mm past the true surface (volume 1.53 times the part's), where the
    fingers of planned grasps then collided; decomposed as it is, its pieces' vertices stay
    within 0.01 mm of the surface (volume 1.08 times). The check itself aborted coacd's process
    on so_d435_wrist_mount, which decomposes without it. An open mesh (trimesh's ``is_volume``
    false) keeps ``auto``: without the rebuild, coacd left some of one open part uncovered and
    grew another (docs/physics.md, "coacd's voxel rebuild")."""
    return "off" if mesh.is_volume else "auto"


@dataclass(frozen=True)
class PartBody:
    """Everything a worker needs to load the TRUE part: small and picklable.

    urdf_path : str, the part's URDF (one ``<collision>`` per convex piece, mass and inertia
        from trimesh); its folder is the cache entry holding the pieces
    part_sha256 : str, :attr:`planner.owner.part.Part.sha256` of the part it was made from
    mass : float, kg
    pieces : int, convex pieces (collision shapes) in the URDF
    """

    urdf_path: str
    part_sha256: str
    mass: float
    pieces: int


def cache_root(cache_dir: str | os.PathLike | None = None) -> Path:
    """The cache folder: ``cache_dir``, else ``$PPGP_CACHE``, else ``~/.cache/ppgp``."""
    if cache_dir is not None:
        return Path(cache_dir)
    env = os.environ.get(CACHE_ENV)
    if env:
        return Path(env)
    return Path.home() / ".cache" / "ppgp"


def coacd_version() -> str:
    return importlib.metadata.version("coacd")


def _entry_key(part_sha256: str, threshold: float, seed: int, preprocess: str) -> str:
    spec = {"format": FORMAT, "part_sha256": part_sha256, "threshold": float(threshold),
            "seed": int(seed), "coacd": coacd_version(), "shrink": PIECE_SHRINK,
            "preprocess_mode": preprocess, **_COACD_PARAMS}
    digest = hashlib.sha256(json.dumps(spec, sort_keys=True).encode()).hexdigest()
    return f"{part_sha256[:12]}-{digest[:20]}"


def _decompose(name: str, vertices: np.ndarray, faces: np.ndarray, threshold: float,
               seed: int, preprocess: str) -> list[tuple[np.ndarray, np.ndarray]]:
    """coacd pieces of part ``name``'s mesh (:func:`_run_coacd`), run in a child process: coacd
    aborts its process on some meshes (an assertion in the triangle intersection test of its
    manifold check on so_d435_wrist_mount, with ``auto``), which then becomes a one-line
    PpgpError here."""
    context = multiprocessing.get_context("spawn")
    with single_threaded_children(), ProcessPoolExecutor(1, mp_context=context) as pool:
        try:
            return pool.submit(_run_coacd, vertices, faces, threshold, seed, preprocess).result()
        except BrokenProcessPool:
            raise PpgpError(f"coacd crashed decomposing part {name} (threshold {threshold:g}): "
                            "try another --coacd-threshold, or repair the mesh") from None


def _run_coacd(vertices: np.ndarray, faces: np.ndarray, threshold: float, seed: int,
               preprocess: str) -> list[tuple[np.ndarray, np.ndarray]]:
    """coacd pieces of a mesh: list of ((v, 3) float, (f, 3) int), convex each; ``preprocess``
    is coacd's ``preprocess_mode`` (:func:`preprocess_mode`)."""
    import coacd

    coacd.set_log_level("error")
    mesh = coacd.Mesh(np.ascontiguousarray(vertices, dtype=np.float64),
                      np.ascontiguousarray(faces, dtype=np.int32))
    parts = coacd.run_coacd(mesh, threshold=float(threshold), seed=int(seed),
                            preprocess_mode=preprocess, **_COACD_PARAMS)
    return [(np.asarray(v, dtype=np.float64), np.asarray(f, dtype=np.int64)) for v, f in parts]


def shrink_hull(vertices: np.ndarray, faces: np.ndarray,
                margin: float) -> tuple[np.ndarray, np.ndarray, bool]:
    """A convex piece with every face plane moved inward by ``margin`` (m).

    vertices : (v, 3) float; faces : (f, 3) int (returned unchanged for a flat piece)

    Returns ``(vertices (k, 3), faces (g, 3) int, thin)``. A piece whose inradius is below
    ``2 * margin`` is shrunk by half its inradius only (``thin`` True), so it keeps a volume.
    """
    from scipy.optimize import linprog
    from scipy.spatial import ConvexHull, HalfspaceIntersection, QhullError

    try:
        hull = ConvexHull(vertices)
    except QhullError:
        return np.asarray(vertices, dtype=float), np.asarray(faces, dtype=np.int64), True
    eq = hull.equations  # unit normal . x + offset <= 0 inside
    # Chebyshev centre: the deepest interior point and its depth (the inradius)
    res = linprog(np.r_[np.zeros(3), -1.0], A_ub=np.c_[eq[:, :3], np.ones(len(eq))],
                  b_ub=-eq[:, 3], bounds=[(None, None)] * 3 + [(0, None)], method="highs")
    if not res.success or res.x[3] <= 0:
        return (*_hull_arrays(hull), True)
    radius = float(res.x[3])
    thin = radius < 2.0 * margin
    planes = eq.copy()
    planes[:, 3] += 0.5 * radius if thin else margin
    try:
        inner = ConvexHull(HalfspaceIntersection(planes, res.x[:3]).intersections)
    except QhullError:
        return (*_hull_arrays(hull), True)
    return (*_hull_arrays(inner), thin)


def _hull_arrays(hull) -> tuple[np.ndarray, np.ndarray]:
    """Vertices and outward-wound triangles of a scipy ConvexHull, vertices renumbered."""
    used = np.unique(hull.simplices)
    index = np.full(len(hull.points), -1)
    index[used] = np.arange(len(used))
    faces = index[hull.simplices]
    points = hull.points[used]
    tri = points[faces]
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    flip = np.einsum("ij,ij->i", normal, hull.equations[:, :3]) < 0
    faces[flip] = faces[flip][:, ::-1]
    return points, faces.astype(np.int64)


def _num(x: float) -> str:
    return repr(float(x) + 0.0)


def _obj_text(vertices: np.ndarray, faces: np.ndarray) -> str:
    lines = [f"v {_num(a)} {_num(b)} {_num(c)}" for a, b, c in vertices]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in faces]
    return "o piece\n" + "\n".join(lines) + "\n"


def urdf_text(pieces: int, mass: float, inertia_diag, mu: float = DEFAULT_MU) -> str:
    """The part URDF: one link, inertial at the origin, one mesh ``<collision>`` per piece."""
    ixx, iyy, izz = (float(v) for v in inertia_diag)
    collisions = "".join(
        f'    <collision>\n'
        f'      <origin xyz="0 0 0" rpy="0 0 0"/>\n'
        f'      <geometry><mesh filename="piece_{i:03d}.obj" scale="1 1 1"/></geometry>\n'
        f'    </collision>\n'
        for i in range(pieces)
    )
    return (
        '<?xml version="1.0"?>\n'
        '<!-- ppgp part body: link frame = part frame (COM, principal axes), metres -->\n'
        '<robot name="part">\n'
        '  <link name="part">\n'
        f'    <contact><lateral_friction value="{_num(mu)}"/></contact>\n'
        '    <inertial>\n'
        '      <origin xyz="0 0 0" rpy="0 0 0"/>\n'
        f'      <mass value="{_num(mass)}"/>\n'
        f'      <inertia ixx="{_num(ixx)}" ixy="0" ixz="0" iyy="{_num(iyy)}" iyz="0" '
        f'izz="{_num(izz)}"/>\n'
        '    </inertial>\n'
        + collisions
        + '  </link>\n'
        '</robot>\n'
    )


def _build_entry(final: Path, part, threshold: float, seed: int, preprocess: str) -> None:
    """Decompose ``part`` into a temporary folder beside ``final`` and rename it into place."""
    final.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{final.name}.", dir=final.parent))
    try:
        tmp.chmod(0o777 & ~current_umask())  # mkdtemp makes 0700; a shared cache must stay readable
        start = time.perf_counter()
        pieces = _decompose(part.name, part.mesh.vertices, part.mesh.faces, threshold, seed,
                            preprocess)
        seconds = time.perf_counter() - start
        if not pieces:
            raise PpgpError(f"coacd returned no convex pieces for part {part.name}: "
                            "check that the mesh encloses a volume")
        thin = 0
        for i, (v, f) in enumerate(pieces):
            if PIECE_SHRINK > 0:
                v, f, is_thin = shrink_hull(v, f, PIECE_SHRINK)
                thin += int(is_thin)
            (tmp / f"piece_{i:03d}.obj").write_text(_obj_text(v, f), encoding="utf-8")
        manifest = {"format": FORMAT, "part": part.name, "part_sha256": part.sha256,
                    "threshold": float(threshold), "seed": int(seed),
                    "coacd": coacd_version(),
                    "coacd_params": {"preprocess_mode": preprocess, **_COACD_PARAMS},
                    "shrink": PIECE_SHRINK, "pieces": len(pieces), "thin_pieces": thin,
                    "vertices": [len(v) for v, _ in pieces],
                    "coacd_seconds": round(seconds, 3)}
        (tmp / "manifest.json").write_text(json.dumps(manifest, indent=1) + "\n",
                                           encoding="utf-8")
        try:
            os.rename(tmp, final)
        except OSError:
            if not (final / "manifest.json").exists():
                raise
            shutil.rmtree(tmp, ignore_errors=True)  # another process finished it first
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


@contextmanager
def _entry_lock(entry: Path):
    """Hold an exclusive lock on ``entry`` (``.<key>.lock`` beside it, flock; the empty file
    stays) while it is built: a process that finds the entry missing while another builds it
    waits and reuses its pieces instead of running coacd again (the tests' processes, a
    campaign and its Ray twin, two users of one ``$PPGP_CACHE``). The rename in
    :func:`_build_entry` keeps an entry whole where locks do not hold (another machine on a
    network folder)."""
    entry.parent.mkdir(parents=True, exist_ok=True)
    with open(entry.parent / f".{entry.name}.lock", "a", encoding="utf-8") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def read_manifest(body_or_entry: PartBody | str | os.PathLike) -> dict:
    """The ``manifest.json`` of a body's cache entry (parameters, pieces, coacd seconds)."""
    folder = (Path(body_or_entry.urdf_path).parent if isinstance(body_or_entry, PartBody)
              else Path(body_or_entry))
    return json.loads((folder / "manifest.json").read_text(encoding="utf-8"))


def prepare_part_body(part, cache_dir: str | os.PathLike | None = None,
                      density: float = DEFAULT_DENSITY, threshold: float = DEFAULT_THRESHOLD,
                      seed: int = 0) -> PartBody:
    """Decompose the TRUE part (cached) and write its URDF; returns a :class:`PartBody`.

    part : planner.owner.part.Part (its ``mesh`` in the part frame, metres)
    cache_dir : cache folder (default ``$PPGP_CACHE`` or ``~/.cache/ppgp``, module docstring)
    density : kg/m^3, > 0
    threshold : coacd concavity threshold in (0, 1]
    seed : coacd seed, integer >= 0

    A second call with the same part, threshold and seed reuses the cached pieces (no coacd
    run); the URDF of each density is written once. A coacd run is announced before and
    after (its piece count and seconds) as INFO records of this module's logger.
    """
    check_real(density, "--density", "the density in kg/m^3", 0.0, low_open=True,
               hint=f"e.g. {DEFAULT_DENSITY:g}")
    check_real(threshold, "--coacd-threshold", "the coacd threshold", 0.0, 1.0, low_open=True,
               hint=f"e.g. {DEFAULT_THRESHOLD:g}")
    check_int(seed, "coacd seed", "the seed", low=0)
    root = cache_root(cache_dir)
    preprocess = preprocess_mode(part.mesh)
    entry = root / "coacd" / _entry_key(part.sha256, threshold, seed, preprocess)
    built_in = None  # seconds, when this call decomposed the part
    if not (entry / "manifest.json").exists():
        try:
            with _entry_lock(entry):
                if not (entry / "manifest.json").exists():  # not built while we waited
                    _log.info("decomposing %s into convex pieces with coacd (threshold %g; "
                              "first time for this part, cached in %s)...", part.name,
                              threshold, root)
                    start = time.perf_counter()
                    _build_entry(entry, part, threshold, seed, preprocess)
                    built_in = time.perf_counter() - start
        except PermissionError as err:
            raise PpgpError(f"cannot write the part cache {root}: {err.strerror}; set "
                            f"${CACHE_ENV} to a writable folder") from None
    manifest = read_manifest(entry)
    pieces = int(manifest["pieces"])
    if built_in is not None:
        _log.info("decomposed into %d piece%s in %.1f s", pieces, "" if pieces == 1 else "s",
                  built_in)
    mass = float(density) * float(part.volume)
    inertia = float(density) * np.diag(np.asarray(part.inertia, dtype=float))
    urdf = entry / f"part_d{_num(density)}.urdf"
    text = urdf_text(pieces, mass, inertia)
    if not urdf.exists() or urdf.read_text(encoding="utf-8") != text:
        write_bytes_atomic(urdf, text.encode("utf-8"))
    return PartBody(urdf_path=str(urdf), part_sha256=part.sha256, mass=mass, pieces=pieces)


@dataclass(frozen=True)
class ShippedBody:
    """A :class:`PartBody` with the bytes of its cache entry (``files``: (name, bytes) of the
    pieces, the URDF and the manifest, the manifest last), for a worker on another machine,
    whose cache may not hold it (:func:`ship_body`, :func:`landed_body`)."""

    body: PartBody
    files: tuple


def ship_body(body: PartBody) -> ShippedBody:
    """``body`` with the files of its cache entry (a few hundred kB: coacd's pieces)."""
    urdf = Path(body.urdf_path)
    names = sorted(p.name for p in urdf.parent.glob("piece_*.obj")) + [urdf.name,
                                                                        "manifest.json"]
    return ShippedBody(body, tuple((name, (urdf.parent / name).read_bytes()) for name in names))


def landed_body(shipped: ShippedBody) -> PartBody:
    """The shipped body on this machine: at its own path, whose entry is written there (each
    file atomically, the manifest last, which marks an entry complete) unless the cache
    already holds it (a cache on shared storage, or an earlier landing); the same bytes, so
    the same trials, on every machine."""
    body = shipped.body
    folder = Path(body.urdf_path).parent
    if not ((folder / "manifest.json").exists() and os.path.exists(body.urdf_path)):
        for name, data in shipped.files:
            write_bytes_atomic(folder / name, data)
    return body


def load_part_body(body: PartBody, client: int, T_world_part, mu: float = DEFAULT_MU,
                   friction_anchor: bool = False) -> int:
    """Load the part into a PyBullet client at ``T_world_part`` (4x4); returns the body id.

    The part is a rigid body (``useMaximalCoordinates``), not a one-link btMultiBody: its
    contacts with a rigid table then take Bullet's rigid-body solver path (rolling friction
    once per contact manifold rather than per point), which made the grasp trials on an
    84-piece part 10 % faster with the same outcomes.

    The part's lateral friction is set to ``mu`` (the effective coefficient when the other body
    has 1.0); ``friction_anchor`` turns PyBullet's friction anchors on for all its contacts
    (the grasp trials do, see "Friction" above); rolling and spinning friction stay 0,
    restitution 0.
    """
    from sim.quiet_pybullet import p

    if not os.path.exists(body.urdf_path):
        raise PpgpError(f"part body {body.urdf_path} is missing (cache cleared?): prepare the "
                        "part body again")
    T = np.asarray(T_world_part, dtype=float)
    uid = p.loadURDF(body.urdf_path, T[:3, 3].tolist(), matrix_to_quaternion(T[:3, :3]),
                     flags=load_flags(), useMaximalCoordinates=True, physicsClientId=client)
    p.changeDynamics(uid, -1, lateralFriction=float(mu),
                     frictionAnchor=1 if friction_anchor else 0, physicsClientId=client)
    return uid


def load_flags() -> int:
    """The loadURDF flags of :data:`LOAD_FLAGS`, or'ed."""
    from sim.quiet_pybullet import p

    flags = 0
    for name in LOAD_FLAGS:
        flags |= getattr(p, name)
    return flags


def matrix_to_quaternion(R) -> list[float]:
    """PyBullet quaternion [x, y, z, w] of a 3x3 rotation matrix (w >= 0)."""
    R = np.asarray(R, dtype=float)
    trace = R[0, 0] + R[1, 1] + R[2, 2]
    if trace > 0.0:
        s = 2.0 * math.sqrt(trace + 1.0)
        q = [(R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s, 0.25 * s]
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q = [0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s, (R[2, 1] - R[1, 2]) / s]
    elif R[1, 1] > R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        q = [(R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s, (R[0, 2] - R[2, 0]) / s]
    else:
        s = 2.0 * math.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        q = [(R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s, (R[1, 0] - R[0, 1]) / s]
    q = np.asarray(q)
    q /= np.linalg.norm(q)
    if q[3] < 0:
        q = -q
    return [float(v) for v in q]


def pose_matrix(position, quaternion) -> np.ndarray:
    """4x4 transform of a PyBullet (position, quaternion [x, y, z, w])."""
    x, y, z, w = (float(v) for v in quaternion)
    T = np.eye(4)
    T[:3, :3] = [
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ]
    T[:3, 3] = [float(v) for v in position]
    return T
