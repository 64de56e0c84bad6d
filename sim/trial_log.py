"""The trial log of ``ppgp simulate``: ``trials.jsonl``, format ``ppgp.trial/1``.

One JSON object per line (JSON Lines), one line per simulated trial, appended as trials finish
(so the order of the lines is the order they finished in, which depends on the number of
workers; key rows by ``(pose_id, grasp_id, repeat)``, :func:`trial_key`). Numbers are written as planner.jsonio writes
them (shortest round-trip repr, ``-0.0`` as ``0.0``, keys in a fixed order), each row on one
line; a non-finite number a trial returned is written as ``null``. Every row is flushed and
fsynced before the next trial is recorded.

Row keys (``ppgp.trial/1``)
---------------------------
``format``
    ``"ppgp.trial/1"``
``part``, ``part_sha256``
    the TRUE part simulated: its name and the hash of its loaded geometry
    (:mod:`planner.owner.part`); equal to the grasps file's ``part_sha256``
``grasps_sha256``
    SHA-256 of the bytes of the grasps file the trial came from
``method``
    the masking method of the package the grasps were planned on (from grasps.json)
``pose_id``, ``grasp_id``
    the stable pose and the grasp (its rank by the plan's metric within the pose) in
    grasps.json
``repeat``
    which of the run's ``repeats`` trials of the grasp this is (0, 1, ...)
``p_f``
    the grasp's planned robustness
``p_s``
    the grasp's planned P_S, only when the plan has one (``parameters.metric`` ``ps``)
``outcome``
    one of :data:`OUTCOMES` (see :mod:`sim.trial`): ``success``; the failures by cause,
    ``approach_collision_part`` | ``approach_collision_table`` (the gripper hit the part or
    the table on its way in) | ``missed`` (a finger closed without touching the part) |
    ``slipped`` (held to the end, but it moved more than ``slip_limit`` in the gripper over
    the hold and tugs) | ``dropped_in_lift`` (lost during the lift, hold or shake) |
    ``dropped_in_tug`` (lost while tugged); and ``unstable_pose`` | ``sim_error``
``collides_true_part``
    whether the planned gripper pose, along its approach, collides with the exact TRUE mesh
    (python-fcl, independent of the physics; :mod:`sim.true_collision`)
``unstable``, ``settle_moved``, ``settle_turned``, ``penetration_pregrasp``, ``lift_height``, ...
    every other field the physics trial returned (:func:`sim.trial.run_trial`, which documents
    them), in its order: at present also ``approach_depth``, ``approach_force``,
    ``closed_opening``, ``final_opening``, ``slip``, ``contacts_end``, ``steps``, ``error``;
    the drawn perturbation ``gripper_dx`` (3, m), ``gripper_dr`` (3, rad; both part frame),
    ``object_dx``, ``object_dy`` (m, table frame), ``object_dyaw`` (rad) and ``mu`` (the part's
    friction in this trial; all zero and the mean with ``--noise none``); ``slip_hold`` (m, the
    part's motion in the gripper frame from the end of the lift to the end) and
    ``wall_time`` (the only field that differs between two runs of the same trial)
``seed``
    the trial's own seed,
    ``SeedSequence([run_seed, pose_id, grasp_id, repeat]).generate_state(1)[0]``
``run_seed``, ``shake``, ``density``, ``coacd_threshold``, ``noise``, ``repeats``, ``tug_k``
    the run's ``--seed``, ``--shake``, ``--density``, ``--coacd-threshold``, the execution
    noise it resolved (``noise``: ``gripper_translation_sigma``, ``gripper_rotation_sigma``,
    ``object_translation_sigma``, ``object_rotation_sigma``, ``mu_sigma`` and the mean ``mu``),
    ``--repeats`` and ``--tug-k`` (the options that change outcomes)
``grip_force``, ``settings``
    only in a run that changed them (``ppgp evaluate --sensitivity``, ``--convergence``):
    the gripper's ``max_grip_force`` in N, and the :class:`sim.trial.TrialSettings` fields
    changed from the harness defaults (e.g. ``time_step``, ``solver_iterations``)

Resume rule
-----------
Opening an existing log (:class:`TrialLog`) reads every row. A last line without its newline
or that is not valid JSON is what a write interrupted by a crash leaves: it is dropped (the file
is truncated back to the end of the last complete line, and the caller is told). Any other line
that is not a ``ppgp.trial/1`` row, a row whose identity (part, grasps file, run options)
differs from this run's, or a ``(pose_id, grasp_id, repeat)`` recorded twice is an error: pick
another output or delete the file. The recorded trials are then skipped, so every
trial appears exactly once however often the run is killed and restarted. The log is locked
(``flock``) while open, so two runs cannot write it at once.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any, Callable

from planner.errors import PpgpError
from planner.jsonio import loads_strict, to_jsonable

try:  # POSIX only; elsewhere the log is simply not locked
    import fcntl
except ImportError:  # pragma: no cover
    fcntl = None

FORMAT = "ppgp.trial/1"

IDENTITY_LABELS = {
    "part_sha256": "part (part_sha256)",
    "grasps_sha256": "grasps file (grasps_sha256)",
    "run_seed": "--seed",
    "shake": "--shake",
    "density": "--density",
    "coacd_threshold": "--coacd-threshold",
    "noise": "execution noise (--noise, --noise-scale and the sigma options)",
    "repeats": "--repeats",
    "tug_k": "--tug-k",
    "grip_force": "grip force (a sensitivity grid point)",
    "settings": "trial settings (a convergence variant)",
}
"""The identity keys a resumed log must share with the run, and how to name them to the user."""

OUTCOMES = ("success", "approach_collision_part", "approach_collision_table", "missed",
            "slipped", "dropped_in_lift", "dropped_in_tug", "unstable_pose", "sim_error")
"""Every value of a row's ``outcome`` (:func:`sim.trial.run_trial`), the one definition."""


