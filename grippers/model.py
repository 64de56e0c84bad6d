"""The parallel-jaw gripper model: its parameters, their validation and their JSON form.

Dimensions are in the gripper frame documented in :mod:`grippers` (y closes, z approaches).
A gripper is fully described by the fields of :class:`ParallelJawGripper`; its JSON file
(format ``ppgp.gripper/1``) holds exactly those fields plus ``"format"``; ``pad_length`` may be
left out (files written before it existed), which means 0: contacts at the grasp depth only.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field, fields
from numbers import Real
from typing import Any

from grippers.errors import GripperError

GRIPPER_FORMAT = "ppgp.gripper/1"

MAX_LENGTH = 1.0
"""Largest plausible length of any gripper dimension (m); more means a unit mistake."""

NAME_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]*")

# field -> (unit, largest plausible value, what the value means)
_POSITIVE_FIELDS = {
    "max_opening": ("m", MAX_LENGTH, "widest distance between the finger pads"),
    "finger_length": ("m", MAX_LENGTH, "finger extent along the approach axis z"),
    "finger_width": ("m", MAX_LENGTH, "finger extent along x"),
    "finger_thickness": ("m", MAX_LENGTH, "finger extent along the closing axis y"),
    "grasp_depth": ("m", MAX_LENGTH, "distance from the fingertips back to the grasp centre"),
    "max_grip_force": ("N", 10000.0, "force limit of each finger"),
    "max_finger_speed": ("m/s", 10.0, "speed limit of each finger"),
    "finger_friction": ("", 10.0, "friction coefficient of the finger surface"),
    "mass": ("kg", 100.0, "total mass of palm and fingers"),
}


@dataclass(frozen=True)
class ParallelJawGripper:
    """A parallel-jaw gripper approximated by three boxes: a palm and two fingers.

    Attributes
    ----------
    name : str
        Identifier (letters, digits, ``_ . -``), e.g. ``"franka_hand"``.
    source : str
        Description and where the numbers come from.
    max_opening : float
        Widest distance between the inner finger faces (m).
    finger_length, finger_width, finger_thickness : float
        Finger box extents along z, x and y (m).
    grasp_depth : float
        How far the grasp centre (the frame origin) sits behind the fingertips, along -z (m);
        at most ``finger_length``.
    pad_length : float
        Length of each finger pad along z (m), >= 0, centred on the grasp depth (the grasp
        centre is the middle of the pads, as the Franka and Robotiq TCPs are): the pads run
        from ``grasp_depth - pad_length / 2`` to ``grasp_depth + pad_length / 2`` behind the
        fingertips, so ``pad_length / 2 <= grasp_depth`` and ``grasp_depth + pad_length / 2
        <= finger_length``. The contacts may sit anywhere on them: the planner slides a
        gripper back along its approach by up to :attr:`tip_slide` to clear the table. 0 keeps
        the contacts at the grasp depth (no slide); an optional key in the JSON form.
    palm_size : tuple of 3 float
        Palm box extents along x, y, z (m); its y extent must hold both fingers at the
        widest opening (``>= max_opening + 2 * finger_thickness``).
    max_grip_force : float
        Force limit of each finger joint (N): the squeezing force on a held part.
    max_finger_speed : float
        Speed limit of each finger joint (m/s).
    finger_friction : float
        Friction coefficient of the fingers (PyBullet multiplies it with the part's; 1.0 makes
        the part's coefficient the effective one).
    mass : float
        Total mass (kg), split between palm and fingers by box volume.
    """

    name: str
    source: str
    max_opening: float
    finger_length: float
    finger_width: float
    finger_thickness: float
    grasp_depth: float
    pad_length: float = field(default=0.0, kw_only=True)
    palm_size: tuple[float, float, float]
    max_grip_force: float
    max_finger_speed: float
    finger_friction: float
    mass: float

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not NAME_PATTERN.fullmatch(self.name):
            raise GripperError(
                f"gripper name {self.name!r} is invalid: use letters, digits, '_', '.' or '-' "
                "(e.g. 'my_gripper')"
            )
        if not isinstance(self.source, str):
            raise GripperError(
                f"gripper {self.name!r}: source must be a text note on where the dimensions "
                f"come from (got {self.source!r})"
            )
        for key, (unit, upper, meaning) in _POSITIVE_FIELDS.items():
            value = _positive(self.name, key, getattr(self, key), unit, upper, meaning)
            object.__setattr__(self, key, value)
        object.__setattr__(self, "palm_size", self._checked_palm_size())
        if self.grasp_depth > self.finger_length:
            raise GripperError(
                f"gripper {self.name!r}: grasp_depth {self.grasp_depth} m exceeds finger_length "
                f"{self.finger_length} m; the grasp centre must lie between the fingers "
                "(set grasp_depth to at most finger_length)"
            )
        object.__setattr__(self, "pad_length", self._checked_pad_length())
        needed = self.max_opening + 2.0 * self.finger_thickness
        if self.palm_size[1] < needed - 1e-12:
            raise GripperError(
                f"gripper {self.name!r}: palm_size[1] {self.palm_size[1]} m is narrower than "
                f"max_opening + 2 * finger_thickness = {needed:.6g} m; widen the palm along y "
                "or reduce max_opening so the open fingers stay on the palm"
            )

    @property
    def tip_slide(self) -> float:
        """How far (m) the contacts may move from the grasp depth towards the fingertips and
        stay on the pads: ``pad_length / 2``."""
        return self.pad_length / 2.0

    def _checked_pad_length(self) -> float:
        value = self.pad_length
        if value != 0:
            value = _positive(self.name, "pad_length", value, "m", MAX_LENGTH,
                              "finger pad extent along z, centred on the grasp depth")
        elif isinstance(value, bool) or not isinstance(value, Real):
            raise GripperError(f"gripper {self.name!r}: pad_length must be a number m (got "
                               f"{value!r})")
        value = float(value)
        tol = 1e-12
        if value / 2.0 > self.grasp_depth + tol:
            raise GripperError(
                f"gripper {self.name!r}: pad_length {value} m reaches past the fingertips: the "
                f"pads are centred on grasp_depth {self.grasp_depth} m, so pad_length may be at "
                f"most 2 * grasp_depth = {2.0 * self.grasp_depth:.6g} m"
            )
        if self.grasp_depth + value / 2.0 > self.finger_length + tol:
            raise GripperError(
                f"gripper {self.name!r}: pad_length {value} m reaches past the finger roots: "
                f"grasp_depth + pad_length / 2 must be at most finger_length "
                f"{self.finger_length} m"
            )
        return value

    def _checked_palm_size(self) -> tuple[float, float, float]:
        size = self.palm_size
        if isinstance(size, (str, bytes)) or not hasattr(size, "__len__") or len(size) != 3:
            raise GripperError(
                f"gripper {self.name!r}: palm_size must be a list of 3 extents [x, y, z] in "
                f"metres (got {size!r})"
            )
        return tuple(
            _positive(self.name, f"palm_size[{i}]", v, "m", MAX_LENGTH, "palm extent")
            for i, v in enumerate(size)
        )

    def to_dict(self) -> dict[str, Any]:
        """The JSON form: ``{"format": "ppgp.gripper/1", <every field>}``."""
        out: dict[str, Any] = {"format": GRIPPER_FORMAT}
        for f in fields(self):
            value = getattr(self, f.name)
            out[f.name] = list(value) if f.name == "palm_size" else value
        return out

    @classmethod
    def from_dict(cls, data: Any) -> ParallelJawGripper:
        """Build and validate a gripper from its JSON form; any missing key but ``pad_length``
        (default 0) or any unknown key fails."""
        if not isinstance(data, dict):
            raise GripperError(
                f"a gripper description must be a JSON object (got {type(data).__name__}); "
                f"see 'ppgp grippers --show franka_hand' for the format"
            )
        label = data.get("name", "?")
        if data.get("format") != GRIPPER_FORMAT:
            raise GripperError(
                f"gripper {label!r}: 'format' must be {GRIPPER_FORMAT!r} "
                f"(got {data.get('format')!r}); add or correct it"
            )
        names = [f.name for f in fields(cls)]
        missing = [k for k in names if k not in data and k != "pad_length"]
        unknown = sorted(set(data) - set(names) - {"format"})
        if missing:
            raise GripperError(
                f"gripper {label!r}: missing key(s) {', '.join(missing)}; a gripper file needs "
                f"format, {', '.join(names)}"
            )
        if unknown:
            raise GripperError(
                f"gripper {label!r}: unknown key(s) {', '.join(unknown)}; remove them "
                f"(allowed: format, {', '.join(names)})"
            )
        return cls(**{k: data[k] for k in names if k in data})


def _positive(name: str, field: str, value: Any, unit: str, upper: float, meaning: str) -> float:
    """``value`` as a float if it is a finite number in (0, upper]; else a GripperError."""
    units = f" {unit}" if unit else ""
    if isinstance(value, bool) or not isinstance(value, Real):
        raise GripperError(
            f"gripper {name!r}: {field} ({meaning}) must be a number{units} (got {value!r})"
        )
    v = float(value)
    if not math.isfinite(v) or v <= 0.0:
        raise GripperError(
            f"gripper {name!r}: {field} ({meaning}) must be positive and finite (got {v}{units}); "
            "give a real measurement"
        )
    if v > upper:
        hint = "; lengths are in metres, not millimetres" if unit == "m" else ""
        raise GripperError(
            f"gripper {name!r}: {field} = {v}{units} is implausibly large "
            f"(at most {upper}{units}){hint}"
        )
    return v
