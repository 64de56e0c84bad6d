"""Bearer tokens of the planning service, stored hashed in a tokens file.

The tokens file (format ``ppgp.tokens/1``, mode 0600) is JSON: ``{"format", "tokens": [{"name",
"sha256", "created"}]}``. A token is ``ppgp_`` and 43 URL-safe characters (256 random bits);
the file holds only its SHA-256, so a stolen file lets no one in. (256 random bits need no salt
or slow hash: no dictionary reaches them.) :func:`add_token` prints nothing and returns the
token: ``ppgp serve --add-token NAME`` shows it once. A token's NAME owns the jobs submitted
with it: a new token under a revoked token's name sees that name's jobs.

:class:`TokenBook` answers "whose token is this?" and reads the file again when it changes,
so tokens added or revoked while the server runs take effect at the next request.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import secrets
import threading
import time
from pathlib import Path

from planner.errors import PpgpError
from planner.jsonio import dumps, write_bytes_atomic

FORMAT = "ppgp.tokens/1"
PREFIX = "ppgp_"
NAME_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,63}")


def token_sha256(token: str) -> str:
    """SHA-256 (hex) of a token's UTF-8 bytes, as the tokens file stores it."""
    return hashlib.sha256(token.encode("utf-8")).hexdigest()


def read_tokens(path: str | os.PathLike) -> list[dict]:
    """The token records of a tokens file ([] if it does not exist); PpgpError if damaged."""
    path = Path(path)
    if not path.exists():
        return []
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as err:
        raise PpgpError(f"tokens file {path} cannot be read: "
                        f"{' '.join(str(err).split())}") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT or not isinstance(
            doc.get("tokens"), list):
        raise PpgpError(f"tokens file {path} is not a {FORMAT} file")
    for record in doc["tokens"]:
        if not (isinstance(record, dict) and isinstance(record.get("name"), str)
                and isinstance(record.get("sha256"), str)):
            raise PpgpError(f"tokens file {path}: a token needs a name and a sha256")
    return doc["tokens"]


def _write(path: Path, records: list[dict]) -> None:
    write_bytes_atomic(path, dumps({"format": FORMAT, "tokens": records}).encode("utf-8"),
                       mode=0o600)


def add_token(path: str | os.PathLike, name: str) -> str:
    """Add a new token named ``name`` to the tokens file (made if missing) and return it;
    PpgpError if the name is malformed or taken."""
    path = Path(path)
    if not isinstance(name, str) or not NAME_PATTERN.fullmatch(name):
        raise PpgpError(f"token name {name!r}: give 1 to 64 letters, digits, '_', '.' or '-', "
                        "starting with a letter or digit")
    records = read_tokens(path)
    if any(r["name"] == name for r in records):
        raise PpgpError(f"a token named {name!r} exists in {path}: revoke it first "
                        "(--revoke-token), or choose another name")
    token = PREFIX + secrets.token_urlsafe(32)
    created = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    _write(path, records + [{"name": name, "sha256": token_sha256(token), "created": created}])
    return token


def revoke_token(path: str | os.PathLike, name: str) -> None:
    """Remove the token named ``name`` from the tokens file; PpgpError if there is none."""
    path = Path(path)
    records = read_tokens(path)
    if not any(r["name"] == name for r in records):
        raise PpgpError(f"no token named {name!r} in {path}")
    _write(path, [r for r in records if r["name"] != name])


class TokenBook:
    """The tokens of one tokens file, read again when the file changes."""

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = Path(path)
        self._lock = threading.Lock()
        self._stamp: tuple | None = None
        self._by_hash: dict[str, str] = {}
        self._load()

    def _load(self) -> None:
        try:
            stat = self.path.stat()
            stamp = (stat.st_mtime_ns, stat.st_size, stat.st_ino)
        except FileNotFoundError:
            stamp = None
        if stamp != self._stamp:
            self._by_hash = {r["sha256"]: r["name"] for r in read_tokens(self.path)}
            self._stamp = stamp

    def __len__(self) -> int:
        return len(self._by_hash)

    def owner(self, token: str) -> str | None:
        """The name of ``token``, or None if it is not in the file. A tokens file damaged
        while the server runs leaves the tokens read before in force."""
        with self._lock:
            try:
                self._load()
            except PpgpError:
                pass
            return self._by_hash.get(token_sha256(token))
