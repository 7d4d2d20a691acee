"""Writing result files atomically: a file appears whole or not at all."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from gcs.errors import GcsError
from gcs.exitcode import ExitCode


class OutputError(GcsError):
    """An output file could not be written (directory missing, no permission, disk full...)."""

    exit_code = ExitCode.FAILED


def write_atomic(path: str | Path, write: Callable[[Path], object]) -> None:
    """Call ``write(tmp)`` on a temporary file beside ``path``, then rename it into place (gcs.atomic)."""
    from gcs.atomic import write_atomic as atomic

    atomic(path, write, OutputError)


def write_text_atomic(path: str | Path, text: str) -> None:
    write_atomic(path, lambda tmp: tmp.write_text(text, encoding="utf-8"))
