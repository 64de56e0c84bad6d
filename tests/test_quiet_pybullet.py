"""Importing the physics prints nothing: stdout is for results, stderr for messages."""

from __future__ import annotations

import subprocess
import sys

from tests.conftest import REPO


def test_importing_the_physics_prints_no_banner():
    out = subprocess.run([sys.executable, "-c", "import sim.trial, sim.drop; print('ready')"],
                         cwd=REPO, capture_output=True, text=True, check=True)
    assert out.stdout == "ready\n"
    assert "pybullet build time" not in out.stderr
    # the banner is really printed (and discarded): without the quiet import it shows
    loud = subprocess.run([sys.executable, "-c", "import pybullet"], cwd=REPO,
                          capture_output=True, text=True, check=True)
    assert "pybullet build time" in loud.stdout + loud.stderr
