"""Keep freed memory at hand for the next step (glibc's malloc).

A step of a large flock allocates and frees a few megabytes of arrays. By
default glibc hands the top of its heap back to the system at each free, and
the next step faults every page in again, zeroed by the kernel: at 65536 birds
that is about a fifth of a Reynolds step. :func:`keep_headroom` asks malloc to
keep some free memory at the top of the heap instead (``M_TOP_PAD``); the
command line (``boidlab ...``, ``boidlab bench``) and its worker processes call
it, and a program using boidlab as a library may call it too. Elsewhere than
glibc it does nothing.
"""

from __future__ import annotations

import ctypes
import sys

M_TOP_PAD = -2
"""glibc's mallopt parameter: how much free memory to keep when the heap shrinks."""

HEADROOM_MB = 64
"""What the command line keeps: the scratch of a few steps of 65536 birds."""

_KEPT: int | None = None


def keep_headroom(megabytes: int = HEADROOM_MB) -> bool:
    """Keep ``megabytes`` of freed memory at the top of the heap; True where malloc
    took the setting (glibc on Linux), False elsewhere (nothing changed)."""
    global _KEPT
    if megabytes < 0:
        raise ValueError(f"megabytes must be at least 0, not {megabytes}")
    if not sys.platform.startswith("linux"):
        return False
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
    mallopt.restype = ctypes.c_int
    if mallopt(M_TOP_PAD, megabytes << 20) != 1:
        return False
    _KEPT = megabytes
    return True


def headroom() -> int | None:
    """The megabytes :func:`keep_headroom` set in this process, or None."""
    return _KEPT
