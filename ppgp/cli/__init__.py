"""The ``ppgp`` command-line interface (entry point :func:`main`).

Each subcommand lives in its own module, imported only when it runs (see ``app.COMMANDS``).
"""

from ppgp.cli.app import main

__all__ = ["main"]
