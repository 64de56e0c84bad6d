"""The browser labelling tool (paper V-A) behind ``ppgp label PART --gui`` (privacy side).

A local viser page shows the part in its file frame and units with an orbit camera. Shift-drag a
rectangle: the triangles whose centroid projects inside it (optionally the visible ones only)
turn blue; Accept adds them to the label (red), Reject discards them; selections combine in
order (a union, less those made in "remove" mode); Undo drops the last one, Clear all of them.
A built-in part also offers its named features. Live figures show the private faces, gamma and
the private zone's connected components, and a toggle shows the part as each masking method
would send it, with the public area it loses. Save writes labels.json; nothing is written
otherwise.

Every rectangle is the ``view`` selector of :mod:`planner.owner.labels` with the camera it was
drawn in, and its faces are picked by that selector's own code (:func:`labels.select`), so
``ppgp label PART --view AZ EL --rect U0 V0 U1 V1 --aspect A`` gives the same
``private_faces`` byte for byte. For that the page's camera is kept to the family of
:func:`labels.view_camera`: it orbits the centre of the part's file-frame bounding box at the
distance that frames its bounding sphere, with viser's default 75 degree vertical field of view
and +z up; zoom is locked and a pan is undone. When a rectangle comes in, azimuth and
elevation (to 1e-6 degree) and the aspect (canvas width / height, exact) are read from the
page's camera, the rectangle (viser's ``on_rect_select`` coordinates, to 1e-6) from the event;
a camera that does not project the part's bounding box within :data:`CAMERA_TOLERANCE`
of the selector's camera is refused, so the selection is always the one seen on the screen.

The page is served on loopback unless the caller gives another host, and viser's share button
(a tunnel to a public address) is hidden. Parts of up to 500,000 faces stay responsive: above :data:`DISPLAY_FACES` faces the page shows a
mesh decimated by vertex clustering (:func:`display_mesh`); selections are always made on the
full mesh.

:class:`LabelSession` is the tool without a browser (selections, figures, saving);
:func:`serve` puts it on a viser page.
"""

from __future__ import annotations

import contextlib
import io
import math
import shlex
import socket
import threading
from dataclasses import dataclass

import numpy as np

from planner.errors import PpgpError
from planner.jsonio import write_json_atomic
from planner.owner.camera import DEFAULT_FOV_Y, Camera
from planner.owner.label_preview import PRIVATE_RGB, PUBLIC_RGB
from planner.owner.labels import (
    Labels,
    file_bounds,
    labels_document,
    labels_from_masks,
    normalize_selector,
    select,
    view_camera,
)
from planner.owner.masking import MaskedPart, mask_part, surface_area
from planner.owner.part import Part
from planner.owner.replacements import private_components
from planner.package import METHODS
from planner.roles import ROLE_PUBLIC

DISPLAY_FACES = 200_000
"""Above this many faces the page draws a decimated mesh (selection uses the full one)."""
CAMERA_TOLERANCE = 1e-4
"""Largest difference, in normalized screen coordinates, between where the page's camera and
the view selector's camera put the corners of the part's bounding box."""
DIGITS = 6
"""Decimals kept of azimuth and elevation (degrees) and of the rectangle's coordinates."""
SELECTION_RGB = (0.12, 0.35, 0.95)
"""The blue of a selection not yet accepted."""
MASK_RGB = (0.95, 0.6, 0.1)
"""Mask surface (replacement geometry) in the masked preview."""
OVERLAY_OFFSET = 2e-3
"""Selection and label faces are drawn lifted off the part along their normals by this
fraction of the bounding-sphere radius, so they show on top of it."""
START_VIEW = (-60.0, 35.0)
"""Azimuth and elevation (degrees) the page opens at."""
TRUE_PART = "true part"


@dataclass(frozen=True, eq=False)
class Step:
    """One selection: its canonical selector record and the (F,) bool faces it picks."""

    record: dict
    faces: np.ndarray


