"""Files that appear whole or not at all: written beside their path, synced to disk, renamed into place.

One writer for every output gcs makes (plots, CSV, layouts, repaired and merged logs); the caller's error
type says whose output it is (``OutputError`` of the CLI, ``LogError`` of the log tools).
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from pathlib import Path


def write_atomic(
    path: str | Path, write: Callable[[Path], object], error: Callable[[str], Exception]
) -> None:
    """Call ``write(tmp)`` on a temporary file beside ``path``, sync it, then rename it to ``path``; on any
    failure nothing is left behind and ``error(message)`` is raised (the message names the path)."""
    target = Path(path)
    parent = target.parent if str(target.parent) else Path(".")
    if not parent.is_dir():
        raise error(f"{target}: cannot write: folder {parent} does not exist")
    try:
        fd, tmp_name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=parent)
    except OSError as exc:
        raise error(f"{target}: cannot write: {exc.strerror or exc}") from None
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        write(tmp)
        with tmp.open("rb+") as f:
            os.fsync(f.fileno())
        os.chmod(tmp, 0o666 & ~_umask())  # a temporary file is 0600: the output gets the usual permissions
        os.replace(tmp, target)
    except OSError as exc:
        raise error(f"{target}: cannot write: {exc.strerror or exc}") from None
    finally:
        tmp.unlink(missing_ok=True)


def _umask() -> int:
    """The process's umask, read without changing it (Linux ``/proc``), else by setting it back at once."""
    try:
        with open("/proc/self/status", encoding="ascii") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask
