"""The ``ppgp`` command-line interface (entry point :func:`main`).

Each subcommand lives in its own module and registers itself on :data:`main` when imported.
"""

from sim.cli.app import main
from sim.cli import (  # noqa: F401  (registration)
    audit_cmd,
    demo_cmd,
    drop_cmd,
    evaluate_cmd,
    grippers_cmd,
    label_cmd,
    mask_cmd,
    parts_cmd,
    plan_cmd,
    poses_cmd,
    regress_cmd,
    simulate_cmd,
)

__all__ = ["main"]
