"""Fixture parts: a locating block whose secret feature stands proud of it (metres, z up)."""

from __future__ import annotations

from planner.owner.builtin.csg import Csg
from planner.owner.builtin.part import BuiltinPart, require
from planner.owner.builtin.shapes import OVERSHOOT, box, cylinder


def locating_block(
    length: float = 0.12,
    width: float = 0.04,
    height: float = 0.02,
    pad_start: float = 0.0,
    pad_end: float = 0.055,
    pad_width: float = 0.03,
    pad_height: float = 0.005,
    pin_x: float = 0.045,
    pin_side: float = 0.01,
    pin_height: float = 0.07,
    hole_x: float = -0.045,
    hole_radius: float = 0.0045,
) -> BuiltinPart:
    """A fixture block (x in [-length/2, length/2], y in [-width/2, width/2], z in [0, height])
    with a locating boss on top: a raised pad (x in [pad_start, pad_end], y within
    pad_width/2, pad_height thick) carrying a tall square locating pin (pin_side across, at
    x = pin_x, y = 0) up to z = pin_height. Two mounting holes go down through the block at
    x = hole_x, y = +-width/4. The pin is square so that the convex hull has planar facets
    only: a round pin's rim makes fans of nearly coplanar hull facets, and the stable poses
    then depend on how they are grouped.

    Features: ``locating_pin`` (the pad and the pin: everything proud of the block's top) and
    ``mount_holes`` (the hole walls).
    """
    require(-length / 2 < pad_start < pin_x - pin_side / 2 and pin_x + pin_side / 2 < pad_end
            <= length / 2, "the pin must stand on the pad, the pad on the block")
    require(pad_width < width and pin_side < pad_width, "the pad must fit the block")
    require(height + pad_height < pin_height, "the pin must stand above the pad")
    require(-length / 2 < hole_x - hole_radius and hole_x + hole_radius < pad_start,
            "the mounting holes must lie on the block, clear of the pad")
    top = height + pad_height
    csg = Csg()
    body = csg.solid(box((-length / 2, -width / 2, 0), (length / 2, width / 2, height)))
    boss = csg.union([
        box((pad_start, -pad_width / 2, height / 2), (pad_end, pad_width / 2, top)),
        box((pin_x - pin_side / 2, -pin_side / 2, top / 2),
            (pin_x + pin_side / 2, pin_side / 2, pin_height)),
    ], "locating_pin")
    holes = csg.union(
        [cylinder(hole_radius, (hole_x, y, -OVERSHOOT), (hole_x, y, height + OVERSHOOT))
         for y in (-width / 4, width / 4)],
        "mount_holes",
    )
    return csg.part((body + boss) - holes, "locating_block",
                    "fixture block with a locating pin on a raised pad and two mounting holes",
                    "locating_pin")