def trial_key(row: dict) -> tuple:
    """A row's ``(pose_id, grasp_id, repeat)``."""
    return (row.get("pose_id"), row.get("grasp_id"), row.get("repeat"))


def _finite_or_none(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _finite_or_none(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite_or_none(v) for v in value]
    if hasattr(value, "tolist") and not isinstance(value, (str, bytes)):
        return _finite_or_none(value.tolist())
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def encode_row(row: dict) -> bytes:
    """One row as a newline-terminated line of UTF-8 JSON (planner.jsonio numbers)."""
    text = json.dumps(to_jsonable(_finite_or_none(row)), allow_nan=False,
                      separators=(", ", ": "), ensure_ascii=False)
    return (text + "\n").encode("utf-8")


def decode_row(line: bytes) -> dict:
    """Parse one line; raises ValueError if it is not a JSON object."""
    row = loads_strict(line)
    if not isinstance(row, dict):
        raise ValueError("not a JSON object")
    return row


def _is_index(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value >= 0


def _show(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


class TrialLog:
    """An open, locked trial log: the rows already recorded, and :meth:`append` for new ones.

    path : the JSON Lines file (created, with its folder, if missing)
    identity : dict key -> value every recorded row must share with this run (keys of
        :data:`IDENTITY_LABELS`, plus any others)
    say : optional callback for messages to the user (the torn-line repair)

    Attributes: ``rows`` (list of dict, in file order), ``keys`` (set of recorded
    ``(pose_id, grasp_id, repeat)``), ``dropped_bytes`` (bytes of a torn last line removed, 0 if none).
    Use as a context manager, or call :meth:`close`.
    """

    def __init__(self, path: str | os.PathLike, identity: dict[str, Any],
                 say: Callable[[str], None] | None = None) -> None:
        self.path = Path(path)
        self.identity = dict(identity)
        self.rows: list[dict] = []
        self.keys: set[tuple[int, int, int]] = set()
        self.dropped_bytes = 0
        folder = self.path.parent if str(self.path.parent) else Path(".")
        if self.path.exists() and not self.path.is_file():
            raise PpgpError(f"{self.path} is not a file: pick another -o")
        created = not self.path.exists()
        try:
            folder.mkdir(parents=True, exist_ok=True)
            self._fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o666)
        except OSError as err:
            raise PpgpError(f"cannot open the trial log {self.path}: {err.strerror}; pick "
                            "another -o") from None
        try:
            self._lock()
            if created:
                _fsync_folder(folder)
            self._load(say)
        except BaseException:
            os.close(self._fd)
            self._fd = -1
            raise

    # ------------------------------------------------------------------ opening

    def _lock(self) -> None:
        if fcntl is None:
            return
        try:
            fcntl.flock(self._fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            raise PpgpError(f"{self.path} is being written by another ppgp simulate (it is "
                            "locked): wait for that run to finish, or pick another -o") from None

    def _read_all(self) -> bytes:
        os.lseek(self._fd, 0, os.SEEK_SET)
        chunks = []
        while True:
            chunk = os.read(self._fd, 1 << 20)
            if not chunk:
                return b"".join(chunks)
            chunks.append(chunk)

    def _load(self, say) -> None:
        data = self._read_all()
        lines = data.split(b"\n")
        tail = lines.pop()  # bytes after the last newline: b"" when the file ends cleanly
        good = len(data) - len(tail)
        parsed: list[tuple[int, dict]] = []
        offset = 0
        for number, line in enumerate(lines, start=1):
            start, offset = offset, offset + len(line) + 1
            if not line.strip():
                continue
            try:
                parsed.append((number, decode_row(line)))
            except ValueError as err:
                if number == len(lines) and not tail:  # the last line: a torn write
                    good = start
                    break
                raise PpgpError(
                    f"line {number} of {self.path} is not a JSON trial row ({err}); it was not "
                    "written by ppgp simulate: pick another -o or delete the file") from None
        if good < len(data):
            self.dropped_bytes = len(data) - good
            os.ftruncate(self._fd, good)
            os.fsync(self._fd)
            if say is not None:
                say(f"{self.path}: dropped a torn last line ({self.dropped_bytes} bytes) left "
                    "by an interrupted run")
        for number, row in parsed:
            self._admit(number, row)
        os.lseek(self._fd, 0, os.SEEK_END)

    def _admit(self, number: int, row: dict) -> None:
        where = f"line {number} of {self.path}"
        if row.get("format") != FORMAT:
            raise PpgpError(f"{where} is not a {FORMAT} row (format {_show(row.get('format'))}):"
                            " pick another -o or delete the file")
        for name, value in self.identity.items():
            if row.get(name) != value:
                label = IDENTITY_LABELS.get(name, name)
                raise PpgpError(
                    f"{self.path} holds trials recorded for another {label} "
                    f"({_show(row.get(name))} there, {_show(value)} now, {where}): rerun with the "
                    "same part, grasps and options to resume, or pick another -o, or delete the "
                    "file to start over")
        key = trial_key(row)
        if not all(_is_index(k) for k in key):
            raise PpgpError(f"{where} has no valid pose_id, grasp_id and repeat: pick another -o "
                            "or delete the file")
        if key in self.keys:
            raise PpgpError(f"{where} records trial (pose {key[0]}, grasp {key[1]}, repeat "
                            f"{key[2]}) a second time: pick another -o or delete the file")
        self.keys.add(key)
        self.rows.append(row)

    # ------------------------------------------------------------------ writing

    def append(self, row: dict) -> None:
        """Record one row: written in one piece, flushed and fsynced before returning.

        Raises ValueError for a row already recorded (a bug in the caller).
        """
        if self._fd < 0:
            raise ValueError("the trial log is closed")
        key = trial_key(row)
        if key in self.keys:
            raise ValueError(f"trial {key} is already in {self.path}")
        data = memoryview(encode_row(row))
        while data:
            written = os.write(self._fd, data)
            data = data[written:]
        os.fsync(self._fd)
        self.keys.add(key)
        self.rows.append(row)

    def close(self) -> None:
        if self._fd >= 0:
            os.close(self._fd)  # also releases the lock
            self._fd = -1

    def __enter__(self) -> TrialLog:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:  # pragma: no cover
            pass


def read_rows(path: str | os.PathLike) -> list[dict]:
    """Every complete row of a trial log (a torn last line is ignored, nothing is changed)."""
    data = Path(path).read_bytes()
    lines = data.split(b"\n")[:-1]
    rows = []
    for number, line in enumerate(lines, start=1):
        if not line.strip():
            continue
        try:
            rows.append(decode_row(line))
        except ValueError:
            if number != len(lines):
                raise
    return rows


def _fsync_folder(folder: Path) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:  # pragma: no cover (e.g. Windows)
        return
    try:
        os.fsync(fd)
    except OSError:  # pragma: no cover
        pass
    finally:
        os.close(fd)

