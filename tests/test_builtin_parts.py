"""Built-in parts: closed solids of the right size, features right by construction, exports."""

from __future__ import annotations

import inspect

import numpy as np
import pytest
import trimesh

from planner.errors import PpgpError
from planner.owner.builtin import (
    BUILTIN_NAMES, DEFAULT_PART, build_part, fixtures, fluid, housings, plates, rotary,
)
from planner.owner.builtin.csg import Csg
from planner.owner.builtin.shapes import OVERSHOOT, SECTIONS, box, cylinder
from tests.helpers import assert_user_error, run_cli

BUILDERS = {
    "bearing_housing": housings.bearing_housing,
    "connector": housings.connector,
    "flange": plates.flange,
    "hydraulic_block": fluid.hydraulic_block,
    "locating_block": fixtures.locating_block,
    "pipe_tee": fluid.pipe_tee,
    "shaft": rotary.shaft,
    "slotted_bracket": plates.slotted_bracket,
    "spur_gear": rotary.spur_gear,
    "v_pulley": rotary.v_pulley,
    "valve_body": fluid.valve_body,
}
COS = np.cos(np.pi / SECTIONS)  # an inscribed polygon's faces lie in [r * COS, r] of the axis
TOL = 1e-7  # metres
PERIMETER = 2 * SECTIONS * np.sin(np.pi / SECTIONS)  # polygon perimeter per unit radius


# ---------------------------------------------------------------- geometry of the tools


def band(radial, radius):
    """Mask: distances that lie on an inscribed polygon wall of ``radius``."""
    return (radial > radius * COS - TOL) & (radial < radius + TOL)


def on_cylinder(points, radius, start, end):
    """Mask: (n, 3) points on the wall or an end disc of the polygon cylinder start-end."""
    start, end = np.asarray(start, float), np.asarray(end, float)
    length = np.linalg.norm(end - start)
    axis = (end - start) / length
    t = (points - start) @ axis
    radial = np.linalg.norm(points - start - t[:, None] * axis, axis=1)
    wall = band(radial, radius) & (t > -TOL) & (t < length + TOL)
    disc = (radial < radius + TOL) & ((np.abs(t) < TOL) | (np.abs(t - length) < TOL))
    return wall | disc


def on_box(points, lower, upper):
    """Mask: (n, 3) points inside the box lower-upper and on one of its six planes."""
    lower, upper = np.asarray(lower, float), np.asarray(upper, float)
    inside = np.all((points > lower - TOL) & (points < upper + TOL), axis=1)
    plane = np.any((np.abs(points - lower) < TOL) | (np.abs(points - upper) < TOL), axis=1)
    return inside & plane


def on_keyed_bore(points, radius, key_width, key_depth):
    """Mask: points on a keyed bore about z (key towards +y), as shapes.keyed_bore cuts it."""
    radial = np.hypot(points[:, 0], points[:, 1])
    key_wall = np.abs(np.abs(points[:, 0]) - key_width / 2) < TOL
    key_floor = np.abs(points[:, 1] - (radius + key_depth)) < TOL
    in_key = (np.abs(points[:, 0]) < key_width / 2 + TOL) & (points[:, 1] > -TOL) & (
        points[:, 1] < radius + key_depth + TOL)
    return band(radial, radius) | (in_key & (key_wall | key_floor))


def centres(part, feature):
    """(k, 3) centroids of a feature's faces."""
    return part.mesh.triangles_center[part.features[feature]]


def area(part, feature):
    return part.mesh.area_faces[part.features[feature]].sum()


def any_of(masks):
    return np.logical_or.reduce(masks)


# ---------------------------------------------------------------- per-family checks


def check_flange(part, p):
    angles = 2 * np.pi * np.arange(p["holes"]) / p["holes"]
    xy = p["pitch_radius"] * np.column_stack([np.cos(angles), np.sin(angles)])
    pts = centres(part, "bolt_circle")
    assert any_of([on_cylinder(pts, p["hole_radius"], (x, y, 0), (x, y, p["thickness"]))
                   for x, y in xy]).all()
    # every hole's whole wall, and nothing else: the polygon walls' exact area
    wall = p["holes"] * PERIMETER * p["hole_radius"] * p["thickness"]
    assert area(part, "bolt_circle") == pytest.approx(wall, rel=1e-9)
    top = p["thickness"] + p["hub_height"]
    assert on_cylinder(centres(part, "centre_bore"), p["bore_radius"], (0, 0, 0), (0, 0, top)).all()
    assert area(part, "centre_bore") == pytest.approx(PERIMETER * p["bore_radius"] * top, rel=1e-9)


