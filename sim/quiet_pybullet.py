"""Import pybullet without its banner.

pybullet prints ``pybullet build time: ...`` from C when it is first imported, in every
process (every simulation worker too), on stdout or stderr depending on the build; ppgp keeps
stdout for results and stderr for messages the user needs, and the banner is neither.
:data:`p` is the pybullet module, imported with the C stdout and stderr pointed at the null
device and flushed before they are restored (an import error is still raised as usual).
"""

from __future__ import annotations

import ctypes
import os
import sys


def _import_quietly():
    sys.stdout.flush()
    sys.stderr.flush()
    saved = (os.dup(1), os.dup(2))
    null = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(null, 1)
        os.dup2(null, 2)
        import pybullet

        ctypes.CDLL(None).fflush(None)  # the banner may sit in C's stdio buffer until flushed
    finally:
        for fd, copy in zip((1, 2), saved):
            os.dup2(copy, fd)
            os.close(copy)
        os.close(null)
    return pybullet


p = _import_quietly()
