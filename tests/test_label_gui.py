"""The browser labelling tool, ``ppgp label PART --gui`` (planner.owner.label_gui).

The browser test drives the real page in headless Chromium (Debian's package, through
Playwright with the system browser): it sets a known camera, drags a box over the flange's bolt
circle, accepts, saves, and checks the file against the command line's --view/--rect labels,
then a second box and an undo; a screenshot taken after the selection must show blue where the
selected triangles are. Without Chromium the test is skipped; PPGP_REQUIRE_BROWSER=1 (set by
.ci/run) makes that an error. PPGP_LABEL_GUI_SCREENSHOT=PATH also writes the page as a PNG
there (docs/img/label_gui.png is made that way).

The other tests need no browser: the session's selections against the selectors' own rules,
removal, the decimated display mesh, the server listening on loopback only, and user mistakes.
"""

from __future__ import annotations

import errno
import json
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest
import trimesh

from planner.errors import PpgpError
from planner.owner.camera import DEFAULT_FOV_Y
from planner.owner.label_gui import (
    DISPLAY_FACES,
    LabelSession,
    display_mesh,
    listen_check,
)
from planner.owner.labels import (
    file_centroids,
    labels_document,
    make_labels,
    normalize_selector,
    select_view,
    view_camera,
    visible_faces,
)
from planner.owner.masking import MaskedPart
from planner.owner.part import load_part
from planner.package import METHODS
from tests.conftest import BROWSER
from tests.helpers import assert_user_error, run_cli

WIDTH, HEIGHT = 1280, 760
"""The browser's viewport (the page's canvas fills it)."""
PANEL_LEFT = WIDTH - 360
"""viser's control panel covers the canvas right of this pixel column."""
AZIMUTH, ELEVATION = 30.0, 60.0
STARTUP = 60.0
"""Seconds allowed for the server to print its URL (a busy 2-core machine)."""


@pytest.fixture(scope="module")
def flange():
    return load_part("builtin:flange")


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


class _Server:
    """``ppgp label ARGS --gui`` in a subprocess; ``url`` once it serves, ``lines`` of stderr."""

    def __init__(self, *args: str, cwd: Path) -> None:
        self.process = subprocess.Popen(
            [sys.executable, "-m", "ppgp", "label", *args, "--gui"], cwd=cwd,
            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        self.lines: list[str] = []
        self.ready = threading.Event()
        self.url = None
        threading.Thread(target=self._read, daemon=True).start()
        if not self.ready.wait(STARTUP) or self.url is None:
            self.stop()
            raise AssertionError(f"the server printed no URL: {self.lines}")

    def _read(self) -> None:
        for line in self.process.stderr:
            self.lines.append(line.rstrip("\n"))
            found = re.search(r"http://\S+", line)
            if found and self.url is None:
                self.url = found.group(0)
                self.ready.set()
        self.ready.set()

    def stop(self) -> int:
        """SIGTERM, as closing the terminal would; returns the exit status."""
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGTERM)
        return self.process.wait(timeout=30)


# ---- without a browser --------------------------------------------------------------------


def test_session_selections_are_the_view_selectors_and_remove_takes_faces_out(flange, tmp_path):
    session = LabelSession(flange)
    camera = view_camera(flange, AZIMUTH, ELEVATION, DEFAULT_FOV_Y, 1.5)
    first = session.view_record(camera, [0.2, 0.2, 0.6, 0.7], False, False)
    assert first == normalize_selector({"kind": "view", "azimuth": AZIMUTH,
                                        "elevation": ELEVATION, "rect": [0.2, 0.2, 0.6, 0.7],
                                        "aspect": 1.5})
    session.propose(first)
    assert session.labels.count == 0  # pending until accepted
    assert session.accept()
    first_faces = select_view(flange, AZIMUTH, ELEVATION, [0.2, 0.2, 0.6, 0.7], aspect=1.5)
    np.testing.assert_array_equal(session.labels.private, first_faces)
    cut = session.view_record(camera, [0.3, 0.3, 0.45, 0.5], False, True)
    session.propose(cut)
    assert session.accept()
    inner = select_view(flange, AZIMUTH, ELEVATION, [0.3, 0.3, 0.45, 0.5], aspect=1.5)
    expected = first_faces & ~inner
    assert inner.any() and (session.labels.private & inner).sum() == 0
    np.testing.assert_array_equal(session.labels.private, expected)
    # the saved file is remade byte for byte by the command line from its own selectors
    saved = tmp_path / "gui.json"
    session.save(str(saved))
    command = session.command("builtin:flange", (), str(saved))
    assert "--selectors" in command
    result = run_cli("label", "builtin:flange", "--selectors", saved, "-o", tmp_path / "cli.json")
    assert result.exit_code == 0, result.stderr
    assert (tmp_path / "cli.json").read_bytes() == saved.read_bytes()
    again = LabelSession(flange, (first, cut))  # what --gui starts from with selectors given
    np.testing.assert_array_equal(again.labels.private, expected)
    assert session.undo() and session.undo() and not session.undo()
    assert session.labels.count == 0
    seen = session.propose(session.view_record(camera, [0.2, 0.2, 0.6, 0.7], True, False))
    np.testing.assert_array_equal(seen.faces, select_view(
        flange, AZIMUTH, ELEVATION, [0.2, 0.2, 0.6, 0.7], visible_only=True, aspect=1.5))
    assert 0 < seen.faces.sum() < first_faces.sum()  # the far side is hidden


