"""The gripper package: presets, validation, box geometry, fcl objects, URDF in PyBullet, CLI."""

from __future__ import annotations

import json
import math

import fcl
import numpy as np
import pybullet as p
import pytest
from click.testing import CliRunner

from grippers import (
    FINGER_JOINT_NAMES,
    PRESET_DIR,
    GripperError,
    ParallelJawGripper,
    box_corners,
    box_masses,
    collision_boxes,
    fcl_collision_objects,
    list_presets,
    load_gripper,
    palm_com,
    place_fcl_objects,
    urdf_string,
)
from ppgp.cli.app import main

PUBLISHED_MAX_OPENING = {"franka_hand": 0.08, "robotiq_2f85": 0.085, "abb_yumi": 0.05}


def _urdf_file(gripper, path) -> str:
    """The gripper's URDF text written to ``path`` (grippers returns text; sim writes it)."""
    path.write_text(urdf_string(gripper), encoding="utf-8")
    return str(path)


def franka_dict() -> dict:
    return load_gripper("franka_hand").to_dict()


def rotation_about(axis, angle: float) -> np.ndarray:
    """(3, 3) rotation matrix about a unit ``axis`` by ``angle`` radians (Rodrigues)."""
    k = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K


def pose(R: np.ndarray, t) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = t
    return T