def check_slotted_bracket(part, p):
    pts = centres(part, "slots")
    r, t = p["slot_width"] / 2, p["thickness"]
    x0, x1 = p["slot_centre"] - p["slot_length"] / 2, p["slot_centre"] + p["slot_length"] / 2
    along = np.clip(pts[:, 0], x0, x1)  # nearest point of each slot's centre segment (x)
    dist = np.minimum(*(np.hypot(pts[:, 0] - along, pts[:, 1] - y)
                        for y in (-p["slot_offset"], p["slot_offset"])))
    assert (band(dist, r) & (pts[:, 2] > -TOL) & (pts[:, 2] < t + TOL)).all()
    # both slots got faces
    assert (pts[:, 1] > 0).any() and (pts[:, 1] < 0).any()
    holes = [on_cylinder(centres(part, "mount_holes"), p["hole_radius"], (0, y, p["hole_height"]),
                         (t, y, p["hole_height"])) for y in (-p["slot_offset"], p["slot_offset"])]
    assert any_of(holes).all()


def check_spur_gear(part, p):
    assert on_keyed_bore(centres(part, "keyed_bore"), p["bore_radius"], p["key_width"],
                         p["key_depth"]).all()
    tip = p["module"] * (p["teeth"] + 2) / 2
    assert np.hypot(*part.mesh.vertices[:, :2].T).max() == pytest.approx(tip, rel=1e-9)


def check_v_pulley(part, p):
    pts = centres(part, "belt_groove")
    r, z = np.hypot(pts[:, 0], pts[:, 1]), np.abs(pts[:, 2])
    slope = np.tan(p["groove_angle"] / 2)
    floor = p["outer_radius"] - p["groove_depth"]
    half_floor = p["groove_top_width"] / 2 - p["groove_depth"] * slope
    on_floor = band(r, floor) & (z < half_floor + TOL)
    on_flank = band(r, floor + (z - half_floor) / slope) & (z > half_floor - TOL)
    assert (on_floor | on_flank).all()
    assert on_floor.any() and on_flank.any()
    assert on_keyed_bore(centres(part, "keyed_bore"), p["bore_radius"], p["key_width"],
                         p["key_depth"]).all()


def check_shaft(part, p):
    thick = int(np.argmax(p["radii"]))
    steps = np.concatenate([[0.0], np.cumsum(p["lengths"])])
    r, mid = p["radii"][thick], (steps[thick] + steps[thick + 1]) / 2
    lower = (-p["keyway_width"] / 2, r - p["keyway_depth"], mid - p["keyway_length"] / 2)
    upper = (p["keyway_width"] / 2, r, mid + p["keyway_length"] / 2)
    assert on_box(centres(part, "keyway"), lower, upper).all()
    pts = centres(part, "circlip_groove")
    z0 = steps[-1] - p["groove_from_end"] - p["groove_width"] / 2
    z1 = z0 + p["groove_width"]
    radial = np.hypot(pts[:, 0], pts[:, 1])
    wall = band(radial, p["groove_radius"]) & (pts[:, 2] > z0 - TOL) & (pts[:, 2] < z1 + TOL)
    side = ((np.abs(pts[:, 2] - z0) < TOL) | (np.abs(pts[:, 2] - z1) < TOL)) & (
        radial > p["groove_radius"] * COS - TOL) & (radial < p["radii"][-1] + TOL)
    assert (wall | side).all()


def check_bearing_housing(part, p):
    front, h = -p["depth"] / 2, p["axis_height"]
    seat = on_cylinder(centres(part, "bearing_seat"), p["seat_radius"], (0, front, h),
                       (0, front + p["seat_depth"], h))
    assert seat.all()
    pts = centres(part, "mount_holes")
    x = p["bolt_spacing"] / 2
    assert any_of([on_cylinder(pts, p["bolt_radius"], (s, 0, 0), (s, 0, p["base_height"]))
                   for s in (-x, x)]).all()
    wall = 2 * PERIMETER * p["bolt_radius"] * p["base_height"]
    assert area(part, "mount_holes") == pytest.approx(wall, rel=1e-9)


