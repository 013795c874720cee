"""One writer per output folder: a lock file with the owner's process id.

A run that writes a folder (``boidlab train``, ``sweep``, ``reproduce``) claims it for
as long as it runs: a second run aimed at the same folder is refused with one sentence
naming the first, instead of both leaving a mix of their files. A lock whose process is
gone (killed with ``kill -9``, or a machine that rebooted) is stale and taken over, and
the temporary files such a run left half-written (see :mod:`boidlab.io.atomic`) are
removed. A folder the run created and left empty, because it stopped with an error, is
removed too.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import socket
from collections.abc import Iterator
from pathlib import Path

from boidlab.core.errors import BoidlabError
from boidlab.io.atomic import TEMPORARY, ensure_writable_folder, os_reason

LOCK_NAME = ".boidlab.lock"


@contextlib.contextmanager
def claim_folder(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Create ``path`` if needed, hold its lock while the body runs, and yield it.

    A folder that cannot be written, or that another live boidlab process holds, is
    a BoidlabError naming it; on the way out the lock is released, and a folder this
    call created is removed if the body raised and left nothing in it.
    """
    folder = Path(path)
    created = not folder.exists()
    ensure_writable_folder(folder)
    lock = folder / LOCK_NAME
    _take(lock, folder)
    ok = False
    try:
        remove_orphans(folder)
        yield folder
        ok = True
    finally:
        with contextlib.suppress(OSError):
            lock.unlink()
        if not ok and created:
            with contextlib.suppress(OSError):
                folder.rmdir()  # only if empty


def _take(lock: Path, folder: Path) -> None:
    """Create ``lock`` holding this process's id; take over a stale one."""
    me = json.dumps({"pid": os.getpid(), "host": socket.gethostname()})
    for _ in range(2):
        try:
            fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            owner = _owner(lock)
            if owner is not None:
                raise BoidlabError(
                    f"output folder {str(folder)!r} is in use by another boidlab run "
                    f"({owner}); wait for it to finish or give another output folder "
                    f"(if no such run is going on, remove {str(lock)!r})"
                ) from None
            with contextlib.suppress(FileNotFoundError):
                lock.unlink()  # stale: its process is gone
            continue
        except OSError as exc:
            raise BoidlabError(
                f"cannot write to folder {str(folder)!r}: {os_reason(exc)}"
            ) from None
        try:
            os.write(fd, me.encode())
        finally:
            os.close(fd)
        return
    raise BoidlabError(f"output folder {str(folder)!r} is being claimed by another boidlab run")


def _owner(lock: Path) -> str | None:
    """Who holds ``lock``, in words, if that process is alive; None if the lock is stale."""
    try:
        data = json.loads(lock.read_text())
        pid, host = int(data["pid"]), str(data["host"])
    except FileNotFoundError:
        return None
    except (OSError, ValueError, KeyError, TypeError):
        return None  # unreadable: a writer that died before it wrote its id
    if host != socket.gethostname():
        return f"process {pid} on {host}"
    if pid == os.getpid():
        return f"this process, {pid}"
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return None
    except PermissionError:
        pass  # alive, another user's
    return f"process {pid}"


_ORPHAN = re.compile(r"^\..+\.[A-Za-z0-9_]{8}" + re.escape(TEMPORARY))


def remove_orphans(folder: Path) -> int:
    """Remove the temporary files a killed writer left anywhere under ``folder`` (which
    the caller holds); return how many."""
    removed = 0
    for root, _, names in os.walk(folder):
        for name in names:
            if _ORPHAN.match(name):
                with contextlib.suppress(OSError):
                    os.unlink(os.path.join(root, name))
                    removed += 1
    return removed
