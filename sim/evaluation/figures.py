"""The evaluation figures as PNG files: Figure 6 (both tradeoffs), the reliability diagram, Figure 7.

Every function draws with matplotlib's Agg backend (headless) at a fixed size and dpi, writes
the PNG without a Software or date stamp, and replaces ``path`` atomically, so the same inputs
give the same bytes. The pixel size of a figure is ``FIGSIZE * dpi`` (``FIGURE7_SIZE`` for
Figure 7), rounded down.
"""

from __future__ import annotations

import io
import os
from dataclasses import dataclass

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import trimesh  # noqa: E402
from matplotlib import patheffects  # noqa: E402
from matplotlib.cm import ScalarMappable  # noqa: E402
from matplotlib.colors import Normalize  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from mpl_toolkits.mplot3d.art3d import Line3DCollection, Poly3DCollection  # noqa: E402

from planner.jsonio import write_bytes_atomic  # noqa: E402

DPI = 100
FIGSIZE = (6.4, 4.8)  # inches: Figure 6 and the reliability diagram
FIGURE7_SIZE = (11.0, 5.0)  # inches: two panels and a colour bar
P_F_CMAP = "RdYlGn"  # red (P_F 0) .. green (P_F 1): no blue, which marks the private zone
PRIVATE_RGB = (0.16, 0.38, 0.90)
PUBLIC_RGB = (0.72, 0.72, 0.72)
ZOOM = 1.35  # Figure 7: the cube of axis limits fills the panel (its corners may leave it)
PAINT_EDGE = 0.05  # Figure 7: faces are split to edges below this fraction of the panel's cube
AMBIENT = 0.35  # Lambert shading: colour * (AMBIENT + (1 - AMBIENT) * max(0, n . light))

_OUTLINE = patheffects.Stroke(linewidth=3.5, foreground="0.15")  # grasps stand out on grey

__all__ = [
    "DPI", "FIGSIZE", "FIGURE7_SIZE", "GraspView", "P_F_CMAP", "grasp_views_png",
    "privacy_coverage_png", "reliability_png", "robustness_coverage_png",
]


def _save(fig: Figure, path: str | os.PathLike, dpi: int) -> None:
    """Render ``fig`` to PNG bytes (no metadata stamps) and write them to ``path`` atomically."""
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=dpi, metadata={"Software": None})
    plt.close(fig)
    write_bytes_atomic(path, buffer.getvalue())


def _value(x: float | None) -> float:
    """A metric for plotting: null becomes NaN (a gap in the line)."""
    return np.nan if x is None else float(x)


def _coverage_png(series: list[dict], key: str, xlabel: str, title: str,
                  path: str | os.PathLike, dpi: int) -> None:
    """Coverage alpha against ``point[key]``, one line per entry of ``series``."""
    fig = plt.figure(figsize=FIGSIZE)
    ax = fig.add_axes((0.11, 0.11, 0.85, 0.80))
    for entry in series:
        x = [_value(p[key]) for p in entry["points"]]
        y = [_value(p["coverage"]) for p in entry["points"]]
        ax.plot(x, y, marker="o", markersize=4, label=f"{entry['part']} ({entry['method']})")
    if series:
        ax.legend(loc="lower left", fontsize="small")
    else:
        ax.text(0.5, 0.5, "no data", ha="center", va="center", transform=ax.transAxes)
    ax.set_ylim(0.0, 1.02)
    ax.set_xlabel(xlabel)
    ax.set_ylabel("coverage alpha")
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    _save(fig, path, dpi)


def privacy_coverage_png(series: list[dict], path: str | os.PathLike, *, dpi: int = DPI) -> None:
    """Figure 6 left: coverage alpha against privacy gamma over nested masks, one line per part.

    series : ``metrics["figure6"]["privacy_coverage"]``, entries ``{"part", "method", "points":
        [{"gamma", "coverage"}]}``, gamma ascending (null coverage leaves a gap)
    """
    _coverage_png(series, "gamma", "privacy gamma (private area / total area)",
                  "Privacy-coverage tradeoff", path, dpi)


def robustness_coverage_png(series: list[dict], path: str | os.PathLike, *, dpi: int = DPI) -> None:
    """Figure 6 right: coverage alpha against the robustness threshold tau, one line per part.

    series : ``metrics["figure6"]["robustness_coverage"]``, entries ``{"part", "method",
        "points": [{"tau", "coverage"}]}`` with tau 0, 0.05, ..., 1
    """
    _coverage_png(series, "tau", "robustness threshold tau", "Robustness-coverage tradeoff",
                  path, dpi)


def _metric_text(name: str, value: float | None) -> str:
    return f"{name} {'n/a' if value is None else f'{value:.3f}'}"