def check_connector(part, p):
    y, x = np.mgrid[0:p["rows"], 0:p["columns"]]
    xs = (x.ravel() - (p["columns"] - 1) / 2) * p["pin_pitch"]
    ys = (y.ravel() - (p["rows"] - 1) / 2) * p["pin_pitch"]
    floor, top = p["height"] - p["pin_depth"], p["height"]
    pts = centres(part, "pin_cavity")
    assert any_of([on_cylinder(pts, p["pin_radius"], (a, b, floor), (a, b, top))
                   for a, b in zip(xs, ys)]).all()
    polygon = SECTIONS / 2 * p["pin_radius"] ** 2 * np.sin(2 * np.pi / SECTIONS)
    one = PERIMETER * p["pin_radius"] * p["pin_depth"] + polygon
    assert area(part, "pin_cavity") == pytest.approx(len(xs) * one, rel=1e-9)
    d, lh = p["depth"] / 2, p["latch_height"]
    lower = (-p["latch_width"] / 2, d - p["latch_depth"], (p["height"] - lh) / 2)
    upper = (p["latch_width"] / 2, d, (p["height"] + lh) / 2)
    assert on_box(centres(part, "latch_window"), lower, upper).all()


def check_pipe_tee(part, p):
    pts = centres(part, "branch")
    top = p["branch_length"]
    outer = on_cylinder(pts, p["branch_outer_radius"], (0, 0, 0), (0, 0, top))
    bore = on_cylinder(pts, p["branch_inner_radius"], (0, 0, 0), (0, 0, top))
    assert (outer | bore).all()
    assert outer.any() and bore.any()


def check_valve_body(part, p):
    half = p["length"] / 2
    assert on_cylinder(centres(part, "flow_port"), p["port_radius"], (-half, 0, 0),
                       (half, 0, 0)).all()
    top = p["height"] / 2 + p["bonnet_height"]
    assert on_cylinder(centres(part, "stem_port"), p["stem_radius"], (0, 0, 0), (0, 0, top)).all()


def check_hydraulic_block(part, p):
    floor, top, z = p["height"] - p["port_depth"], p["height"], p["gallery_height"]
    s = p["port_spacing"] / 2
    end = s + p["port_radius"] + p["gallery_radius"]
    tools = [
        (p["port_radius"], (-s, 0, floor), (-s, 0, top)),
        (p["port_radius"], (s, 0, floor), (s, 0, top)),
        (p["gallery_radius"], (-p["length"] / 2, 0, z), (end, 0, z)),
        (p["side_port_radius"], (0, p["width"] / 2, z), (0, -p["gallery_radius"] / 2, z)),
    ]
    pts = centres(part, "galleries")
    masks = [on_cylinder(pts, *tool) for tool in tools]
    assert any_of(masks).all()
    assert all(mask.any() for mask in masks)  # every drilled passage left faces
    cx, cy = p["length"] / 2 - p["bolt_inset"], p["width"] / 2 - p["bolt_inset"]
    holes = [on_cylinder(centres(part, "mount_holes"), p["bolt_radius"], (a, b, 0), (a, b, top))
             for a in (-cx, cx) for b in (-cy, cy)]
    assert any_of(holes).all()


def check_locating_block(part, p):
    top = p["height"] + p["pad_height"]
    pts = centres(part, "locating_pin")
    pad = on_box(pts, (p["pad_start"], -p["pad_width"] / 2, p["height"]),
                 (p["pad_end"], p["pad_width"] / 2, top))
    side = p["pin_side"] / 2
    pin = on_box(pts, (p["pin_x"] - side, -side, top), (p["pin_x"] + side, side, p["pin_height"]))
    assert (pad | pin).all() and pad.any() and pin.any()
    # the secret is exactly what stands proud of the block's top face
    proud = np.flatnonzero(part.mesh.triangles_center[:, 2] > p["height"] + TOL)
    assert np.array_equal(proud, part.features["locating_pin"])
    holes = [on_cylinder(centres(part, "mount_holes"), p["hole_radius"], (p["hole_x"], y, 0),
                         (p["hole_x"], y, p["height"])) for y in (-p["width"] / 4, p["width"] / 4)]
    assert any_of(holes).all() and all(hole.any() for hole in holes)
    wall = 2 * PERIMETER * p["hole_radius"] * p["height"]
    assert area(part, "mount_holes") == pytest.approx(wall, rel=1e-9)


