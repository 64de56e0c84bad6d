"""``python -m ppgp``: the command-line interface."""

from ppgp.cli import main

main(prog_name="ppgp")