def reliability_png(calibration: dict, path: str | os.PathLike, *, dpi: int = DPI) -> None:
    """The reliability diagram: mean P_F against lift success rate per bin, with bin counts.

    calibration : ``metrics["calibration"]``: ``trials``, ``positives``, ``brier`` and
        ``roc_auc`` (null when undefined, shown as n/a), ``bins: [{"lo", "hi", "count",
        "mean_p_f", "success_rate"}]``; empty bins (count 0 or null means) draw no point
    """
    fig = plt.figure(figsize=FIGSIZE)
    ax = fig.add_axes((0.11, 0.33, 0.85, 0.55))
    strip = fig.add_axes((0.11, 0.09, 0.85, 0.17), sharex=ax)
    bins = calibration["bins"]
    ax.plot([0.0, 1.0], [0.0, 1.0], linestyle="--", color="0.5", linewidth=1,
            label="perfect calibration")
    filled = [b for b in bins if b["count"] > 0 and b["mean_p_f"] is not None
              and b["success_rate"] is not None]
    if filled:
        ax.plot([b["mean_p_f"] for b in filled], [b["success_rate"] for b in filled],
                marker="o", color="tab:red", label="simulated trials")
    else:
        ax.text(0.5, 0.5, "no simulated trials", ha="center", va="center", transform=ax.transAxes)
    ax.set_xlim(0.0, 1.0)
    ax.set_ylim(-0.02, 1.02)
    ax.set_ylabel("lift success rate")
    ax.legend(loc="upper left", fontsize="small")
    ax.grid(True, alpha=0.3)
    ax.tick_params(labelbottom=False)
    ax.set_title(f"P_F against simulated lift: {calibration['trials']} trials, "
                 f"{calibration['positives']} lifted\n"
                 f"{_metric_text('Brier', calibration['brier'])}, "
                 f"{_metric_text('ROC AUC', calibration['roc_auc'])}", fontsize="medium")
    lo = np.array([b["lo"] for b in bins], dtype=float)
    hi = np.array([b["hi"] for b in bins], dtype=float)
    counts = np.array([b["count"] for b in bins], dtype=float)
    strip.bar(lo, counts, width=hi - lo, align="edge", color="0.6", edgecolor="0.3")
    for x, count in zip((lo + hi) / 2, counts):
        if count > 0:
            strip.annotate(f"{count:.0f}", (x, count), ha="center", va="bottom", fontsize="x-small")
    strip.set_ylim(0.0, max(1.0, counts.max(initial=0.0)) * 1.35)
    strip.set_xlabel("P_F (bin)")
    strip.set_ylabel("trials")
    _save(fig, path, dpi)


@dataclass(frozen=True, eq=False)
class GraspView:
    """One panel of Figure 7: a mesh with its blue zone and grasps coloured by P_F.

    vertices : (v, 3) float, metres
    faces : (f, 3) int, indices into ``vertices``, outward wound (back faces are culled)
    blue : (f,) bool, faces drawn in blue: the private faces on the true part, the mask
        surface on the masked part
    centers : (k, 3) float, grasp centres, metres, same frame as ``vertices``
    axes : (k, 3) float, unit grasp axes (contact 1 to contact 2)
    widths : (k,) float, jaw widths, metres: each grasp is drawn as a segment of this length
        along its axis through its centre
    p_f : (k,) float in [0, 1]
    label : panel title, e.g. ``"true part, unmasked plan"`` or ``"hull package, hull plan, alpha
        = 0.81"``
    """

    vertices: np.ndarray
    faces: np.ndarray
    blue: np.ndarray
    centers: np.ndarray
    axes: np.ndarray
    widths: np.ndarray
    p_f: np.ndarray
    label: str

    def __post_init__(self) -> None:
        for name, dtype, shape in (("vertices", float, (-1, 3)), ("faces", np.int64, (-1, 3)),
                                   ("blue", bool, (-1,)), ("centers", float, (-1, 3)),
                                   ("axes", float, (-1, 3)), ("widths", float, (-1,)),
                                   ("p_f", float, (-1,))):
            value = np.asarray(getattr(self, name), dtype=dtype)
            if value.ndim != len(shape) or (len(shape) == 2 and value.shape[1] != 3):
                raise ValueError(f"GraspView.{name} must have shape {shape}, got {value.shape}")
            object.__setattr__(self, name, value)
        if len(self.blue) != len(self.faces):
            raise ValueError(f"GraspView.blue has {len(self.blue)} entries for {len(self.faces)} faces")
        k = len(self.centers)
        if not len(self.axes) == len(self.widths) == len(self.p_f) == k:
            raise ValueError("GraspView centers, axes, widths and p_f must have the same length")

    @classmethod
    def from_grasps(cls, vertices: np.ndarray, faces: np.ndarray, blue: np.ndarray,
                    grasps: list[dict], label: str) -> GraspView:
        """A view of grasps as grasps.json writes them (``center``, ``axis``, ``width``, ``p_f``)."""
        def column(key: str, width: int) -> np.ndarray:
            return np.array([g[key] for g in grasps], dtype=float).reshape(-1, width)
        return cls(vertices, faces, blue, column("center", 3), column("axis", 3),
                   column("width", 1)[:, 0], column("p_f", 1)[:, 0], label)

    def transformed(self, T: np.ndarray) -> GraspView:
        """The same view in another frame: ``T`` (4, 4) maps this view's frame to the new one
        (e.g. a stable pose's ``T_table_part``, to draw the part resting on its table)."""
        R, t = np.asarray(T, dtype=float)[:3, :3], np.asarray(T, dtype=float)[:3, 3]
        return GraspView(self.vertices @ R.T + t, self.faces, self.blue, self.centers @ R.T + t,
                         self.axes @ R.T, self.widths, self.p_f, self.label)

    def segments(self) -> np.ndarray:
        """(k, 2, 3) jaw segments: centre -/+ width / 2 along the axis."""
        half = self.axes * (self.widths / 2)[:, None]
        return np.stack([self.centers - half, self.centers + half], axis=1)