CHECKS = {
    "bearing_housing": check_bearing_housing,
    "connector": check_connector,
    "flange": check_flange,
    "hydraulic_block": check_hydraulic_block,
    "locating_block": check_locating_block,
    "pipe_tee": check_pipe_tee,
    "shaft": check_shaft,
    "slotted_bracket": check_slotted_bracket,
    "spur_gear": check_spur_gear,
    "v_pulley": check_v_pulley,
    "valve_body": check_valve_body,
}
VARIANTS = [  # non-default dimensions, to show the checks follow the parameters
    ("flange", {"holes": 8, "pitch_radius": 0.042, "hole_radius": 0.004}),
    ("spur_gear", {"teeth": 31, "module": 0.002}),
    ("connector", {"rows": 1, "columns": 3, "pin_radius": 0.002}),
    ("locating_block", {"pin_x": 0.03, "pin_height": 0.06, "pin_side": 0.008}),
    ("shaft", {"radii": (0.006, 0.012, 0.009, 0.007), "lengths": (0.02, 0.05, 0.03, 0.02)}),
]


def parameters(name, overrides=None):
    """The builder's default dimensions, updated with ``overrides``."""
    signature = inspect.signature(BUILDERS[name])
    return {k: v.default for k, v in signature.parameters.items()} | (overrides or {})


# ---------------------------------------------------------------- tests


def test_registry():
    assert BUILTIN_NAMES == tuple(sorted(BUILDERS)) and len(BUILTIN_NAMES) >= 8
    assert DEFAULT_PART in BUILTIN_NAMES
    assert set(CHECKS) == set(BUILTIN_NAMES)


@pytest.mark.parametrize("name", BUILTIN_NAMES)
def test_part_is_one_closed_solid_of_workpiece_size(name):
    part = build_part(name)
    mesh = part.mesh
    assert part.name == name and part.description and "\n" not in part.description
    assert mesh.vertices.dtype == np.float64 and mesh.faces.dtype == np.int64
    assert mesh.is_watertight and mesh.is_winding_consistent
    assert mesh.body_count == 1
    assert mesh.nondegenerate_faces().all()
    assert len(mesh.unique_faces()) == len(mesh.faces)
    assert mesh.volume > 0
    assert 0.03 <= mesh.extents.max() <= 0.15


@pytest.mark.parametrize("name", BUILTIN_NAMES)
def test_features_are_disjoint_sorted_strict_subsets(name):
    part = build_part(name)
    n_faces = len(part.mesh.faces)
    assert part.features and part.default_feature in part.features
    seen = np.zeros(n_faces, dtype=int)
    for faces in part.features.values():
        assert faces.dtype == np.int64 and not faces.flags.writeable
        assert 0 < len(faces) < n_faces
        assert np.all(np.diff(faces) > 0) and 0 <= faces[0] and faces[-1] < n_faces
        seen[faces] += 1
    assert seen.max() == 1  # each face came from exactly one source solid
    assert (seen == 0).any()  # and the body kept faces of its own


@pytest.mark.parametrize("name", BUILTIN_NAMES)
def test_features_lie_on_their_tools(name):
    CHECKS[name](build_part(name), parameters(name))


@pytest.mark.parametrize("name,overrides", VARIANTS, ids=[v[0] for v in VARIANTS])
def test_features_follow_the_parameters(name, overrides):
    part = BUILDERS[name](**overrides)
    assert part.mesh.is_watertight and part.mesh.volume > 0
    CHECKS[name](part, parameters(name, overrides))


def test_impossible_parameters_are_user_errors():
    with pytest.raises(PpgpError, match="bolt holes"):
        plates.flange(pitch_radius=0.049)
    with pytest.raises(PpgpError, match="pin must stand on the pad"):
        fixtures.locating_block(pin_x=0.058)
    with pytest.raises(PpgpError, match="point"):
        rotary.spur_gear(teeth=20, pressure_angle=np.radians(40.0))


@pytest.mark.parametrize("name", BUILTIN_NAMES)
def test_builds_are_deterministic(name):
    first, second, cached = BUILDERS[name](), BUILDERS[name](), build_part(name)
    for other in (second, cached):
        assert np.array_equal(first.mesh.vertices, other.mesh.vertices)
        assert np.array_equal(first.mesh.faces, other.mesh.faces)
        assert first.features.keys() == other.features.keys()
        for key in first.features:
            assert np.array_equal(first.features[key], other.features[key])


def test_build_part_results_cannot_change_later_calls():
    part = build_part(DEFAULT_PART)
    part.mesh.apply_translation([1.0, 0.0, 0.0])
    part.features.clear()
    with pytest.raises(ValueError):
        build_part(DEFAULT_PART).features[build_part(DEFAULT_PART).default_feature][0] = 0
    again = build_part(DEFAULT_PART)
    assert abs(again.mesh.bounds.mean(axis=0)[0]) < 1e-9 and again.features


