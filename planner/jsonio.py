"""Deterministic, atomic JSON output.

All ppgp JSON files carry ``"format": "ppgp.<kind>/<version>"``. Numbers are written with
Python's shortest round-trip repr, keys in insertion order, so the same data gives the same
bytes. A write goes to a temporary file in the target folder and is renamed over the target, so
a reader never sees a half-written file.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np


def to_jsonable(obj: Any) -> Any:
    """Convert numpy arrays and scalars (recursively) into plain Python values."""
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.floating):
        return float(obj)
    if isinstance(obj, float):
        if not np.isfinite(obj):
            raise ValueError(f"refusing to write a non-finite number ({obj}) to JSON")
        return obj + 0.0  # -0.0 -> 0.0
    return obj


def _is_flat(value: Any) -> bool:
    """A list of scalars, or of lists of scalars (vectors and matrices): written on one line."""
    if not isinstance(value, list):
        return False
    return all(
        not isinstance(v, (dict, list)) or (isinstance(v, list) and not any(isinstance(w, (dict, list)) for w in v))
        for v in value
    )


def _encode(value: Any, depth: int) -> str:
    pad = " " * depth
    if isinstance(value, dict):
        if not value:
            return "{}"
        items = [f'{pad} {json.dumps(k)}: {_encode(v, depth + 1)}' for k, v in value.items()]
        return "{\n" + ",\n".join(items) + f"\n{pad}}}"
    if isinstance(value, list) and value and not _is_flat(value):
        items = [f"{pad} {_encode(v, depth + 1)}" for v in value]
        return "[\n" + ",\n".join(items) + f"\n{pad}]"
    return json.dumps(value, allow_nan=False, separators=(", ", ": "))


def dumps(obj: Any) -> str:
    """Serialise ``obj`` to the canonical ppgp JSON text, newline-terminated.

    Objects and lists of objects are indented one space per level; vectors and matrices (lists
    of numbers, or of lists of numbers) stay on one line.
    """
    return _encode(to_jsonable(obj), 0) + "\n"


def current_umask() -> int:
    """This process's file mode creation mask (read by setting it and putting it back)."""
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_bytes_atomic(path: str | os.PathLike, data: bytes, mode: int | None = None) -> None:
    """Write ``data`` to ``path`` atomically (temporary file in the same folder, flushed to disk,
    then renamed), with ``mode`` (default: the mode a plain ``open`` would give, 0644 under
    umask 022; a secret gets 0o600, which the file has from its first byte); missing folders
    are made."""
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    folder.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=folder)
    try:
        # mkstemp makes 0600; outputs get the usual mode
        os.chmod(tmp, 0o666 & ~current_umask() if mode is None else mode)
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def write_json_atomic(path: str | os.PathLike, obj: Any) -> None:
    """Write ``obj`` as canonical ppgp JSON to ``path`` atomically."""
    write_bytes_atomic(path, dumps(obj).encode("utf-8"))


def _reject_constant(name: str):
    raise ValueError(f"{name} is not a number JSON allows")


def loads_strict(data: str | bytes) -> Any:
    """``json.loads`` that refuses NaN and Infinity (Python's json accepts them, JSON does not);
    bytes are decoded as UTF-8. Raises ValueError (UnicodeDecodeError is one) on bad input."""
    text = data.decode("utf-8") if isinstance(data, bytes) else data
    return json.loads(text, parse_constant=_reject_constant)
