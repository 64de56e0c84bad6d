"""The upload package: exact round trip, deterministic bytes, nothing private inside, and a
strict reader that refuses every malformed or tampered file with one line saying what."""

from __future__ import annotations

import dataclasses
import hashlib
import io
import json
import struct
import zipfile

import numpy as np
import pytest
from scipy.spatial import cKDTree

from planner import package as pk
from planner.errors import PpgpError
from planner.owner.masking import METHODS, mask_part, private_only_vertices
from planner.owner.part import load_part
from planner.owner.stable_poses import compute_stable_poses
from planner.owner.upload import build_package
from planner.package import (FORMAT, UploadPackage, package_bytes, package_sha256,
                             read_package, write_package)

ARRAYS = ("vertices.npy", "faces.npy", "roles.npy")


@pytest.fixture(scope="module")
def connector():
    part = load_part("builtin:connector")
    private = np.zeros(len(part.mesh.faces), dtype=bool)
    private[part.features["pin_cavity"]] = True
    return part, private, compute_stable_poses(part.mesh, center_mass=[0.0, 0.0, 0.0])


@pytest.fixture(scope="module")
def package(connector) -> UploadPackage:
    part, private, poses = connector
    return build_package(part, mask_part(part, private, "hull"), poses, min_prob=0.01)


@pytest.fixture(scope="module")
def good_bytes(package) -> bytes:
    return package_bytes(package)


def members_of(data: bytes) -> dict[str, bytes]:
    with zipfile.ZipFile(io.BytesIO(data)) as archive:
        return {name: archive.read(name) for name in archive.namelist()}


def npy(array: np.ndarray) -> bytes:
    buffer = io.BytesIO()
    np.lib.format.write_array(buffer, array, allow_pickle=array.dtype.hasobject)
    return buffer.getvalue()


def rezip(members: dict[str, bytes], rehash: bool = True,
          compression: int = zipfile.ZIP_STORED) -> bytes:
    """A ZIP of ``members`` in order; ``rehash`` rewrites the manifest's array hashes to match
    (so a test reaches the check behind the integrity check)."""
    members = dict(members)
    if rehash:
        manifest = json.loads(members["manifest.json"])
        manifest["arrays"] = {n: hashlib.sha256(members[n]).hexdigest()
                              for n in ARRAYS if n in members}
        members["manifest.json"] = json.dumps(manifest).encode()
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", compression=compression) as archive:
        for name, data in members.items():
            archive.writestr(name, data)
    return buffer.getvalue()


def edit_manifest(members: dict[str, bytes], edit) -> bytes:
    manifest = json.loads(members["manifest.json"])
    edit(manifest)
    return rezip({**members, "manifest.json": json.dumps(manifest).encode()}, rehash=False)


def edit_array(members: dict[str, bytes], name: str, edit) -> bytes:
    array = np.load(io.BytesIO(members[name]), allow_pickle=False).copy()
    return rezip({**members, name: npy(edit(array))})


def assert_same(a: UploadPackage, b: UploadPackage) -> None:
    for field in dataclasses.fields(UploadPackage):
        x, y = getattr(a, field.name), getattr(b, field.name)
        if isinstance(x, np.ndarray):
            assert x.dtype == y.dtype and np.array_equal(x, y), field.name
        elif field.name == "poses":
            assert [(p.id, p.probability, p.stands) for p in x] == \
                [(p.id, p.probability, p.stands) for p in y]
            assert all(np.array_equal(p.T_table_part, q.T_table_part) for p, q in zip(x, y))
        else:
            assert x == y and type(x) is type(y), field.name


# ------------------------------------------------------------------------ round trip, layout


def test_round_trip_preserves_everything_exactly(package, tmp_path):
    path = tmp_path / "part.ppgp"
    write_package(path, package)
    again = read_package(path)
    assert_same(package, again)
    assert_same(package, read_package(path.read_bytes()))
    assert again.vertices.dtype == np.float64 and again.faces.dtype == np.int64
    assert again.roles.dtype == np.uint8 and not again.vertices.flags.writeable


