"""Pictures of a label before masking (privacy side): a PNG of views and a coloured mesh.

:func:`preview_png` draws the part with its private faces red and its public faces grey in a
2 x 2 grid of views. The first panels are the label's own ``view`` selectors (up to four),
seen through exactly the camera of :func:`planner.owner.labels.view_camera` with their
rectangle outlined in blue, so what the rectangle caught can be checked; the remaining panels
are iso views from four opposite octants (azimuth 45, 225 above and 135, 315 below the file's
xy plane, elevation +-35 degrees, a 30 degree field of view), which together see every side of
the part. Each panel is framed on the part's file-frame bounding sphere.

Each panel is ray cast (embree, through trimesh): one ray per pixel centre of the panel, at the
panel's size in the PNG, so occlusion is exact; a face is shaded by a headlight,
``AMBIENT + (1 - AMBIENT) |cos|`` of the angle between its normal and the ray. A private face
smaller than a pixel could fall between pixel centres, so every private face whose centroid
the camera sees (:func:`planner.owner.labels.visible_faces`) also paints the pixel its
centroid projects to: every private face seen in a view shows in it, and red appears only
where private faces are. matplotlib (Agg, no pyplot state) lays out the panels, titles and
rectangles; the same input gives the same PNG bytes (no timestamp or software tag).

:func:`coloured_mesh` is the part in its file frame and units with one colour per face (the same
red and grey), for a mesh viewer; ``.ply`` and ``.glb`` keep face colours.
"""

from __future__ import annotations

import io
from collections.abc import Sequence

import numpy as np
import trimesh
from trimesh.ray.ray_pyembree import RayMeshIntersector

from planner.errors import PpgpError
from planner.owner.camera import Camera
from planner.owner.labels import Labels, view_camera, visible_faces
from planner.owner.part import Part

PRIVATE_RGB = (0.86, 0.08, 0.08)
PUBLIC_RGB = (0.78, 0.78, 0.78)
BACKGROUND_RGB = (1.0, 1.0, 1.0)
RECT_RGB = (0.1, 0.3, 0.9)
ISO_VIEWS = ((45.0, 35.0), (225.0, 35.0), (135.0, -35.0), (315.0, -35.0))
"""(azimuth, elevation) in degrees of the iso panels, in the order they fill the grid."""
ISO_FOV_Y = float(np.radians(30.0))
PANELS = 4
PANEL_INCHES = 4.0
DPI = 100
AMBIENT = 0.3
"""Shade of a face seen edge-on; a face seen straight on has shade 1."""
MESH_SUFFIXES = (".ply", ".glb")


def preview_size() -> tuple[int, int]:
    """(width, height) in pixels of :func:`preview_png`'s image."""
    side = int(round(2 * PANEL_INCHES * DPI))
    return side, side + int(round(0.4 * DPI))


def _panels(part: Part, selectors: Sequence[dict]) -> list[tuple[str, Camera, list | None]]:
    """(title, camera, rect or None) of each panel: the label's views first, then iso views."""
    panels = []
    views = [s for s in selectors if s["kind"] == "view"]
    for number, view in enumerate(views[:PANELS], start=1):
        camera = view_camera(part, view["azimuth"], view["elevation"], view["fov_y"],
                             view["aspect"])
        title = (f"--view {number}: az {view['azimuth']:g} el {view['elevation']:g}, "
                 "its --rect in blue")
        panels.append((title, camera, view["rect"]))
    for azimuth, elevation in ISO_VIEWS[:PANELS - len(panels)]:
        camera = view_camera(part, azimuth, elevation, ISO_FOV_Y)
        panels.append((f"az {azimuth:g} el {elevation:g}", camera, None))
    return panels