def test_the_figures_count_components_and_the_public_area_each_mask_loses(flange):
    session = LabelSession(flange)
    session.propose_feature("bolt_circle", False)
    assert session.accept() and session.components() == 6  # six bolt holes
    lost = {}
    for method in METHODS:
        masked = session.masked(method)
        assert isinstance(masked, MaskedPart) and masked is session.masked(method)  # cached
        lost[method] = session.public_area_lost(masked)
    assert lost["delete"] < 1e-9 < lost["bbox"]  # delete sends every public face; a box swallows
    assert "6 connected component(s)" in session.figures()
    assert "bbox** sends" in session.figures()
    session.undo()
    assert session.components() == 0 and "bbox" not in session.figures()  # remade on change


def test_a_camera_off_the_view_orbit_is_refused(flange):
    session = LabelSession(flange)
    camera = view_camera(flange, AZIMUTH, ELEVATION, DEFAULT_FOV_Y, 1.5)
    panned = type(camera)(camera.position + [0.01, 0, 0], camera.look_at + [0.01, 0, 0],
                          camera.up, camera.fov_y, camera.aspect)
    with pytest.raises(PpgpError, match="not one 'ppgp label --view' can repeat"):
        session.view_record(panned, [0.2, 0.2, 0.6, 0.7], False, False)
    with pytest.raises(PpgpError, match="rectangle"):
        session.propose(session.view_record(camera, [0.0, 0.0, 0.01, 0.01], False, False))


def test_the_display_mesh_of_a_large_part_is_decimated_and_keeps_its_sources():
    sphere = trimesh.creation.icosphere(subdivisions=7, radius=0.05)  # 327,680 faces
    vertices, faces, source = display_mesh(sphere.vertices, sphere.faces)
    assert len(sphere.faces) > DISPLAY_FACES >= len(faces) > DISPLAY_FACES // 4
    assert len(source) == len(faces) and np.all(np.diff(source) > 0)
    # every drawn face stays on the sphere, near the face it stands for
    assert np.allclose(np.linalg.norm(vertices[np.unique(faces)], axis=1), 0.05, rtol=1e-3)
    drift = np.linalg.norm(vertices[faces].mean(axis=1) - sphere.triangles_center[source], axis=1)
    assert drift.max() < 10 * np.sqrt(sphere.area_faces.mean())
    small = trimesh.creation.box()
    assert display_mesh(small.vertices, small.faces)[1].shape == small.faces.shape


def test_a_port_in_use_is_one_line_and_exit_2(tmp_path):
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        with pytest.raises(PpgpError, match=f"port {port} on 127.0.0.1 is in use"):
            listen_check("127.0.0.1", port)
        result = run_cli("label", "builtin:flange", "--gui", "--port", port)
    assert_user_error(result, f"port {port}", "in use", "--port")
    assert_user_error(run_cli("label", "builtin:nothing", "--gui"), "nothing")
    assert_user_error(run_cli("label", "builtin:flange", "--port", "9000", "-o", "x.json"),
                      "--gui")
    assert not (tmp_path / "labels.json").exists()


def _listening(port: int) -> list[str]:
    """Local addresses (hex, as /proc/net/tcp{,6} write them) of sockets listening on port."""
    found = []
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        with open(table) as fh:
            for row in fh.readlines()[1:]:
                local, state = row.split()[1], row.split()[3]
                address, hex_port = local.split(":")
                if state == "0A" and int(hex_port, 16) == port:  # 0A: LISTEN
                    found.append(address)
    return found


