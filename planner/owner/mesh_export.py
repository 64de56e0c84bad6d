"""Writing a masked part as a mesh file in the input file's frame and units (owner side).

``ppgp mask --export-mesh PATH`` uses it so the masked part overlays the original in any
viewer. The formats are the ones :func:`planner.owner.part.load_part` reads
(:data:`planner.owner.part.SUFFIXES`); :func:`check_export_path` refuses any other suffix before
any work is done.
"""

from __future__ import annotations

from pathlib import Path

import trimesh

from planner.errors import PpgpError
from planner.owner.masking import MaskedPart
from planner.owner.part import SUFFIXES, Part


def check_export_path(path: str | Path) -> str:
    """The trimesh file type of ``path`` (its suffix), or PpgpError if ppgp cannot write it."""
    suffix = Path(path).suffix.lower()
    if suffix not in SUFFIXES:
        raise PpgpError(
            f"cannot export a mesh as {Path(path).suffix or '(no suffix)'!r} ({path}): "
            f"name the file with one of {', '.join(SUFFIXES)}"
        )
    return suffix[1:]


def masked_mesh_bytes(part: Part, masked: MaskedPart, path: str | Path) -> bytes:
    """The masked mesh of ``part`` in the file frame and units, encoded for ``path``'s suffix.

    part : the part that was masked (its T_file_part and scale_to_m place the mesh)
    masked : (V, 3) vertices in metres, part frame, and (F, 3) faces (planner.owner.masking)
    """
    mesh = trimesh.Trimesh(part.to_file_frame(masked.vertices), masked.faces, process=False)
    data = trimesh.exchange.export.export_mesh(mesh, None, file_type=check_export_path(path))
    return data.encode("utf-8") if isinstance(data, str) else data  # OBJ and OFF are text