def test_same_input_gives_byte_identical_files(connector, package, tmp_path):
    part, private, poses = connector
    rebuilt = build_package(part, mask_part(part, private, "hull"), poses, min_prob=0.01)
    write_package(tmp_path / "a.ppgp", package)
    write_package(tmp_path / "b.ppgp", rebuilt)
    data = (tmp_path / "a.ppgp").read_bytes()
    assert data == (tmp_path / "b.ppgp").read_bytes()
    assert package_sha256(package) == hashlib.sha256(data).hexdigest()
    assert package_sha256(read_package(data)) == package_sha256(package)


def test_the_zip_holds_the_members_and_manifest_keys_and_nothing_private(connector, good_bytes):
    part, private, _ = connector
    with zipfile.ZipFile(io.BytesIO(good_bytes)) as archive:
        assert archive.namelist() == ["manifest.json", *ARRAYS]
        assert all(info.compress_type == zipfile.ZIP_STORED and
                   info.date_time == (1980, 1, 1, 0, 0, 0) for info in archive.infolist())
        manifest = json.loads(archive.read("manifest.json"))
        vertices = np.load(io.BytesIO(archive.read("vertices.npy")), allow_pickle=False)
    assert list(manifest) == list(pk.MANIFEST_KEYS)
    assert manifest["format"] == FORMAT
    assert all(list(pose) == list(pk.POSE_KEYS) for pose in manifest["poses"])
    assert part.name not in good_bytes.decode("latin-1")  # the name can be a secret
    hidden = private_only_vertices(part.mesh, private)
    assert len(hidden) > 100
    distance, _ = cKDTree(vertices).query(hidden)
    assert distance.min() > 1e-6
    fields = {f.name for f in dataclasses.fields(UploadPackage)}
    assert fields == {"vertices", "faces", "roles", "poses", "T_file_part", "scale_to_m",
                      "units", "method", "part_sha256", "pose_model"}
    assert manifest["pose_model"] == {"name": "quasi-static", "stand_check": None}


def test_build_package_keeps_the_poses_at_or_above_min_prob(connector):
    part, private, poses = connector
    masked = mask_part(part, private, "delete")
    kept = build_package(part, masked, poses, min_prob=poses[1].probability)
    assert [p.id for p in kept.poses] == [0, 1]
    assert [p.probability for p in kept.poses] == [poses[0].probability, poses[1].probability]
    assert np.array_equal(kept.poses[1].T_table_part, poses[1].T_table_part)
    assert kept.part_sha256 == part.sha256 and kept.method == "delete"
    assert len(build_package(part, masked, poses, min_prob=0.0).poses) == len(poses)
    with pytest.raises(PpgpError, match="min-prob"):
        build_package(part, masked, poses, min_prob=0.999)


def test_masking_methods_agree_with_the_owner_side():
    """planner.package may not import the owner side, so it keeps its own list of methods."""
    assert pk.METHODS == METHODS


# ----------------------------------------------------------------------- refusing bad files


def flip_array_byte(data: bytes) -> bytes:
    """Flip one byte inside vertices.npy's data in the file itself (the ZIP's CRC catches it)."""
    offset = data.index(b"\x93NUMPY", data.index(b"vertices.npy")) + 200
    return data[:offset] + bytes([data[offset] ^ 0xFF]) + data[offset + 1:]


def declare_huge(data: bytes) -> bytes:
    """Patch the central directory: vertices.npy declares 2 GB uncompressed."""
    entry = data.index(b"PK\x01\x02")
    while data[entry + 46:entry + 46 + 12] != b"vertices.npy":
        entry = data.index(b"PK\x01\x02", entry + 4)
    return data[:entry + 24] + struct.pack("<I", 2**31 - 1) + data[entry + 28:]