def test_without_host_the_server_listens_on_loopback_only(tmp_path):
    """The true part is not served to the network: the only listening socket is bound to
    127.0.0.1, so no other address of this machine (any interface) reaches it. Checked on the
    socket table rather than by sending traffic to this machine's network address; a
    connection to another loopback address, 127.0.0.2, is refused while 127.0.0.1 answers."""
    port = _free_port()
    server = _Server("builtin:flange", "--port", str(port), cwd=tmp_path)
    try:
        assert server.url == f"http://127.0.0.1:{port}"
        assert _listening(port) == ["0100007F"]  # 127.0.0.1, little-endian hex
        with socket.create_connection(("127.0.0.1", port), timeout=10):
            pass
        with pytest.raises(OSError) as refused:
            socket.create_connection(("127.0.0.2", port), timeout=10).close()
        assert refused.value.errno == errno.ECONNREFUSED
    finally:
        assert server.stop() == 0
    assert list(tmp_path.iterdir()) == []  # stopped without Save: nothing written


# ---- in the browser ---------------------------------------------------------------------------


def _pixels(uv: np.ndarray) -> np.ndarray:
    """Viewport pixel (column, row) of normalized screen coordinates (viser: pixel x covers
    u = (x + 0.5) / width at the mouse position x)."""
    return uv * [WIDTH, HEIGHT] - 0.5


def _rect(box: tuple[int, int, int, int]) -> list[float]:
    """The --rect of a box dragged from pixel (x0, y0) to (x1, y1)."""
    x0, y0, x1, y1 = box
    return [round((x0 + 0.5) / WIDTH, 6), round((y0 + 0.5) / HEIGHT, 6),
            round((x1 + 0.5) / WIDTH, 6), round((y1 + 0.5) / HEIGHT, 6)]


def _drag(page, box) -> None:
    x0, y0, x1, y1 = box
    page.keyboard.down("Shift")
    page.mouse.move(x0, y0)
    page.mouse.down()
    page.mouse.move((x0 + x1) / 2, (y0 + y1) / 2)
    page.mouse.move(x1, y1)
    page.mouse.up()
    page.keyboard.up("Shift")


def _blue(image: np.ndarray) -> np.ndarray:
    """(H, W) bool: pixels of the selection's blue (any shade), not grey, white or red."""
    r, g, b = (image[..., k].astype(int) for k in range(3))
    return (b > r + 60) & (b > g + 40)


def _press(page, button: str, shows: str) -> None:
    """Click a button of the page, then wait until the page shows ``shows``."""
    page.get_by_role("button", name=button, exact=True).click()
    page.get_by_text(shows).wait_for()


def _save(page, output: Path, count: int) -> bytes:
    """Press Save and return the bytes it wrote to ``output`` (``count`` private faces)."""
    _press(page, "Save", f"Saved {count} private faces")
    return output.read_bytes()


def _hub_box(camera, part) -> tuple[int, int, int, int]:
    """A box over the front of the flange's hub (for the picture of the docs)."""
    front = part.to_file_frame(part.mesh.vertices)
    front = front[(np.hypot(front[:, 0], front[:, 1]) < 0.031) & (front[:, 2] > 0.021)]
    corner = _pixels(camera.project(front)[0])
    (x0, y0), (x1, y1) = corner.min(axis=0), corner.max(axis=0)
    return int(x0 + 0.55 * (x1 - x0)), int(y0 + 0.5 * (y1 - y0)), int(x1) + 6, int(y1) + 6


def _cli_labels(tmp_path: Path, name: str, boxes) -> bytes:
    args = ["label", "builtin:flange"]
    for box in boxes:
        args += ["--view", AZIMUTH, ELEVATION, "--rect", *_rect(box)]
    result = run_cli(*args, "--aspect", WIDTH / HEIGHT, "-o", tmp_path / name)
    assert result.exit_code == 0, result.stderr
    return (tmp_path / name).read_bytes()