def _eye(elevation: float, azimuth: float) -> np.ndarray:
    """(3,) unit vector from the scene towards matplotlib's camera at (elevation, azimuth) degrees."""
    e, a = np.radians(elevation), np.radians(azimuth)
    return np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])


def _shaded_faces(view: GraspView, eye: np.ndarray,
                  max_edge: float) -> tuple[np.ndarray, np.ndarray]:
    """The faces facing the camera as (m, 3, 3) triangles and their (m, 3) Lambert-shaded RGB.

    Faces are first split until no edge is longer than ``max_edge`` (m): matplotlib paints a
    collection back to front by each polygon's mean depth, so one large face (a block's whole
    side) would be painted over the walls of a hole behind it."""
    vertices, faces, source = trimesh.remesh.subdivide_to_size(
        view.vertices, view.faces, max_edge, max_iter=16, return_index=True)
    blue = view.blue[source]
    tri = vertices[faces]
    normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    lengths = np.linalg.norm(normals, axis=1)
    front = lengths > 0
    front[front] = normals[front] @ eye > 0
    normals = normals[front] / lengths[front, None]
    light = eye + np.array([0.0, 0.0, 0.6])
    light /= np.linalg.norm(light)
    shade = AMBIENT + (1 - AMBIENT) * np.clip(normals @ light, 0.0, 1.0)
    base = np.where(blue[front, None], PRIVATE_RGB, PUBLIC_RGB)
    return tri[front], base * shade[:, None]


def _cube_limits(views: tuple[GraspView, ...]) -> tuple[np.ndarray, float]:
    """Centre (3,) and half side of one cube holding every mesh and grasp segment of ``views``."""
    points = np.concatenate([np.concatenate([v.vertices, v.segments().reshape(-1, 3)])
                             for v in views])
    lo, hi = points.min(axis=0), points.max(axis=0)
    return (lo + hi) / 2, max(float((hi - lo).max()) / 2, 1e-6)


def grasp_views_png(left: GraspView, right: GraspView, path: str | os.PathLike,
                    title: str | None = None, *, elevation: float = 30.0,
                    azimuth: float = -60.0, dpi: int = DPI) -> None:
    """Figure 7 for one part: ``left`` (original part) beside ``right`` (masked part).

    Both panels use the same orthographic camera (``elevation``, ``azimuth`` in degrees, as
    matplotlib's ``view_init``), the same cube of axis limits and equal aspect. Meshes are drawn
    as one collection of their camera-facing faces, Lambert-shaded, blue faces in blue, the rest
    grey; grasps are segments drawn over the mesh, coloured by P_F on a fixed 0..1 scale
    (colour bar at the right), most robust on top.
    """
    fig = plt.figure(figsize=FIGURE7_SIZE)
    eye = _eye(elevation, azimuth)
    centre, half = _cube_limits((left, right))
    cmap = plt.get_cmap(P_F_CMAP)
    norm = Normalize(0.0, 1.0)
    for view, rect in ((left, (0.0, 0.02, 0.45, 0.86)), (right, (0.45, 0.02, 0.45, 0.86))):
        ax = fig.add_axes(rect, projection="3d", computed_zorder=False)
        ax.set_proj_type("ortho")
        ax.view_init(elev=elevation, azim=azimuth)
        triangles, colours = _shaded_faces(view, eye, PAINT_EDGE * 2 * half)
        ax.add_collection3d(Poly3DCollection(triangles, facecolors=colours, edgecolors=colours,
                                             linewidths=0.3, zorder=1))
        order = np.argsort(view.p_f, kind="stable")
        if len(order):  # a plan without grasps shows its mesh only
            ax.add_collection3d(Line3DCollection(
                view.segments()[order], colors=cmap(norm(view.p_f[order])), linewidths=2.5,
                zorder=2, path_effects=[_OUTLINE, patheffects.Normal()]))
        for setter, c in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), centre):
            setter(c - half, c + half)
        ax.set_box_aspect((1, 1, 1), zoom=ZOOM)
        ax.set_axis_off()
        ax.set_title(view.label, fontsize="medium")
    bar = fig.add_axes((0.925, 0.15, 0.018, 0.66))
    fig.colorbar(ScalarMappable(norm=norm, cmap=cmap), cax=bar, label="P_F")
    if title:
        fig.suptitle(title)
    _save(fig, path, dpi)