def no_public_face(m):
    return edit_array(m, "roles.npy", lambda r: np.ones_like(r))


BAD = {
    "empty file": (lambda d, m: b"", "empty"),
    "not a zip": (lambda d, m: b"solid part\nendsolid\n", "not a ZIP archive"),
    "truncated": (lambda d, m: d[: len(d) // 2], "truncated"),
    "data after the archive": (lambda d, m: d + b"more", "data after its end"),
    "data before the archive": (lambda d, m: b"#!/bin/sh\n" + d, "not a ZIP archive"),
    "zip comment": (lambda d, m: _with_comment(m), "has a comment"),
    "empty zip": (lambda d, m: _with_comment({}, b""), "not a ZIP archive"),
    "flipped byte in an array": (lambda d, m: flip_array_byte(d), "vertices.npy is damaged"),
    "edited array, old hash": (
        lambda d, m: rezip({**m, "vertices.npy": m["vertices.npy"][:-8] + b"\x00" * 8},
                           rehash=False),
        "vertices.npy does not match its sha256"),
    "missing member": (lambda d, m: rezip({k: v for k, v in m.items() if k != "roles.npy"}),
                       "missing members roles.npy"),
    "extra member": (lambda d, m: rezip({**m, "labels.json": b"{}"}),
                     "unknown members labels.json"),
    "duplicate member": (lambda d, m: _duplicate(m),
                         "duplicate members faces.npy"),
    "compressed member": (lambda d, m: rezip(m, compression=zipfile.ZIP_DEFLATED),
                          "is compressed"),
    "oversized declared member": (lambda d, m: declare_huge(d),
                                  "vertices.npy declares 2147483647 bytes, more than its limit"),
    "bad manifest JSON": (lambda d, m: rezip({**m, "manifest.json": b"{\"format\": "},
                                             rehash=False), "manifest.json is not valid JSON"),
    "NaN in the manifest": (
        lambda d, m: rezip({**m, "manifest.json": m["manifest.json"].replace(
            b'"scale_to_m": 1.0', b'"scale_to_m": NaN')}, rehash=False),
        "NaN is not allowed"),
    "wrong format string": (
        lambda d, m: edit_manifest(m, lambda j: j.update(format="ppgp.package/2")),
        "format is 'ppgp.package/2'"),
    "unknown manifest key": (
        lambda d, m: edit_manifest(m, lambda j: j.update(part="connector")), "unknown keys part"),
    "missing manifest key": (
        lambda d, m: edit_manifest(m, lambda j: j.pop("method")), "missing keys method"),
    "unknown method": (lambda d, m: edit_manifest(m, lambda j: j.update(method="blur")),
                       "unknown masking method 'blur'"),
    "scale not of the units": (
        lambda d, m: edit_manifest(m, lambda j: j.update(scale_to_m=0.001)),
        "scale_to_m 0.001 is not the scale of m"),
    "unknown units": (lambda d, m: edit_manifest(m, lambda j: j.update(units="ft")),
                      "unknown units 'ft'"),
    "bad part hash": (lambda d, m: edit_manifest(m, lambda j: j.update(part_sha256="abc")),
                      "part_sha256 must be 64"),
    "non-rigid pose": (
        lambda d, m: edit_manifest(m, lambda j: j["poses"][0]["T_table_part"][0].__setitem__(
            0, 2.0)), "pose 0: T_table_part is not rigid"),
    "mirror pose": (
        lambda d, m: edit_manifest(m, lambda j: j["poses"][0].update(T_table_part=[
            [-1.0, 0, 0, 0], [0, 1.0, 0, 0], [0, 0, 1.0, 0], [0, 0, 0, 1.0]])),
        "determinant -1"),
    "pose last row": (
        lambda d, m: edit_manifest(m, lambda j: j["poses"][0]["T_table_part"][3].__setitem__(
            0, 0.5)), "last row"),
    "non-rigid T_file_part": (
        lambda d, m: edit_manifest(m, lambda j: j["T_file_part"][1].__setitem__(1, 3.0)),
        "T_file_part is not rigid"),
    "probability 2": (
        lambda d, m: edit_manifest(m, lambda j: j["poses"][0].update(probability=2)),
        "probability 2.0 is outside (0, 1]"),
    "probabilities sum above 1": (
        lambda d, m: edit_manifest(m, lambda j: [p.update(probability=0.9) for p in j["poses"]]),
        "sum to"),
    "ids out of order": (
        lambda d, m: edit_manifest(m, lambda j: j["poses"][0].update(id=5)),
        "strictly increasing"),
    "no pose": (lambda d, m: edit_manifest(m, lambda j: j.update(poses=[])),
                "no stable pose"),
    "unknown pose model": (
        lambda d, m: edit_manifest(m, lambda j: j["pose_model"].update(name="magic")),
        "pose_model must be an object whose name is one of quasi-static, drops"),
    "pose model without stand_check": (
        lambda d, m: edit_manifest(m, lambda j: j["pose_model"].pop("stand_check")),
        "pose_model lacks stand_check"),
    "pose model carrying a list": (  # no room for coordinates beside the masked mesh
        lambda d, m: edit_manifest(m, lambda j: j["pose_model"].update(hull=[[0.0, 0.1, 0.2]])),
        "pose_model must hold numbers, strings, booleans, null and objects"),
    "stands not a bool": (
        lambda d, m: edit_manifest(m, lambda j: j["poses"][0].update(stands="yes")),
        "pose 0: stands must be true, false or null"),
    "quasi-static probabilities increasing": (
        lambda d, m: edit_manifest(m, lambda j: j["poses"][1].update(probability=0.9)),
        "must not increase with the pose id"),
    "vertices changed dtype": (lambda d, m: edit_array(m, "vertices.npy",
                                                       lambda v: v.astype(np.float32)),
                               "vertices.npy has dtype float32"),
    "roles changed dtype": (lambda d, m: edit_array(m, "roles.npy", lambda r: r.astype(np.int64)),
                            "roles.npy has dtype int64"),
    "object array": (lambda d, m: edit_array(m, "faces.npy", lambda f: f.astype(object)),
                     "faces.npy"),
    "NaN vertex": (lambda d, m: edit_array(m, "vertices.npy", lambda v: _set(v, (3, 1), np.nan)),
                   "vertex 3 is not finite"),
    "vertices not in metres": (lambda d, m: edit_array(m, "vertices.npy", lambda v: v * 1000),
                               "not in metres"),
    "vertices wrong shape": (lambda d, m: edit_array(m, "vertices.npy", lambda v: v[:, :2]),
                             "vertices must be (V, 3)"),
    "face index out of range": (
        lambda d, m: edit_array(m, "faces.npy", lambda f: _set(f, (7, 2), 10**6)),
        "face 7 has a vertex index outside"),
    "negative face index": (lambda d, m: edit_array(m, "faces.npy", lambda f: _set(f, (2, 0), -1)),
                            "face 2 has a vertex index outside"),
    "degenerate face": (lambda d, m: edit_array(m, "faces.npy",
                                                lambda f: _set(f, (4, 1), f[4, 0])),
                        "face 4 repeats a vertex"),
    "unreferenced vertex": (
        lambda d, m: edit_array(m, "vertices.npy", lambda v: np.vstack([v, v[:1]])),
        "used by no face"),
    "role 7": (lambda d, m: edit_array(m, "roles.npy", lambda r: _set(r, 5, 7)),
               "face 5 has role 7"),
    "roles too short": (lambda d, m: edit_array(m, "roles.npy", lambda r: r[:-1]),
                        "roles must be (F,)"),
    "no public face": (lambda d, m: no_public_face(m), "no face is public"),
    "npy header lies": (
        lambda d, m: rezip({**m, "roles.npy": m["roles.npy"][:-3]}), "roles.npy holds"),
}


def _set(array: np.ndarray, index, value) -> np.ndarray:
    array[index] = value
    return array


def _with_comment(members: dict[str, bytes], comment: bytes = b"made by hand") -> bytes:
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as archive:
        for name, data in members.items():
            archive.writestr(name, data)
        archive.comment = comment
    return buffer.getvalue()


def _duplicate(members: dict[str, bytes]) -> bytes:
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as archive:
        for name, data in members.items():
            archive.writestr(name, data)
        with pytest.warns(UserWarning, match="Duplicate name"):
            archive.writestr("faces.npy", members["faces.npy"])
    return buffer.getvalue()


@pytest.mark.parametrize("case", sorted(BAD))
def test_a_bad_package_is_refused_with_one_line_saying_what(case, good_bytes, tmp_path):
    make, fragment = BAD[case]
    data = make(good_bytes, members_of(good_bytes))
    path = tmp_path / "bad.ppgp"
    path.write_bytes(data)
    with pytest.raises(PpgpError) as caught:
        read_package(path)
    message = str(caught.value)
    assert "\n" not in message
    assert message.startswith(f"upload package {path} is not valid: "), message
    assert fragment in message, message


def test_an_older_manifest_reads_as_quasi_static_and_unchecked(good_bytes, package):
    def strip(manifest):
        manifest.pop("pose_model")
        for pose in manifest["poses"]:
            pose.pop("stands")

    old = read_package(edit_manifest(members_of(good_bytes), strip))
    assert old.pose_model == {"name": "quasi-static", "stand_check": None}
    assert all(p.stands is None for p in old.poses)
    assert package_bytes(old) == good_bytes


def test_drop_probabilities_need_not_fall_with_the_id_and_round_trip(package):
    """Ids are quasi-static ranks; a drops model's probabilities may rise along them."""
    poses = tuple(dataclasses.replace(p, probability=q, stands=s) for p, q, s in
                  zip(package.poses[:3], (0.1, 0.5, 0.3), (True, False, None)))
    model = {"name": "drops", "n": 2000, "seed": 0, "height": 0.015,
             "settings": {"mu": 0.5}, "stand_check": {"hold_time": 1.0, "max_tilt_deg": 5.0}}
    drops = dataclasses.replace(package, poses=poses, pose_model=model)
    again = read_package(package_bytes(drops))
    assert_same(drops, again)
    with pytest.raises(PpgpError, match="must not increase"):
        dataclasses.replace(drops, pose_model={"name": "quasi-static", "stand_check": None})


def test_the_good_bytes_pass_the_test_helpers(good_bytes):
    assert_same(read_package(good_bytes), read_package(rezip(members_of(good_bytes))))


def test_a_missing_file_is_refused(tmp_path):
    with pytest.raises(PpgpError, match="not found"):
        read_package(tmp_path / "nothing.ppgp")
    with pytest.raises(PpgpError, match="is not a file"):
        read_package(tmp_path)


def test_a_file_over_the_size_limit_is_refused_before_reading(good_bytes, tmp_path,
                                                               monkeypatch):
    path = tmp_path / "big.ppgp"
    path.write_bytes(good_bytes)
    monkeypatch.setattr(pk, "MAX_PACKAGE_BYTES", len(good_bytes) - 1)
    with pytest.raises(PpgpError, match="more than the limit"):
        read_package(path)


def test_constructing_a_package_validates_it(package):
    with pytest.raises(PpgpError, match="faces must be integers"):
        dataclasses.replace(package, faces=package.faces.astype(float))
    roles = package.roles.astype(np.int64)
    roles[0] = 256  # would wrap to 0 (public) if cast before the check
    with pytest.raises(PpgpError, match="face 0 has role 256"):
        dataclasses.replace(package, roles=roles)
    with pytest.raises(PpgpError, match="pose id must be an integer"):
        pk.PackagePose(id=True, probability=0.5, T_table_part=np.eye(4))