def _rgb255(rgb) -> tuple[int, int, int]:
    return tuple(int(round(255 * c)) for c in rgb)


def display_mesh(vertices: np.ndarray, faces: np.ndarray, limit: int = DISPLAY_FACES
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The mesh to draw: the mesh itself up to ``limit`` faces, else a vertex clustering.

    vertices : (V, 3) float, faces : (F, 3) int
    returns (vertices (V', 3) float, faces (F', 3) int64, source (F',) int64): each drawn face
    is face ``source[i]`` of the input with its corners moved to the mean of their grid cell;
    faces that collapse are dropped. The cell grows from the size that leaves about ``limit``
    faces on the surface until at most ``limit`` remain.
    """
    faces = np.asarray(faces, dtype=np.int64)
    if len(faces) <= limit:
        return np.asarray(vertices, dtype=np.float64), faces, np.arange(len(faces))
    vertices = np.asarray(vertices, dtype=np.float64)
    lower = vertices.min(axis=0)
    cell = math.sqrt(2.0 * surface_area(vertices, faces) / limit)
    while True:
        keys = np.floor((vertices - lower) / cell).astype(np.int64)
        _, cluster = np.unique(keys, axis=0, return_inverse=True)
        cluster = cluster.reshape(-1)
        mapped = cluster[faces]
        keep = ((mapped[:, 0] != mapped[:, 1]) & (mapped[:, 1] != mapped[:, 2])
                & (mapped[:, 0] != mapped[:, 2]))
        if keep.sum() <= limit:
            break
        cell *= 1.25
    count = np.bincount(cluster)
    means = np.stack([np.bincount(cluster, vertices[:, k]) for k in range(3)], axis=1)
    return means / count[:, None], mapped[keep], np.flatnonzero(keep)


def listen_check(host: str, port: int) -> None:
    """PpgpError (one line) unless a server can listen on ``host``:``port`` (0: any port)."""
    try:
        family = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)[0][0]
    except socket.gaierror as err:
        raise PpgpError(f"--host {host}: not an address of this machine ({err.strerror})"
                        ) from None
    with socket.socket(family, socket.SOCK_STREAM) as probe:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            probe.bind((host, port))
        except OSError as err:
            what = (f"port {port} on {host} is in use: give another --port"
                    if err.errno == 98 else
                    f"cannot listen on {host} ({err.strerror}): give an address of this "
                    "machine as --host")
            raise PpgpError(what) from None


class LabelSession:
    """A labelling session of one part, without the browser (thread-safe).

    part : the loaded part; initial : canonical selector records to start from (accepted)
    Selections are proposed (:meth:`propose_view`, :meth:`propose_feature`), then accepted or
    rejected; the label is the accepted ones in order (:func:`labels.labels_from_masks`).
    """

    def __init__(self, part: Part, initial: tuple[dict, ...] = ()) -> None:
        self.part = part
        self.lock = threading.RLock()
        self.steps: list[Step] = [Step(r, select(part, r)) for r in initial]
        self.pending: Step | None = None
        lower, upper = file_bounds(part)
        self.center = (lower + upper) / 2.0
        self.radius = float(np.linalg.norm(upper - lower)) / 2.0
        self.corners = np.array([[x, y, z] for x in (lower[0], upper[0])
                                 for y in (lower[1], upper[1]) for z in (lower[2], upper[2])])
        self._labels = self._make_labels()
        self._masked: dict[str, MaskedPart | str] = {}

    # ---- selections -----------------------------------------------------------------

    def view_record(self, camera: Camera, rect, visible_only: bool, remove: bool) -> dict:
        """The ``view`` selector of a rectangle drawn with ``camera`` (file frame and units).

        rect : [u0, v0, u1, v1], viser's normalized screen coordinates
        Raises PpgpError if ``camera`` is not (within :data:`CAMERA_TOLERANCE`) the camera of
        :func:`labels.view_camera` at its own azimuth and elevation, or the box is empty.
        """
        offset = camera.position - camera.look_at
        azimuth = round(math.degrees(math.atan2(offset[1], offset[0])), DIGITS)
        elevation = round(math.degrees(math.atan2(offset[2], math.hypot(offset[0], offset[1]))),
                          DIGITS)
        rect = [round(float(v), DIGITS) for v in rect]
        if not (rect[0] < rect[2] and rect[1] < rect[3]):
            raise PpgpError("that rectangle is empty: hold shift and drag a box over the part")
        record = normalize_selector({
            "kind": "view", "azimuth": azimuth, "elevation": elevation, "rect": rect,
            "visible_only": bool(visible_only), "fov_y": DEFAULT_FOV_Y,
            "aspect": float(camera.aspect), "remove": bool(remove)})
        same = view_camera(self.part, azimuth, elevation, DEFAULT_FOV_Y, record["aspect"])
        seen, _ = camera.project(self.corners)
        expected, _ = same.project(self.corners)
        if not np.all(np.abs(seen - expected) <= CAMERA_TOLERANCE):
            raise PpgpError("this view is not one 'ppgp label --view' can repeat (moved off "
                            "the orbit, or within 0.1 degree of straight above or below): "
                            "press View: Reset or Set and draw again")
        return record

    def propose(self, record: dict) -> Step:
        """Select the faces of a canonical selector record as the pending (blue) selection."""
        faces = select(self.part, record)
        if not faces.any():
            raise PpgpError("no triangle's centroid is in that rectangle: draw it over the part")
        with self.lock:
            self.pending = Step(record, faces)
            return self.pending

    def propose_feature(self, name: str, remove: bool) -> Step:
        """The pending selection of a built-in part's named feature."""
        return self.propose(normalize_selector({"kind": "feature", "name": name,
                                                "remove": bool(remove)}))

    def accept(self) -> bool:
        """Add the pending selection to the label; False if there is none."""
        with self.lock:
            if self.pending is None:
                return False
            self.steps.append(self.pending)
            self.pending = None
            self._changed()
            return True

    def reject(self) -> None:
        """Discard the pending selection."""
        with self.lock:
            self.pending = None

    def undo(self) -> bool:
        """Drop the last accepted selection; False if there is none."""
        with self.lock:
            if not self.steps:
                return False
            self.steps.pop()
            self._changed()
            return True

    def clear(self) -> None:
        """Drop every selection, accepted or pending."""
        with self.lock:
            self.steps.clear()
            self.pending = None
            self._changed()

    def _make_labels(self) -> Labels:
        records = [s.record for s in self.steps]
        names = [f"selection {k} ({r['kind']})" for k, r in enumerate(records, start=1)]
        return labels_from_masks(self.part, records, [s.faces for s in self.steps], names)

    def _changed(self) -> None:
        self._labels = self._make_labels()
        self._masked.clear()

    @property
    def labels(self) -> Labels:
        """The label made by the accepted selections."""
        return self._labels

    # ---- figures -----------------------------------------------------------------------

    def components(self) -> int:
        """Connected components (by shared edges) of the private faces."""
        if not self._labels.private.any():
            return 0
        return len(private_components(self.part.mesh.face_adjacency, self._labels.private))

    def masked(self, method: str) -> MaskedPart | str:
        """The part masked by ``method`` with the current label, or why it cannot be (cached
        until the label changes)."""
        with self.lock:
            if method not in self._masked:
                try:
                    self._masked[method] = mask_part(self.part, self._labels.private, method)
                except PpgpError as err:
                    self._masked[method] = str(err)
            return self._masked[method]

    def public_area_lost(self, masked: MaskedPart) -> float:
        """Fraction of the true part's public area the masked part does not send."""
        public = surface_area(self.part.mesh.vertices, self.part.mesh.faces[~self._labels.private])
        sent = surface_area(masked.vertices, masked.faces[masked.roles == ROLE_PUBLIC])
        return max(0.0, 1.0 - sent / public)

    def figures(self) -> str:
        """Markdown of the live figures: the label, the pending selection, the masks tried."""
        with self.lock:
            labels, pending = self._labels, self.pending
            total = len(labels.private)
            lines = [f"**Label** (red): {labels.count} of {total} faces private, "
                     f"gamma = {labels.gamma:.4f}, {self.components()} connected "
                     f"component(s), {len(self.steps)} selection(s)"]
            if pending is not None:
                verb = "remove" if pending.record.get("remove") else "add"
                change = (pending.faces & labels.private if verb == "remove"
                          else pending.faces & ~labels.private)
                lines.append(f"**Selection** (blue): {int(pending.faces.sum())} faces, "
                             f"Accept would {verb} {int(change.sum())}")
            for method in METHODS:
                result = self._masked.get(method)
                if isinstance(result, MaskedPart):
                    lines.append(f"**{method}** sends {len(result.faces)} faces, loses "
                                 f"{100 * self.public_area_lost(result):.1f} % of the public "
                                 "area")
                elif result is not None:
                    lines.append(f"**{method}**: {result}")
            return "\n\n".join(lines)

    # ---- saving --------------------------------------------------------------------------

    def save(self, path: str) -> Labels:
        """Write labels.json (atomically) and return the labels written."""
        with self.lock:
            labels = self._labels
            write_json_atomic(path, labels_document(self.part, labels))
            return labels

    def command(self, part_arg: str, options: tuple[str, ...], output: str) -> str:
        """The ``ppgp label`` command that makes the same labels.json.

        options : the part options the tool was started with (``--units``, ``--max-faces``)
        Plain ``--view``/``--rect`` options when every selection added a rectangle with one
        visible-only setting and aspect, else ``--selectors`` of the saved file.
        """
        records = [s.record for s in self.steps]
        head = ["ppgp", "label", part_arg, *options]
        plain = bool(records) and all(r["kind"] == "view" and not r.get("remove")
                                      for r in records)
        if plain and len({(r["visible_only"], r["aspect"]) for r in records}) == 1:
            for r in records:
                head += ["--view", repr(r["azimuth"]), repr(r["elevation"]),
                         "--rect", *map(repr, r["rect"])]
            if records[0]["visible_only"]:
                head.append("--visible-only")
            head += ["--aspect", repr(records[0]["aspect"])]
        elif records:
            head += ["--selectors", output]
        return shlex.join(head + ["-o", output])


# ---- the page ------------------------------------------------------------------------------


def _lifted(vertices: np.ndarray, faces: np.ndarray, lift: float) -> tuple[np.ndarray, np.ndarray]:
    """Unshared copies of ``faces`` moved ``lift`` along their normals: (3k, 3), (k, 3)."""
    corners = vertices[faces]
    normal = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    length = np.linalg.norm(normal, axis=1, keepdims=True)
    normal = np.divide(normal, length, out=np.zeros_like(normal), where=length > 0)
    moved = (corners + lift * normal[:, None, :]).reshape(-1, 3)
    return moved, np.arange(len(moved)).reshape(-1, 3)


class LabelPage:
    """A :class:`LabelSession` on a viser server (see the module docstring).

    output : where Save writes; part_arg, options : for the equivalent command;
    say : prints one line for the user (the terminal the server runs in)
    """

    def __init__(self, server, session: LabelSession, output: str, part_arg: str,
                 options: tuple[str, ...], say) -> None:
        self.server, self.session, self.output = server, session, output
        self.part_arg, self.options, self.say = part_arg, options, say
        part = session.part
        self.vertices = part.to_file_frame(part.mesh.vertices)
        self.faces = np.asarray(part.mesh.faces, dtype=np.int64)
        self.lift = OVERLAY_OFFSET * session.radius
        self.shown_vertices, self.shown_faces, self.shown_source = display_mesh(
            self.vertices, self.faces)
        scene = server.scene
        scene.set_up_direction("+z")
        scene.configure_default_lights(cast_shadow=False)  # shadows cost much, show little
        scene.configure_environment_map(None)  # software WebGL draws a frame a second with it
        scene.add_light_hemisphere("/fill", ground_color=(110, 110, 110), intensity=1.5,
                                   position=(0.0, 0.0, 1.0))  # light on every side, +z sky
        self.part_node = scene.add_mesh_simple(
            "/part", self.shown_vertices, self.shown_faces, color=_rgb255(PUBLIC_RGB),
            side="double", cast_shadow=False, receive_shadow=False)
        self.drawn: dict[str, tuple] = {}  # scene mesh name -> (what it shows, its handle)
        self._gui(part, len(self.shown_faces))
        self.started: set[int] = set()  # clients whose camera went to START_VIEW
        start = view_camera(part, *START_VIEW)
        server.initial_camera.position = tuple(start.position)
        server.initial_camera.look_at = tuple(start.look_at)
        server.on_client_connect(self._connect)
        scene.on_rect_select(modifier="shift")(self._rect)
        self._refresh()

    def _gui(self, part: Part, shown: int) -> None:
        gui = self.server.gui
        decimated = f", drawn with {shown}" if shown < len(self.faces) else ""
        gui.add_markdown(f"**{part.name}**: {len(self.faces)} faces{decimated}; file frame, "
                         f"{part.units}. Drag to turn, **shift-drag a box** to select.")
        self.camera_text = gui.add_markdown("View: connecting")
        with gui.add_folder("View"):
            self.azimuth = gui.add_number("Azimuth", START_VIEW[0], step=0.1)
            self.elevation = gui.add_number("Elevation", START_VIEW[1], min=-90.0, max=90.0,
                                            step=0.1)
            gui.add_button_group("View", ("Set", "Reset")).on_click(self._view_buttons)
        with gui.add_folder("Select"):
            self.visible_only = gui.add_checkbox("Visible only", False)
            self.mode = gui.add_dropdown("Shift-drag", ("adds", "removes"), initial_value="adds")
            gui.add_button_group("Selection", ("Accept", "Reject")).on_click(self._act)
            gui.add_button_group("Label", ("Undo", "Clear")).on_click(self._act)
            if part.features:
                self.feature = gui.add_dropdown("Feature", tuple(sorted(part.features)))
                gui.add_button("Select feature").on_click(self._feature)
        with gui.add_folder("Figures"):
            self.figures = gui.add_markdown("")
            self.show = gui.add_dropdown("Show", (TRUE_PART, *METHODS), initial_value=TRUE_PART)
            self.show.on_update(lambda _: self._refresh())
        gui.add_button("Save", color="green").on_click(self._save)
        self.saved = gui.add_markdown(f"Nothing saved yet (Save writes {self.output}).")
        self.saved_as: bytes | None = None  # the private flags last saved
        self.saved_text = ""

    # ---- camera ----------------------------------------------------------------------------

    def _connect(self, client) -> None:
        camera = client.camera
        camera.fov = DEFAULT_FOV_Y
        camera.near = 0.01 * self.session.radius
        camera.far = 100.0 * self.session.radius
        camera.on_update(self._camera_moved)

    def _view_buttons(self, event) -> None:
        if event.client is None:
            return
        azimuth, elevation = ((self.azimuth.value, self.elevation.value)
                              if event.target.value == "Set" else START_VIEW)
        camera = event.client.camera
        target = view_camera(self.session.part, float(azimuth),
                             float(np.clip(elevation, -90.0, 90.0)), DEFAULT_FOV_Y,
                             camera.aspect)
        with event.client.atomic():
            camera.up_direction = tuple(target.up)
            camera.position = tuple(target.position)
            camera.look_at = tuple(target.look_at)

    def _camera_moved(self, camera) -> None:
        """Keep the camera on the orbit of :func:`labels.view_camera` for its aspect (zoom
        locked, a pan undone) and show its azimuth and elevation."""
        offset = camera.position - camera.look_at
        azimuth = math.degrees(math.atan2(offset[1], offset[0]))
        elevation = math.degrees(math.atan2(offset[2], math.hypot(offset[0], offset[1])))
        if camera.client.client_id not in self.started:  # to START_VIEW before anything else
            if max(abs(azimuth - START_VIEW[0]), abs(elevation - START_VIEW[1])) < 1e-6:
                self.started.add(camera.client.client_id)
            else:
                azimuth, elevation = START_VIEW
        target = view_camera(self.session.part, azimuth, elevation, DEFAULT_FOV_Y, camera.aspect)
        distance = float(np.linalg.norm(target.position - target.look_at))
        if not math.isclose(camera.min_orbit_distance, distance, rel_tol=1e-12):
            if distance >= camera.min_orbit_distance:  # each limit stays within the other
                camera.max_orbit_distance = distance
                camera.min_orbit_distance = distance
            else:
                camera.min_orbit_distance = distance
                camera.max_orbit_distance = distance
        if np.linalg.norm(camera.position - target.position) > 1e-9 * self.session.radius \
                or np.linalg.norm(camera.look_at - target.look_at) > 1e-9 * self.session.radius:
            with camera.client.atomic():
                camera.position = tuple(target.position)
                camera.look_at = tuple(target.look_at)
            return
        self.camera_text.content = (f"View: azimuth {azimuth:.3f}, elevation {elevation:.3f}, "
                                    f"aspect {camera.aspect:.4f}")

    # ---- selections ------------------------------------------------------------------------

    def _notify(self, client, title: str, body: str) -> None:
        if client is not None:
            client.add_notification(title, body, auto_close_seconds=6.0, color="red")

    def _rect(self, event) -> None:
        camera = event.client.camera
        seen = Camera(camera.position, camera.look_at, camera.up_direction, camera.fov,
                      camera.aspect)
        rect = [*event.screen_min, *event.screen_max]
        try:
            record = self.session.view_record(seen, rect, self.visible_only.value,
                                              self.mode.value == "removes")
            self.session.propose(record)
        except PpgpError as err:
            self._notify(event.client, "Not selected", str(err))
            return
        self._refresh()

    def _feature(self, event) -> None:
        self.session.propose_feature(self.feature.value, self.mode.value == "removes")
        self._refresh()

    def _act(self, event) -> None:
        """Accept, Reject, Undo or Clear (the button groups)."""
        session = self.session
        action, failed = {"Accept": (session.accept, "nothing to accept: shift-drag a box "
                                                     "first"),
                          "Reject": (session.reject, None),
                          "Undo": (session.undo, "nothing to undo"),
                          "Clear": (session.clear, None)}[event.target.value]
        if action() is False:
            self._notify(event.client, "Nothing done", failed)
        self._refresh()

    def _save(self, event) -> None:
        labels = self.session.save(self.output)
        command = self.session.command(self.part_arg, self.options, self.output)
        self.say(f"saved {labels.count} of {len(labels.private)} faces private, gamma = "
                 f"{labels.gamma:.4f} -> {self.output}")
        self.say(f"the same from the command line: {command}")
        self.saved_as = labels.private.tobytes()
        self.saved_text = (f"Saved {labels.count} private faces, gamma = {labels.gamma:.4f} "
                           f"-> `{self.output}`")
        self._refresh()

    # ---- drawing ---------------------------------------------------------------------------

    def _mesh(self, name: str, key, build) -> None:
        """Show scene mesh ``name`` made by ``build()`` -> (vertices, faces, rgb) or None (no
        mesh); ``key`` says what it shows: the same key as last time sends nothing."""
        if name in self.drawn and (self.drawn[name][0] is key or np.array_equal(
                self.drawn[name][0], key)):
            return
        old = self.drawn.pop(name, (None, None))[1]
        if old is not None:
            old.remove()
        made = build()
        handle = None if made is None else self.server.scene.add_mesh_simple(
            f"/{name}", made[0], made[1], color=_rgb255(made[2]), side="double",
            cast_shadow=False, receive_shadow=False)
        self.drawn[name] = (key, handle)

    def _overlay(self, name: str, faces: np.ndarray | None, rgb, lift: float) -> None:
        """Draw (F,) bool ``faces`` of the part lifted off it (none: remove the overlay). On a
        decimated drawing, the drawn faces that stand for them, when there are any."""
        def build():
            if faces is None or not faces.any():
                return None
            if len(self.shown_source) < len(self.faces):
                stand_in = faces[self.shown_source]
                if stand_in.any():
                    return (*_lifted(self.shown_vertices, self.shown_faces[stand_in], lift), rgb)
            return (*_lifted(self.vertices, self.faces[faces], lift), rgb)

        self._mesh(name, None if faces is None else faces.copy(), build)

    def _masked_mesh(self, method: str | None) -> str | None:
        """Show the part as ``method`` masks it (None: not); the reason it cannot be, if so."""
        result = None if method is None else self.session.masked(method)
        masked = result if isinstance(result, MaskedPart) else None
        public = None if masked is None else masked.roles == ROLE_PUBLIC
        vertices = None if masked is None else self.session.part.to_file_frame(masked.vertices)
        for name, role, rgb in (("masked_public", True, PUBLIC_RGB),
                                ("masked_mask", False, MASK_RGB)):
            def build(role=role, rgb=rgb):
                if masked is None or not np.any(public == role):
                    return None
                return vertices, masked.faces[public == role], rgb

            self._mesh(name, masked, build)
        return result if isinstance(result, str) else None

    def _refresh(self) -> None:
        """Redraw what changed and the figures, after any change."""
        session = self.session
        with session.lock:
            method = None if self.show.value == TRUE_PART else self.show.value
            pending = session.pending
            shown = method is None
            self._overlay("label", session.labels.private if shown else None, PRIVATE_RGB,
                          self.lift)
            self._overlay("selection", pending.faces if shown and pending else None,
                          SELECTION_RGB, 2.0 * self.lift)
            problem = self._masked_mesh(method)
            self.part_node.visible = shown or problem is not None
            self.figures.content = session.figures()
            if self.saved_as is not None:
                changed = session.labels.private.tobytes() != self.saved_as
                self.saved.content = self.saved_text + (" (the label has changed since)"
                                                        if changed else "")


@contextlib.contextmanager
def _quiet():
    """Keep viser's own banner and messages off the terminal (we print the URL)."""
    with contextlib.redirect_stdout(io.StringIO()):
        yield


def serve(session: LabelSession, output: str, part_arg: str, options: tuple[str, ...],
          host: str, port: int | None, say, stop: threading.Event) -> None:
    """Serve the labelling page on ``host``:``port`` until ``stop`` is set.

    port None: 8080 or the next free port; a given port that is taken is a PpgpError.
    Prints the page's URL with ``say``.
    """
    try:
        import viser
    except ImportError:
        raise PpgpError("--gui needs viser: pip install 'ppgp[gui]'") from None
    listen_check(host, 0 if port is None else port)
    with _quiet():
        server = viser.ViserServer(host=host, port=8080 if port is None else port,
                                   verbose=False)
    try:
        if port is not None and server.get_port() != port:
            raise PpgpError(f"port {port} on {host} is in use: give another --port")
        server.gui.configure_theme(show_share_button=False)  # no tunnel to the internet
        LabelPage(server, session, output, part_arg, options, say)
        shown = f"[{host}]" if ":" in host else host
        say(f"labelling {session.part.name} at http://{shown}:{server.get_port()} "
            "(Ctrl-C stops; only Save writes a file)")
        stop.wait()
    finally:
        with _quiet():
            server.stop()