def bounds(corners: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-box (lo, hi) of (k, 8, 3) corners: two (k, 3) arrays."""
    return corners.min(axis=1), corners.max(axis=1)


def collides(a: fcl.CollisionObject, b: fcl.CollisionObject) -> bool:
    return fcl.collide(a, b, fcl.CollisionRequest(), fcl.CollisionResult()) > 0


# --- presets ---------------------------------------------------------------------------


def test_presets_are_listed_and_have_the_published_max_openings():
    assert set(PUBLISHED_MAX_OPENING) <= set(list_presets())
    for name, opening in PUBLISHED_MAX_OPENING.items():
        gripper = load_gripper(name)
        assert gripper.name == name
        assert gripper.max_opening == pytest.approx(opening, abs=1e-12)
        assert gripper.finger_friction == 1.0
        assert "box" in gripper.source


@pytest.mark.parametrize("name", list_presets())
def test_preset_file_is_canonical_and_round_trips(name):
    path = PRESET_DIR / f"{name}.json"
    data = json.loads(path.read_text())
    gripper = ParallelJawGripper.from_dict(data)
    assert gripper.to_dict() == data
    assert ParallelJawGripper.from_dict(gripper.to_dict()) == gripper
    assert load_gripper(path) == gripper
    assert load_gripper(str(path)) == gripper


def test_a_user_file_with_the_preset_format_loads(tmp_path):
    data = franka_dict() | {"name": "my_hand", "max_opening": 0.06}
    path = tmp_path / "my_hand.json"
    path.write_text(json.dumps(data))
    gripper = load_gripper(path)
    assert (gripper.name, gripper.max_opening) == ("my_hand", 0.06)


# --- validation ------------------------------------------------------------------------


@pytest.mark.parametrize(
    "change, words",
    [
        ({"max_opening": -0.08}, ["max_opening", "positive"]),
        ({"finger_length": float("nan")}, ["finger_length", "finite"]),
        ({"mass": 0}, ["mass", "positive"]),
        ({"max_grip_force": float("inf")}, ["max_grip_force", "finite"]),
        ({"finger_length": 54.0}, ["finger_length", "implausibly large", "millimetres"]),
        ({"finger_width": "wide"}, ["finger_width", "number"]),
        ({"finger_friction": True}, ["finger_friction", "number"]),
        ({"palm_size": [0.06, 0.2]}, ["palm_size", "3 extents"]),
        ({"palm_size": [0.06, -0.2, 0.05]}, ["palm_size[1]", "positive"]),
        ({"grasp_depth": 0.06}, ["grasp_depth", "finger_length"]),
        ({"pad_length": 0.02}, ["pad_length", "fingertips", "2 * grasp_depth"]),
        ({"grasp_depth": 0.05, "pad_length": 0.02}, ["pad_length", "finger roots"]),
        ({"pad_length": -0.01}, ["pad_length", "positive"]),
        ({"pad_length": False}, ["pad_length", "number"]),
        ({"max_opening": 0.2}, ["palm_size[1]", "max_opening"]),
        ({"name": "my hand"}, ["name", "letters"]),
        ({"name": ""}, ["name"]),
        ({"source": None}, ["source"]),
    ],
)
def test_invalid_parameters_raise_one_line_messages_naming_the_parameter(change, words):
    with pytest.raises(GripperError) as info:
        ParallelJawGripper.from_dict(franka_dict() | change)
    message = str(info.value)
    assert "\n" not in message
    for word in words:
        assert word in message


def test_a_file_without_pad_length_keeps_the_contacts_at_the_grasp_depth():
    data = franka_dict()
    del data["pad_length"]
    gripper = ParallelJawGripper.from_dict(data)
    assert gripper.pad_length == 0.0 and gripper.tip_slide == 0.0
    assert load_gripper("franka_hand").tip_slide == pytest.approx(0.009)  # up to the tips


def test_missing_unknown_and_format_keys_are_refused():
    data = franka_dict()
    del data["finger_width"]
    with pytest.raises(GripperError, match="missing key.*finger_width"):
        ParallelJawGripper.from_dict(data)
    with pytest.raises(GripperError, match="unknown key.*colour.*remove"):
        ParallelJawGripper.from_dict(franka_dict() | {"colour": "red"})
    with pytest.raises(GripperError, match="format.*ppgp.gripper/1"):
        ParallelJawGripper.from_dict(franka_dict() | {"format": "ppgp.gripper/99"})
    with pytest.raises(GripperError, match="JSON object"):
        ParallelJawGripper.from_dict([1, 2, 3])


def test_loading_failures_name_the_presets(tmp_path):
    available = "presets available: " + ", ".join(list_presets())
    bad_json = tmp_path / "bad.json"
    bad_json.write_text('{"name": "x",\n "mass": }')
    invalid = tmp_path / "invalid.json"
    invalid.write_text(json.dumps(franka_dict() | {"mass": -1}))
    cases = [
        ("panda_hand", "unknown gripper 'panda_hand'"),
        (str(tmp_path / "missing.json"), "not found"),
        (bad_json, "not valid JSON"),
    ]
    for arg, words in cases:
        with pytest.raises(GripperError) as info:
            load_gripper(arg)
        assert words in str(info.value) and available in str(info.value)
    with pytest.raises(GripperError, match=r"invalid\.json: gripper 'franka_hand': mass"):
        load_gripper(invalid)


# --- box geometry ----------------------------------------------------------------------


@pytest.mark.parametrize("name", list_presets())
def test_boxes_leave_exactly_the_opening_between_the_inner_finger_faces(name):
    gripper = load_gripper(name)
    for opening in np.linspace(0.0, gripper.max_opening, 5):
        extents, transforms = collision_boxes(gripper, opening)
        assert extents.shape == (3, 3) and transforms.shape == (3, 4, 4)
        lo, hi = bounds(box_corners(extents, transforms))
        palm, f1, f2 = range(3)
        assert lo[f2, 1] - hi[f1, 1] == pytest.approx(opening, abs=1e-12)
        assert hi[f1, 1] == pytest.approx(-opening / 2) and lo[f2, 1] == pytest.approx(opening / 2)
        # fingertips at z = grasp_depth; the palm sits right behind the finger roots
        assert hi[[f1, f2], 2] == pytest.approx(gripper.grasp_depth)
        assert hi[palm, 2] == pytest.approx(lo[f1, 2])
        assert hi[f1, 2] - lo[f1, 2] == pytest.approx(gripper.finger_length)
        # the open fingers stay over the palm, centred on x
        assert lo[palm, 1] <= lo[f1, 1] + 1e-12 and hi[f2, 1] <= hi[palm, 1] + 1e-12
        np.testing.assert_allclose(lo[:, 0], -hi[:, 0])


def test_out_of_range_opening_and_negative_sweep_are_refused():
    gripper = load_gripper("abb_yumi")
    for opening in (-0.001, 0.051, float("nan")):
        with pytest.raises(GripperError, match="opening"):
            collision_boxes(gripper, opening)
    with pytest.raises(GripperError, match="sweep"):
        collision_boxes(gripper, 0.02, sweep=-0.01)


def test_swept_boxes_cover_the_box_at_every_back_off():
    gripper = load_gripper("robotiq_2f85")
    sweep = 0.1
    extents, transforms = collision_boxes(gripper, 0.06)
    swept_lo, swept_hi = bounds(box_corners(*collision_boxes(gripper, 0.06, sweep=sweep)))
    corners = box_corners(extents, transforms)
    for back_off in np.linspace(0.0, sweep, 21):
        moved = corners - np.array([0.0, 0.0, back_off])
        assert np.all(moved >= swept_lo[:, None, :] - 1e-12)
        assert np.all(moved <= swept_hi[:, None, :] + 1e-12)
    # and it is tight: exactly the union of the grasp pose and the fully backed-off pose
    lo, hi = bounds(corners)
    np.testing.assert_allclose(swept_lo, lo - [0, 0, sweep], atol=1e-12)
    np.testing.assert_allclose(swept_hi, hi, atol=1e-12)


def test_masses_split_by_volume_and_sum_to_the_gripper_mass():
    gripper = load_gripper("franka_hand")
    masses = box_masses(gripper)
    assert masses.sum() == pytest.approx(gripper.mass)
    assert masses[1] == masses[2] and 0 < masses[1] < masses[0]


# --- python-fcl ------------------------------------------------------------------------


def test_fcl_objects_collide_with_a_finger_but_not_between_the_open_fingers():
    gripper = load_gripper("franka_hand")
    R = rotation_about([1.0, 2.0, -0.5], 0.7)
    T_world_gripper = pose(R, [0.3, -0.1, 0.2])
    extents, transforms = collision_boxes(gripper, gripper.max_opening)
    objects = fcl_collision_objects(extents, transforms, T_world_gripper)
    assert len(objects) == 3

    def obstacle(size, centre_in_gripper):
        centre = T_world_gripper[:3, :3] @ centre_in_gripper + T_world_gripper[:3, 3]
        return fcl.CollisionObject(fcl.Box(*size), fcl.Transform(R, centre))

    between = obstacle([0.01, 0.07, 0.01], np.zeros(3))  # 70 mm wide in an 80 mm gap
    on_finger = obstacle([0.005, 0.005, 0.005], transforms[2, :3, 3])
    assert not any(collides(o, between) for o in objects)
    assert [collides(o, on_finger) for o in objects] == [False, False, True]

    place_fcl_objects(objects, transforms, np.eye(4))  # move the gripper away
    assert not any(collides(o, on_finger) for o in objects)


def test_swept_fcl_boxes_catch_an_obstacle_on_the_approach_path():
    gripper = load_gripper("franka_hand")
    extents, transforms = collision_boxes(gripper, gripper.max_opening)
    palm_back = transforms[0, 2, 3] - extents[0, 2] / 2
    behind = fcl.CollisionObject(fcl.Box(0.01, 0.01, 0.01),
                                 fcl.Transform(np.eye(3), [0.0, 0.0, palm_back - 0.03]))
    for sweep, expected in [(0.0, False), (0.02, False), (0.05, True)]:
        objects = fcl_collision_objects(*collision_boxes(gripper, gripper.max_opening, sweep))
        assert collides(objects[0], behind) is expected


# --- URDF in PyBullet ------------------------------------------------------------------


@pytest.fixture(scope="module")
def bullet():
    client = p.connect(p.DIRECT)
    yield client
    p.disconnect(client)


@pytest.mark.parametrize("name", list_presets())
def test_urdf_loads_with_two_prismatic_joints_limits_friction_and_inertia(bullet, tmp_path, name):
    gripper = load_gripper(name)
    body = p.loadURDF(_urdf_file(gripper, tmp_path / f"{name}.urdf"),
                      flags=p.URDF_USE_INERTIA_FROM_FILE, physicsClientId=bullet)
    assert p.getNumJoints(body, physicsClientId=bullet) == 2
    masses = box_masses(gripper)
    for j, joint_name in enumerate(FINGER_JOINT_NAMES):
        info = p.getJointInfo(body, j, physicsClientId=bullet)
        assert info[1].decode() == joint_name and info[2] == p.JOINT_PRISMATIC
        assert info[8:12] == pytest.approx(
            (0.0, gripper.max_opening / 2, gripper.max_grip_force, gripper.max_finger_speed))
        assert info[12].decode() == f"finger_{j + 1}"
        dyn = p.getDynamicsInfo(body, j, physicsClientId=bullet)
        assert dyn[0] == pytest.approx(masses[j + 1]) and dyn[1] == gripper.finger_friction
    palm = p.getDynamicsInfo(body, -1, physicsClientId=bullet)
    assert palm[0] == pytest.approx(masses[0])
    size = collision_boxes(gripper, 0.0)[0][0]
    assert palm[2] == pytest.approx(masses[0] / 12 * (np.sum(size**2) - size**2))
    np.testing.assert_allclose(palm[3], palm_com(gripper))
    assert urdf_string(gripper) == urdf_string(load_gripper(name))  # deterministic


@pytest.mark.parametrize("name", list_presets())
def test_pybullet_link_aabbs_match_the_collision_boxes(bullet, tmp_path, name):
    gripper = load_gripper(name)
    R = rotation_about([0, 0, 1], math.pi / 2)  # a quarter turn keeps the AABBs tight
    T_world_gripper = pose(R, [0.2, -0.3, 0.5])
    quat = p.getQuaternionFromEuler([0, 0, math.pi / 2])
    body = p.loadURDF(_urdf_file(gripper, tmp_path / "g.urdf"), T_world_gripper[:3, 3],
                      quat, flags=p.URDF_USE_INERTIA_FROM_FILE, physicsClientId=bullet)
    base_position, _ = p.getBasePositionAndOrientation(body, physicsClientId=bullet)
    np.testing.assert_allclose(base_position, T_world_gripper[:3, :3] @ palm_com(gripper)
                               + T_world_gripper[:3, 3], atol=1e-9)
    for q in np.linspace(0.0, gripper.max_opening / 2, 4):
        for j in range(2):
            p.resetJointState(body, j, q, physicsClientId=bullet)
        corners = box_corners(*collision_boxes(gripper, 2 * q))
        world = corners @ T_world_gripper[:3, :3].T + T_world_gripper[:3, 3]
        lo, hi = bounds(world)
        for link in (-1, 0, 1):
            aabb_lo, aabb_hi = p.getAABB(body, link, physicsClientId=bullet)
            np.testing.assert_allclose(aabb_lo, lo[link + 1], atol=0.002)
            np.testing.assert_allclose(aabb_hi, hi[link + 1], atol=0.002)


# --- CLI -------------------------------------------------------------------------------


def test_cli_lists_the_presets():
    result = CliRunner().invoke(main, ["grippers"])
    assert result.exit_code == 0, result.output
    lines = result.stdout.splitlines()
    assert "max opening mm" in lines[0]
    rows = {line.split()[0]: line.split() for line in lines[1:]}
    assert set(PUBLISHED_MAX_OPENING) <= set(rows)
    assert rows["robotiq_2f85"][1] == "85.0" and rows["abb_yumi"][1] == "50.0"


def test_cli_show_prints_json_and_refuses_an_unknown_gripper_on_one_line():
    runner = CliRunner()
    shown = runner.invoke(main, ["grippers", "--show", "franka_hand"])
    assert shown.exit_code == 0
    assert ParallelJawGripper.from_dict(json.loads(shown.stdout)) == load_gripper("franka_hand")
    bad = runner.invoke(main, ["grippers", "--show", "no_such_gripper"])
    assert bad.exit_code == 2
    assert bad.stderr.count("\n") == 1 and "no_such_gripper" in bad.stderr
    assert "franka_hand" in bad.stderr
    assert "Traceback" not in bad.output
    assert "--show" in runner.invoke(main, ["grippers", "--help"]).stdout
