"""``ppgp serve``: the planning service over HTTP (planner.service.http), and its tokens."""

from __future__ import annotations

from pathlib import Path

import click

from planner.validate import check_int, pool_size
from ppgp.cli.app import say

DEFAULT_PORT = 8700


@click.command("serve")
@click.option("--host", default="127.0.0.1", show_default=True,
              help="Address to listen on (loopback; behind a TLS reverse proxy for other "
                   "machines, docs/service.md).")
@click.option("--port", type=int, default=DEFAULT_PORT, show_default=True,
              help="TCP port (0: a free one, printed at start).")
@click.option("--data", "data", type=click.Path(file_okay=False), default=None,
              help="Folder of the job table, packages and results (kept across restarts).")
@click.option("--tokens", "tokens_file", type=click.Path(dir_okay=False), default=None,
              help="Tokens file (hashed bearer tokens)  [default: DATA/tokens.json].")
@click.option("--workers", type=int, default=1, show_default=True,
              help="Jobs planned at once, one process each (at most one per CPU).")
@click.option("--max-upload", type=int, default=64 * 1024 * 1024, show_default=True,
              help="Largest request body accepted (bytes); larger ones get 413.")
@click.option("--max-jobs-per-token", type=int, default=16, show_default=True,
              help="Jobs one token may have queued or running; more get 429.")
@click.option("--max-jobs", type=int, default=256, show_default=True,
              help="Jobs queued or running in all; more get 503.")
@click.option("--add-token", metavar="NAME", default=None,
              help="Add a token named NAME to the tokens file, print it once, and exit.")
@click.option("--revoke-token", metavar="NAME", default=None,
              help="Remove the token named NAME from the tokens file, and exit.")
def serve_command(host, port, data, tokens_file, workers, max_upload, max_jobs_per_token,
                  max_jobs, add_token, revoke_token):
    """Serve grasp planning over HTTP: clients upload a package (ppgp plan --service URL),
    the service plans it in worker processes and keeps jobs and results in DATA.

    Every request but GET /v1/health needs a bearer token: make one with --add-token NAME.
    """
    if data is None and tokens_file is None:
        raise click.UsageError("give --data DIR (and --tokens FILE to keep tokens elsewhere)")
    tokens_file = Path(tokens_file) if tokens_file is not None else Path(data) / "tokens.json"
    if add_token is not None or revoke_token is not None:
        from planner.service.http.tokens import add_token as add, revoke_token as revoke

        if add_token is not None and revoke_token is not None:
            raise click.UsageError("give --add-token or --revoke-token, not both")
        if revoke_token is not None:
            revoke(tokens_file, revoke_token)
            say(f"token {revoke_token!r} removed from {tokens_file}")
            return
        token = add(tokens_file, add_token)
        click.echo(token)
        say(f"token {add_token!r} added to {tokens_file} (stored hashed): it is shown this once, "
            "keep it in a file only you can read")
        return
    if data is None:
        raise click.UsageError("give --data DIR to serve")
    if not 0 <= port <= 65535:
        raise click.BadParameter(f"{port} is not a TCP port (0 to 65535)", param_hint="--port")
    from planner.service.http.app import Limits
    from planner.service.http.server import serve

    limits = Limits(
        max_upload=check_int(max_upload, "--max-upload", "the largest body in bytes", low=1),
        per_token=check_int(max_jobs_per_token, "--max-jobs-per-token", "a job count", low=1),
        total=check_int(max_jobs, "--max-jobs", "a job count", low=1),
        workers=pool_size(workers, workers))
    serve(data, tokens_file, host, port, limits, say)
