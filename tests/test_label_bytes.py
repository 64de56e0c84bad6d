"""A labels file is the same bytes on every machine: gamma does not depend on the BLAS kernel.

OpenBLAS picks its kernels for the CPU (FMA or not, AVX-512 or AVX2), so rotating a part into
its part frame gives vertices that differ in the last bits between machines. Face areas taken
from those vertices moved the last digit of gamma (campaigns/make_labels.sh --check failed on
an AVX2 machine for files made on an AVX-512 one); gamma is now summed exactly from the
file-frame areas. ``OPENBLAS_CORETYPE=Nehalem`` forces SSE kernels without FMA, a machine
unlike this one, in a subprocess.
"""

from __future__ import annotations

import os
import subprocess
import sys

from tests.conftest import REPO

SCRIPT = """
from planner.jsonio import dumps
from planner.owner.labels import labels_document, make_labels
from planner.owner.part import load_part
for name in ("flange", "connector", "valve_body"):
    part = load_part("builtin:" + name)
    for feature in sorted(part.features):
        labels = make_labels(part, [{"kind": "feature", "name": feature}])
        print(dumps(labels_document(part, labels)).replace("\\n", " "))
"""


def _documents(**env: str) -> list[str]:
    result = subprocess.run([sys.executable, "-c", SCRIPT], cwd=REPO, capture_output=True,
                            text=True, env={**os.environ, **env}, check=True)
    return result.stdout.splitlines()


def test_labels_documents_do_not_depend_on_the_blas_kernel():
    here = _documents()
    assert len(here) >= 5 and all('"gamma"' in line for line in here)
    assert _documents(OPENBLAS_CORETYPE="Nehalem") == here
