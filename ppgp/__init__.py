"""ppgp: privacy-preserving grasp planning with a physics check.

The public face of the three layers (``grippers`` <- ``planner`` <- ``sim``), which stay where
they are; the command-line interface is :mod:`ppgp.cli`.
"""

from planner import __version__

__all__ = ["__version__"]