@pytest.mark.browser
def test_label_the_bolt_circle_in_the_browser(flange, tmp_path):
    from playwright.sync_api import sync_playwright

    aspect = WIDTH / HEIGHT
    camera = view_camera(flange, AZIMUTH, ELEVATION, DEFAULT_FOV_Y, aspect)
    centroids = file_centroids(flange)
    bolts = flange.features["bolt_circle"]
    corner = _pixels(camera.project(centroids[bolts])[0])
    first = tuple(int(v) for v in (*np.floor(corner.min(axis=0) - 8),
                                   *np.ceil(corner.max(axis=0) + 8)))
    assert first[2] < PANEL_LEFT
    below = _pixels(camera.project(centroids)[0])[:, 1].max()
    second = (first[0], first[3] + 2, first[2], int(np.ceil(below)) + 4)
    label1 = select_view(flange, AZIMUTH, ELEVATION, _rect(first), aspect=aspect)
    extra = select_view(flange, AZIMUTH, ELEVATION, _rect(second), aspect=aspect)
    assert (extra & ~label1).any()  # the second box adds faces
    count, both, total = int(label1.sum()), int((label1 | extra).sum()), len(label1)

    port = _free_port()
    output = tmp_path / "labels.json"
    server = _Server("builtin:flange", "--port", str(port), "-o", output.name, cwd=tmp_path)
    try:
        with sync_playwright() as playwright:
            browser = playwright.chromium.launch(
                executable_path=BROWSER,
                args=["--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader"])
            page = browser.new_page(viewport={"width": WIDTH, "height": HEIGHT})
            page.set_default_timeout(60_000)
            page.goto(server.url)
            page.get_by_text("View: azimuth").wait_for()  # the mesh and camera are up
            canvas = page.locator("canvas").first.bounding_box()
            assert (canvas["x"], canvas["y"], canvas["width"], canvas["height"]) == (
                0, 0, WIDTH, HEIGHT)
            page.get_by_label("Azimuth").fill(str(AZIMUTH))
            page.get_by_label("Elevation").fill(str(ELEVATION))
            page.get_by_role("button", name="Set", exact=True).click(force=True)
            page.get_by_text("View: azimuth 30.000, elevation 60.000").wait_for()

            _drag(page, first)
            page.get_by_text(f"Selection (blue): {count} faces").wait_for()
            shot = page.screenshot()
            _press(page, "Accept", f"{count} of {total} faces private")
            saved_first = _save(page, output, count)

            _drag(page, second)
            page.get_by_text("Selection (blue)").wait_for()
            _press(page, "Accept", f"{both} of {total} faces private")
            saved_both = _save(page, output, both)
            _press(page, "Undo", f"{count} of {total} faces private")
            saved_undone = _save(page, output, count)

            _press(page, "Clear", f"0 of {total} faces private")
            # the first of the flange's features, bolt_circle
            _press(page, "Select feature", f"Selection (blue): {len(bolts)} faces")
            _press(page, "Accept", f"{len(bolts)} of {total} faces private")
            if os.environ.get("PPGP_LABEL_GUI_SCREENSHOT"):  # the picture of the docs
                _drag(page, _hub_box(camera, flange))
                page.get_by_text("Selection (blue)").wait_for()
                page.locator(".mantine-Notification-root button").first.click()
                page.get_by_text("Software WebGL").wait_for(state="hidden")
                page.screenshot(path=os.environ["PPGP_LABEL_GUI_SCREENSHOT"])
            browser.close()
    finally:
        status = server.stop()
    assert status == 0, server.lines

    # the saved labels are the command line's for the same camera and boxes, byte for byte
    assert saved_first == _cli_labels(tmp_path, "cli1.json", [first])
    assert saved_both == _cli_labels(tmp_path, "cli2.json", [first, second])
    assert saved_undone == saved_first
    document = json.loads(saved_first)
    assert set(bolts) <= set(document["private_faces"])  # the whole bolt circle
    assert json.loads(saved_both)["private_count"] == both
    assert any("the same from the command line: ppgp label builtin:flange --view 30.0 60.0"
               in line for line in server.lines), server.lines

    # the screenshot after the selection: not blank, and blue where the selected faces are
    from io import BytesIO

    from PIL import Image

    image = np.asarray(Image.open(BytesIO(shot)).convert("RGB"))
    assert image.shape == (HEIGHT, WIDTH, 3)
    canvas_part = image[:, :PANEL_LEFT]
    assert len(np.unique(canvas_part.reshape(-1, 3), axis=0)) > 100  # shaded, not blank
    blue = _blue(image)
    chosen = np.flatnonzero(label1)
    seen = chosen[visible_faces(flange, camera, chosen)]
    at = np.round(_pixels(camera.project(centroids[seen])[0])).astype(int)
    assert len(at) > 50 and blue[at[:, 1], at[:, 0]].mean() > 0.8
    corners = _pixels(camera.project(flange.to_file_frame(
        flange.mesh.vertices[flange.mesh.faces[chosen].reshape(-1)]))[0])
    lo, hi = np.floor(corners.min(axis=0)).astype(int) - 3, np.ceil(corners.max(axis=0)) + 3
    inside = np.zeros_like(blue)
    inside[max(lo[1], 0):int(hi[1]), max(lo[0], 0):int(hi[0])] = True
    part_side = np.zeros_like(blue)
    part_side[:, :PANEL_LEFT] = True  # off the panel, viser's toast and its axes widget
    part_side[:160, :330] = part_side[HEIGHT - 80:, :80] = False
    assert blue[part_side].sum() > 2000 and blue[part_side & ~inside].sum() == 0
    assert labels_document(flange, make_labels(flange, document["selectors"]))[
        "private_faces"].tolist() == document["private_faces"]