def render_view(part: Part, private: np.ndarray, camera: Camera, width: int,
                height: int) -> np.ndarray:
    """(height, width, 3) float RGB in [0, 1]: the part seen by ``camera`` (file frame and
    units), private faces ((F,) bool) red, public grey, background white (module docstring)."""
    vertices = part.to_file_frame(part.mesh.vertices)
    mesh = trimesh.Trimesh(vertices, part.mesh.faces, process=False)
    normals = part.mesh.face_normals @ part.T_file_part[:3, :3].T
    tan = np.tan(camera.fov_y / 2.0)
    u = (np.arange(width) + 0.5) / width
    v = (np.arange(height) + 0.5) / height
    x, y = np.meshgrid((2.0 * u - 1.0) * tan * camera.aspect, (2.0 * v - 1.0) * tan)
    local = np.stack([x, y, np.ones_like(x)], axis=-1).reshape(-1, 3)
    directions = local @ camera.rotation.T
    directions /= np.linalg.norm(directions, axis=1)[:, None]
    origins = np.broadcast_to(camera.position, directions.shape)
    hit = RayMeshIntersector(mesh).intersects_first(origins, directions)
    image = np.broadcast_to(np.asarray(BACKGROUND_RGB), directions.shape).copy()
    seen = hit >= 0
    faces = hit[seen]
    shade = AMBIENT + (1.0 - AMBIENT) * np.abs(
        np.einsum("ij,ij->i", normals[faces], directions[seen]))
    image[seen] = np.where(private[faces, None], PRIVATE_RGB, PUBLIC_RGB) * shade[:, None]
    image = image.reshape(height, width, 3)
    candidates = np.flatnonzero(private)
    if len(candidates):
        uv, _ = camera.project(mesh.triangles_center[candidates])
        inside = np.all((uv >= 0.0) & (uv < 1.0), axis=1)
        candidates, uv = candidates[inside], uv[inside]
    if len(candidates):
        shown = visible_faces(part, camera, candidates)
        columns = (uv[shown, 0] * width).astype(np.int64)
        rows = (uv[shown, 1] * height).astype(np.int64)
        image[rows, columns] = PRIVATE_RGB
    return image


def _pixels(ax) -> int:
    """The side in pixels of the square panel ``ax`` (after the figure's layout)."""
    box = ax.get_window_extent()
    return int(min(box.width, box.height))


def _draw_panel(ax, part: Part, private: np.ndarray, title: str, camera: Camera,
                rect: list | None) -> None:
    """Render one view into ``ax`` at the axes' own pixel size, with its ``rect`` outline."""
    from matplotlib.patches import Rectangle

    side = _pixels(ax)
    aspect = camera.aspect
    width, height = ((side, max(1, round(side / aspect))) if aspect >= 1.0
                     else (max(1, round(side * aspect)), side))
    image = render_view(part, private, camera, width, height)
    ax.imshow(image, extent=(0.0, aspect, 0.0, 1.0), origin="upper", interpolation="nearest")
    if rect is not None:
        u0, v0, u1, v1 = rect
        ax.add_patch(Rectangle((u0 * aspect, 1.0 - v1), (u1 - u0) * aspect, v1 - v0,
                               fill=False, edgecolor=RECT_RGB, linewidth=1.2, linestyle="--"))
    ax.set_xlim(0.0, aspect)
    ax.set_ylim(0.0, 1.0)
    ax.set_xticks([])
    ax.set_yticks([])
    ax.set_title(title, fontsize=9)


def preview_png(part: Part, labels: Labels) -> bytes:
    """PNG bytes of the label's views (module docstring), :func:`preview_size` pixels."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    _check(part, labels)
    width, height = preview_size()
    figure = Figure(figsize=(width / DPI, height / DPI), dpi=DPI)
    FigureCanvasAgg(figure)
    axes = figure.subplots(2, 2)
    figure.subplots_adjust(left=0.02, right=0.98, bottom=0.02, top=0.9, wspace=0.05,
                           hspace=0.12)
    for ax, (title, camera, rect) in zip(axes.flat, _panels(part, labels.selectors)):
        _draw_panel(ax, part, labels.private, title, camera, rect)
    figure.suptitle(f"{part.name}: {labels.count} of {len(labels.private)} faces private "
                    f"(red), gamma = {labels.gamma:.4f}; file frame, {part.units}", fontsize=10)
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=DPI, metadata={"Software": None})
    return buffer.getvalue()


def check_mesh_suffix(path: str) -> str:
    """The file type of a preview mesh path (``ply`` or ``glb``); PpgpError for another."""
    suffix = "." + str(path).rsplit(".", 1)[-1].lower() if "." in str(path) else ""
    if suffix not in MESH_SUFFIXES:
        raise PpgpError(f"cannot write a coloured preview mesh to {path!r}: give a file name "
                        f"ending in {' or '.join(MESH_SUFFIXES)} (formats with face colours)")
    return suffix[1:]


def coloured_mesh(part: Part, labels: Labels, file_type: str) -> bytes:
    """The part in its file frame and units, private faces red and public grey, as the bytes
    of a ``file_type`` (``ply`` | ``glb``) file."""
    _check(part, labels)
    colours = np.where(labels.private[:, None], PRIVATE_RGB, PUBLIC_RGB)
    rgba = np.concatenate([np.round(colours * 255), np.full((len(colours), 1), 255)], axis=1)
    mesh = trimesh.Trimesh(part.to_file_frame(part.mesh.vertices), part.mesh.faces,
                           face_colors=rgba.astype(np.uint8), process=False)
    return mesh.export(file_type=file_type)


def _check(part: Part, labels: Labels) -> None:
    if labels.part_sha256 != part.sha256 or len(labels.private) != len(part.mesh.faces):
        raise PpgpError(f"these labels were made for another part than {part.name}")
