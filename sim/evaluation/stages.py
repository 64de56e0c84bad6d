"""Resumable evaluation stages: each stage's result is a JSON file keyed by its inputs.

A campaign is hours of work on big parts; a rerun into the same report folder redoes only
what is missing or stale. :class:`StageStore` keeps one file per (part, stage) in
``report/work/<part>/<stage>.json`` (``ppgp.stage/1``: ``format``, ``stage``, ``key`` (sha256
of the canonical JSON of the stage's inputs), ``seconds`` (how long computing it took, the one
value that differs between runs), ``result``). A stored result is reused when its key is the
key of the inputs now; otherwise it is computed again and replaces the file (written
atomically, so a killed run leaves either the old file or the new one).
"""

from __future__ import annotations

import hashlib
import json
import time
from pathlib import Path
from typing import Any, Callable

from planner.jsonio import dumps, write_json_atomic

FORMAT = "ppgp.stage/1"


def key_of(inputs: Any) -> str:
    """sha256 of the canonical JSON of ``inputs`` (numpy values allowed)."""
    return hashlib.sha256(dumps(inputs).encode()).hexdigest()


class StageStore:
    """Stage results of one part under ``folder`` (created on first write)."""

    def __init__(self, folder: str | Path) -> None:
        self.folder = Path(folder)
        self.seconds: dict[str, float] = {}
        """Seconds per stage name: computed now, or as recorded when reused."""

    def path(self, stage: str) -> Path:
        return self.folder / f"{stage}.json"

    def run(self, stage: str, inputs: Any, compute: Callable[[], Any]) -> Any:
        """The result of ``compute()`` for ``inputs``, reused from disk when stored for the
        same inputs. ``compute`` returns a JSON-ready value (numpy values allowed); the value
        returned is always the one read back from JSON, so reuse and compute agree."""
        key = key_of(inputs)
        stored = self._read(stage)
        if stored is not None and stored.get("key") == key:
            self.seconds[stage] = float(stored.get("seconds") or 0.0)
            return stored["result"]
        start = time.perf_counter()
        result = compute()
        seconds = round(time.perf_counter() - start, 3)
        doc = {"format": FORMAT, "stage": stage, "key": key, "seconds": seconds,
               "result": result}
        write_json_atomic(self.path(stage), doc)
        self.seconds[stage] = seconds
        return json.loads(dumps(result))

    def _read(self, stage: str) -> dict | None:
        try:
            doc = json.loads(self.path(stage).read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return None
        return doc if isinstance(doc, dict) and doc.get("format") == FORMAT else None
