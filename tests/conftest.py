"""Shared test fixtures: where the real part meshes are, and their manifest."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED_PARTS = REPO.parent / "shared" / "parts"


def read_manifest() -> list[dict[str, str]]:
    """Rows of ../shared/parts/MANIFEST.tsv (one dict per part, keys from the header)."""
    with open(SHARED_PARTS / "MANIFEST.tsv", newline="") as fh:
        return list(csv.DictReader(fh, delimiter="\t"))


MANIFEST = read_manifest()
SHARED_NAMES = [row["name"] for row in MANIFEST]


def shared_row(name: str) -> dict[str, str]:
    """The manifest row of one shared part."""
    return next(row for row in MANIFEST if row["name"] == name)


def shared_path(name: str) -> Path:
    """Path of one shared part's mesh file."""
    return SHARED_PARTS / shared_row(name)["file"]


@pytest.fixture(scope="session")
def shared_parts_dir() -> Path:
    return SHARED_PARTS


@pytest.fixture(scope="session")
def coacd_cache(tmp_path_factory) -> Path:
    """One coacd cache for the whole session: each part is decomposed once, never into the
    user's ~/.cache."""
    return tmp_path_factory.mktemp("coacd-cache")
