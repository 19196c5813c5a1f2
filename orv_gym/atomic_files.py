"""Atomic file writes: the one helper every writer in the package uses.

A file written through :func:`atomic_save` is either complete under its final
name or absent: the content goes to a temporary file in the same folder
(so the final rename never crosses file systems), is flushed to disk with
``fsync``, gets the usual permissions (0666 less the umask; ``mkstemp`` makes
it private) and is moved onto the final name with ``os.replace``. A failure
removes the temporary file and re-raises.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _fsync_folder(folder: Path) -> None:
    """Make the rename itself durable where the platform can (POSIX); best effort."""
    if not hasattr(os, "O_DIRECTORY"):
        return
    with contextlib.suppress(OSError):
        fd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def atomic_save(path: str | Path, write: Callable[[str], Any]) -> Path:
    """Run ``write(temporary_path)``, then move the result onto ``path``; returns ``path``.

    The temporary name ends with ``path``'s suffix, so writers that pick the
    format from the name (matplotlib) or append a suffix unless it is there
    (SB3's ``.zip``) write exactly that file.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=f".tmp{path.suffix}")
    os.close(fd)
    try:
        write(tmp)
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    _fsync_folder(path.parent)
    return path


def atomic_write_text(path: str | Path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    return atomic_save(path, lambda tmp: Path(tmp).write_text(text, encoding="utf-8"))


def save_figure(fig: Any, path: str | Path, dpi: int = 110) -> Path:
    """Write a matplotlib figure to ``path`` atomically (the format from the suffix)."""
    return atomic_save(path, lambda tmp: fig.savefig(tmp, dpi=dpi))
