"""masking's last line of defence: the guard refuses a masked result that still holds private
geometry, on real masked results of a built-in part with private geometry left in."""

from __future__ import annotations

import numpy as np
import pytest

import planner.owner.masking as masking
from planner.owner.masking import PrivacyLeak, mask_part, private_only_vertices
from planner.owner.part import load_part
from planner.owner.zipper import MaskedMesh, public_part
from planner.roles import ROLE_PUBLIC


@pytest.fixture(scope="module")
def labelled():
    """The flange with its bolt holes and every face touching them private (so the holes'
    rims are private-only vertices): (part, private (F,) bool)."""
    part = load_part("builtin:flange")
    faces = part.mesh.faces
    rim = np.zeros(len(part.mesh.vertices), dtype=bool)
    rim[faces[part.features["bolt_circle"]]] = True
    private = rim[faces].any(axis=1)
    assert private.any() and len(private_only_vertices(part.mesh, private))
    return part, private


def _deleted_keeping_every_vertex(vertices, faces, private) -> MaskedMesh:
    """Masking by deletion that forgets to drop the vertices only private faces used."""
    kept = np.flatnonzero(~private)
    return MaskedMesh(np.asarray(vertices, dtype=float).copy(), faces[kept],
                      np.full(len(kept), ROLE_PUBLIC, dtype=np.uint8), kept)


def test_the_real_deletion_passes_the_guard(labelled):
    part, private = labelled
    masking._guard(part, private, public_part(part.mesh.vertices, part.mesh.faces, private))


def test_a_private_face_left_in_is_a_leak(labelled):
    part, private = labelled
    one = np.flatnonzero(private)[0]
    fewer = private.copy()
    fewer[one] = False  # the deletion misses one private face
    out = public_part(part.mesh.vertices, part.mesh.faces, fewer)
    with pytest.raises(PrivacyLeak, match="private face"):
        masking._guard(part, private, out)


def test_a_private_only_vertex_left_in_is_a_leak(labelled):
    part, private = labelled
    out = _deleted_keeping_every_vertex(part.mesh.vertices, part.mesh.faces, private)
    with pytest.raises(PrivacyLeak, match="private-only vertex"):
        masking._guard(part, private, out)


def test_mask_part_refuses_to_return_a_leaking_result(labelled, monkeypatch):
    part, private = labelled
    monkeypatch.setattr(masking, "public_part", _deleted_keeping_every_vertex)
    with pytest.raises(PrivacyLeak):
        mask_part(part, private, "delete")
