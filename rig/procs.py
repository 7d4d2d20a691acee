"""``gcs`` subprocesses for rigs: the command line, the bundled vehicle started, any process stopped.

Commands run the repository's own gcs (``python -m gcs.cli.main`` from the repository's root, ``REPO``),
not whichever one is installed elsewhere.
"""

from __future__ import annotations

import contextlib
import signal
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
MISSIONS = REPO / "missions"


def gcs_command(*args: object) -> list[str]:
    """``gcs ARGS...`` as this interpreter runs it: ``[python, -m, gcs.cli.main, ARGS...]``."""
    return [sys.executable, "-m", "gcs.cli.main", *map(str, args)]


def start_sim(
    instance: int,
    *,
    speed: float | None = 1.0,
    record: Path | None = None,
    extra: Sequence[str] = (),
    cwd: Path = REPO,
) -> subprocess.Popen[bytes]:
    """``gcs sim --instance INSTANCE [--speed SPEED] [--record RECORD] EXTRA...``, quiet (no stdin, output
    discarded). ``speed`` None leaves gcs sim's own default. Stop it with :func:`stop`."""
    args: list[object] = ["sim", "--instance", instance]
    if speed is not None:
        args += ["--speed", f"{speed:g}"]
    if record is not None:
        args += ["--record", record]
    return subprocess.Popen(gcs_command(*args, *extra), cwd=cwd, stdin=subprocess.DEVNULL,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip


def stop(*procs: subprocess.Popen[Any] | None, timeout_s: float = 15.0) -> None:
    """Stop each process still running: SIGTERM, up to ``timeout_s`` for it to exit, then SIGKILL; then
    close its pipes. ``None`` (a process never started) and processes already ended are fine: safe in a
    ``finally``, and safe to call twice."""
    for proc in procs:
        if proc is None:
            continue
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
            try:
                proc.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=5)
        for stream in (proc.stdin, proc.stdout, proc.stderr):
            if stream is not None:
                with contextlib.suppress(OSError):
                    stream.close()
