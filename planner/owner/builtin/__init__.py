"""Built-in parametric industrial parts: the demo default and the test fixtures.

Every part is generated here with trimesh and manifold3d, in metres, as one closed,
outward-wound solid whose secret features (bolt circle, keyway, bearing seat, ...) are known by
construction: a feature is the set of faces its tool solids left on the part (see
:mod:`planner.owner.builtin.csg`). The builders take their dimensions as keyword arguments;
:func:`build_part` gives each part with its default dimensions.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable

import trimesh

from planner.errors import PpgpError
from planner.owner.builtin.fixtures import locating_block
from planner.owner.builtin.fluid import hydraulic_block, pipe_tee, valve_body
from planner.owner.builtin.housings import bearing_housing, connector
from planner.owner.builtin.part import BuiltinPart
from planner.owner.builtin.plates import flange, slotted_bracket
from planner.owner.builtin.rotary import shaft, spur_gear, v_pulley

_BUILDERS: dict[str, Callable[[], BuiltinPart]] = {
    builder.__name__: builder
    for builder in (bearing_housing, connector, flange, hydraulic_block, locating_block,
                    pipe_tee, shaft, slotted_bracket, spur_gear, v_pulley, valve_body)
}

BUILTIN_NAMES: tuple[str, ...] = tuple(sorted(_BUILDERS))
DEFAULT_PART = "locating_block"

__all__ = ["BUILTIN_NAMES", "DEFAULT_PART", "BuiltinPart", "build_part"]


@functools.lru_cache(maxsize=None)
def _built(name: str) -> BuiltinPart:
    return _BUILDERS[name]()


def build_part(name: str) -> BuiltinPart:
    """The built-in part ``name`` (one of :data:`BUILTIN_NAMES`) with its default dimensions.

    Built once per process; each call returns its own mesh copy, and the feature index arrays
    are read-only, so changing the result cannot change later calls.
    """
    if name not in _BUILDERS:
        raise PpgpError(f"unknown built-in part {name!r}: choose one of {', '.join(BUILTIN_NAMES)}")
    part = _built(name)
    mesh = trimesh.Trimesh(part.mesh.vertices.copy(), part.mesh.faces.copy(), process=False)
    return dataclasses.replace(part, mesh=mesh, features=dict(part.features))