def test_unknown_name_is_a_one_line_user_error():
    with pytest.raises(PpgpError) as info:
        build_part("sprocket")
    message = str(info.value)
    assert "\n" not in message and "sprocket" in message
    assert all(name in message for name in BUILTIN_NAMES)


def test_provenance_survives_transformed_and_nested_booleans():
    """An oblique hole through a box, then a boss on top and a pocket cut through that boss."""
    csg = Csg()
    axis = np.array([0.3, -0.4, 1.0]) / np.linalg.norm([0.3, -0.4, 1.0])
    start, end = -0.03 * axis, 0.03 * axis
    plate = csg.solid(box((-0.02, -0.02, -0.005), (0.02, 0.02, 0.005))) - csg.solid(
        cylinder(0.003, start, end), "hole")
    boss = csg.solid(cylinder(0.008, (0.012, 0.012, 0.0), (0.012, 0.012, 0.012)), "boss")
    pocket = csg.solid(box((0.009, 0.009, 0.006), (0.015, 0.015, 0.012 + OVERSHOOT)), "pocket")
    part = csg.part((plate + boss) - pocket, "test", "test part", "hole")
    assert set(part.features) == {"boss", "hole", "pocket"}
    assert on_cylinder(centres(part, "hole"), 0.003, start, end).all()
    boss_axis = ((0.012, 0.012, 0.0), (0.012, 0.012, 0.012))
    assert on_cylinder(centres(part, "boss"), 0.008, *boss_axis).all()
    assert on_box(centres(part, "pocket"), (0.009, 0.009, 0.006), (0.015, 0.015, 0.012)).all()


# ---------------------------------------------------------------- CLI and export


def test_parts_lists_every_part():
    result = run_cli("parts")
    assert result.exit_code == 0, result.stderr
    lines = result.stdout.splitlines()
    for name in BUILTIN_NAMES:
        row = next(line for line in lines if line.split()[0] == name)
        part = build_part(name)
        assert str(len(part.mesh.faces)) in row.split()
        assert all(f"{k} ({len(v)})" in row for k, v in part.features.items())
    assert f"default part: {DEFAULT_PART}" in lines


@pytest.mark.parametrize("args", [("parts", "--help"), ("parts", "export", "--help")])
def test_help(args):
    result = run_cli(*args)
    assert result.exit_code == 0 and "Usage:" in result.stdout


@pytest.mark.parametrize("name", BUILTIN_NAMES)
def test_stl_export_in_mm_round_trips(name, tmp_path):
    out = tmp_path / f"{name}.stl"
    result = run_cli("parts", "export", name, "-o", out)
    assert result.exit_code == 0, result.stderr
    assert [p.name for p in tmp_path.iterdir()] == [out.name]  # no temp file left
    part = build_part(name)
    soup = trimesh.load(out, process=False)
    assert np.allclose(soup.triangles, part.mesh.triangles * 1000.0, rtol=0, atol=1e-4)
    closed = trimesh.load(out)
    assert closed.is_watertight
    assert closed.volume == pytest.approx(part.mesh.volume * 1e9, rel=1e-5)


@pytest.mark.parametrize("suffix,units,scale", [
    ("obj", "m", 1.0), ("ply", "cm", 100.0), ("off", "in", 1 / 0.0254), ("glb", "mm", 1000.0),
])
def test_other_formats_and_units(tmp_path, suffix, units, scale):
    out = tmp_path / f"part.{suffix}"
    result = run_cli("parts", "export", DEFAULT_PART, "-o", out, "--units", units)
    assert result.exit_code == 0, result.stderr
    mesh = build_part(DEFAULT_PART).mesh
    loaded = trimesh.load(out, force="mesh")
    assert len(loaded.faces) == len(mesh.faces)
    assert np.allclose(loaded.bounds, mesh.bounds * scale, rtol=1e-6, atol=1e-9 * scale)
    assert loaded.volume == pytest.approx(mesh.volume * scale**3, rel=1e-5)


def test_export_errors_are_one_line(tmp_path):
    assert_user_error(run_cli("parts", "export", "sprocket", "-o", tmp_path / "a.stl"),
                      "unknown built-in part", "flange")
    assert_user_error(run_cli("parts", "export", "flange", "-o", tmp_path / "a.step"), ".stl")
    assert not any(tmp_path.iterdir())
