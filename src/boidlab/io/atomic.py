"""Write files whole or not at all: to a temporary file beside the target, then rename."""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path

from boidlab.core.errors import BoidlabError

TEMPORARY = ".tmp"
"""What a temporary file's name has before the target's suffix: ``.NAME.XXXXXXXX.tmp.SUFFIX``
(:func:`boidlab.io.folders.remove_orphans` knows them by it)."""


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path in the target's folder; rename it onto ``path`` on success.

    If the body raises, the temporary file is removed and ``path`` is untouched.
    A folder that cannot be written, a folder where the file goes, and any OS error
    while writing (a full disk) are a BoidlabError naming the path.
    """
    target = Path(path)
    folder = target.parent
    if target.is_dir():
        raise BoidlabError(f"cannot write {str(target)!r}: it is a folder; name a file")
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, tmp_name = tempfile.mkstemp(
            prefix=f".{target.name}.", suffix=f"{TEMPORARY}{target.suffix}", dir=folder
        )
    except OSError as exc:
        raise BoidlabError(f"cannot write to folder {str(folder)!r}: {os_reason(exc)}") from None
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        yield tmp
        # mkstemp makes the file private (0600); give it the usual permissions.
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, target)
    except OSError as exc:
        raise BoidlabError(f"cannot write {str(target)!r}: {os_reason(exc)}") from None
    finally:
        with contextlib.suppress(OSError):
            tmp.unlink(missing_ok=True)


def os_reason(exc: OSError) -> str:
    """An OS error in words (its strerror; the message of one without)."""
    return exc.strerror or str(exc)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_text(path: str | os.PathLike[str], text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")


def copy_file(source: str | os.PathLike[str], path: str | os.PathLike[str]) -> None:
    """Copy ``source`` to ``path`` atomically (a copy cut short leaves ``path`` as it was)."""
    with atomic_path(path) as tmp:
        shutil.copyfile(source, tmp)


def ensure_writable_folder(path: str | os.PathLike[str]) -> Path:
    """Create ``path`` if needed and check a file can be written there; BoidlabError if not."""
    folder = Path(path)
    try:
        if folder.exists() and not folder.is_dir():
            raise BoidlabError(f"output folder {str(folder)!r} exists and is not a folder")
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as exc:
        raise BoidlabError(
            f"cannot write to output folder {str(folder)!r}: {os_reason(exc)}"
        ) from None
    return folder
