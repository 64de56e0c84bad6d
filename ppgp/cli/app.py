"""The ``ppgp`` command group and its error handling.

Subcommands live in sibling modules (one per command or command family); :data:`COMMANDS`
names them and the group imports a command's module only when that command runs (or ``--help``
lists them), so ``ppgp plan`` loads the planning side and nothing of the owner's side or the
physics engine. While a command runs, the layers' INFO log records (a coacd decomposition
starting and ending, :mod:`sim.body`) are shown on stderr like the commands' own messages.
"""

from __future__ import annotations

import importlib
import logging
import sys

import click

from grippers.errors import GripperError
from planner import __version__
from planner.errors import PpgpError

USER_ERRORS = (PpgpError, GripperError)


def fail(message: str, status: int = 2) -> None:
    """Print a user error on one line of stderr and exit with ``status``."""
    click.echo(f"ppgp: error: {' '.join(str(message).split())}", err=True)
    sys.exit(status)


#: command name -> "module:attribute" of its click command, imported on first use
COMMANDS = {
    "audit": "ppgp.cli.audit_cmd:audit_command",
    "demo": "ppgp.cli.demo_cmd:demo_command",
    "drop": "ppgp.cli.drop_cmd:drop_command",
    "evaluate": "ppgp.cli.evaluate_cmd:evaluate_command",
    "grippers": "ppgp.cli.grippers_cmd:grippers_command",
    "inspect": "ppgp.cli.inspect_cmd:inspect_command",
    "label": "ppgp.cli.label_cmd:label_command",
    "mask": "ppgp.cli.mask_cmd:mask_command",
    "nested": "ppgp.cli.label_cmd:nested_command",
    "parts": "ppgp.cli.parts_cmd:parts_group",
    "plan": "ppgp.cli.plan_cmd:plan_command",
    "poses": "ppgp.cli.poses_cmd:poses_command",
    "regress": "ppgp.cli.regress_cmd:regress_command",
    "serve": "ppgp.cli.serve_cmd:serve_command",
    "simulate": "ppgp.cli.simulate_cmd:simulate_command",
}


LAYERS = ("grippers", "planner", "sim")
"""The packages whose INFO log records (e.g. sim.body's "decomposing ... with coacd") the
command line shows on stderr, through :func:`say`."""


class _SayHandler(logging.Handler):
    """A logging handler that shows each record's message with :func:`say`."""

    def emit(self, record: logging.LogRecord) -> None:
        say(record.getMessage())


def show_layer_logs() -> None:
    """Route the layers' INFO records to :func:`say` (once per process)."""
    for name in LAYERS:
        logger = logging.getLogger(name)
        if not any(isinstance(h, _SayHandler) for h in logger.handlers):
            logger.addHandler(_SayHandler())
            logger.setLevel(logging.INFO)


class PpgpGroup(click.Group):
    """A click group that turns user errors into one line on stderr and exit status 2.

    That covers ppgp's own errors (PpgpError, GripperError) and click's usage errors (a bad
    option value, a missing argument), which click would otherwise print with the usage text.
    """

    def main(self, args=None, prog_name=None, complete_var=None, standalone_mode=True, **extra):
        show_layer_logs()
        try:
            status = super().main(args, prog_name, complete_var, standalone_mode=False, **extra)
        except click.UsageError as err:
            where = f" (see '{err.ctx.command_path} --help')" if err.ctx else ""
            fail(f"{err.format_message()}{where}", err.exit_code)
        except click.ClickException as err:
            fail(err.format_message(), err.exit_code)
        except click.Abort:
            fail("aborted", 1)
        sys.exit(status if isinstance(status, int) else 0)

    def list_commands(self, ctx: click.Context) -> list[str]:
        return sorted(set(COMMANDS) | set(super().list_commands(ctx)))

    def get_command(self, ctx: click.Context, name: str) -> click.Command | None:
        if name not in COMMANDS:
            return super().get_command(ctx, name)
        module, attribute = COMMANDS[name].split(":")
        return getattr(importlib.import_module(module), attribute)

    def invoke(self, ctx: click.Context):
        try:
            return super().invoke(ctx)
        except USER_ERRORS as err:
            fail(str(err))


@click.group(cls=PpgpGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="ppgp")
def main() -> None:
    """Privacy-preserving grasp planning with a physics check.

    A part owner labels the proprietary zone of a part, masks it and uploads only the masked
    part with its stable poses; the planner returns robust parallel-jaw grasps; a headless
    PyBullet harness checks them on the true part.
    """


def say(message: str) -> None:
    """Print an informational message for the user on stderr (stdout stays for results)."""
    click.echo(f"ppgp: {message}", err=True)
