"""The runs of a campaign as Dask futures, the rows into the table as they arrive.

:func:`execute` submits :func:`gcs.campaign.runner.fly_run` for every run not yet in the table, a window
of as many as the cluster has worker threads (so a Ctrl-C leaves at most one flight per worker to wait
for), and takes the rows with ``distributed.as_completed``; the table is written every ``flush_every``
rows or ``flush_s`` seconds and at the end. A run whose future fails (its worker died, no free instance)
is a row with the error, exit code 1. Ctrl-C: no more runs are started, the ones flying finish and are
kept (a second Ctrl-C: they are cancelled), the table is written.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gcs.campaign.runner import RunSpec, fly_run
from gcs.campaign.scenarios import param_columns
from gcs.campaign.table import ResultTable
from gcs.exitcode import ExitCode


@dataclass
class Tally:
    """How the campaign went: ``total`` runs, ``skipped`` (in the table already), ``done`` (flown now),
    ``failed`` (of those), ``executed`` (their ids), ``interrupted``."""

    total: int
    skipped: int
    started_s: float
    done: int = 0
    failed: int = 0
    executed: list[str] = field(default_factory=list)
    interrupted: bool = False

    def line(self, now_s: float) -> str:
        elapsed = now_s - self.started_s
        left = self.total - self.skipped - self.done
        eta = elapsed / self.done * left if self.done else math.nan
        from_table = f" ({self.skipped} from the table)" if self.skipped else ""
        return (f"campaign  {self.skipped + self.done}/{self.total} runs{from_table}, {self.failed} failed, "
                f"{_clock(elapsed)} elapsed, ETA {_clock(eta)}")  # fmt: skip


def _clock(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "--:--"
    s = round(seconds)
    return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}" if s >= 3600 else f"{s // 60:02d}:{s % 60:02d}"


def failed_row(run: RunSpec, error: BaseException | str) -> dict[str, Any]:
    """The row of a run that returned no row of its own."""
    text = error if isinstance(error, str) else f"{type(error).__name__}: {error}"
    return {"run_id": run.run_id, "mission": run.mission, "scenario": run.scenario.name, "seed": run.seed,
            **param_columns(run.scenario.params), "exit_code": int(ExitCode.FAILED), "error": text,
            "command": run.command()}  # fmt: skip


def execute(
    client: Any,
    runs: Sequence[RunSpec],
    table: ResultTable,
    *,
    status: Callable[[str], None] = lambda line: None,
    say: Callable[[str], None] = lambda line: None,
    now: Callable[[], float] = time.monotonic,
    flush_every: int = 5,
    flush_s: float = 10.0,
    lock_dir: Path | None = None,
) -> Tally:
    """Fly every run of ``runs`` not in ``table`` on ``client``'s cluster (module docstring)."""
    from distributed import as_completed

    todo = [r for r in runs if r.run_id not in table.ids]
    tally = Tally(total=len(runs), skipped=len(runs) - len(todo), started_s=now())
    queue: Iterator[RunSpec] = iter(todo)
    flying: dict[str, RunSpec] = {}  # future key -> run
    futures = as_completed()
    unwritten, written_s = 0, now()

    def submit() -> None:
        threads = max(1, sum(client.nthreads().values()))
        while len(flying) < threads:
            run = next(queue, None)
            if run is None:
                return
            key = f"gcs-campaign-{run.run_id}"
            flying[key] = run
            futures.add(client.submit(fly_run, run, lock_dir=lock_dir, key=key, pure=False))

    def take(future: Any) -> None:
        nonlocal unwritten, written_s
        run = flying.pop(future.key)
        if future.status == "finished":
            row = future.result()
        elif future.status == "cancelled":
            return
        else:
            row = failed_row(run, future.exception())
        table.add(row)
        tally.done += 1
        tally.failed += row["exit_code"] != ExitCode.OK
        tally.executed.append(run.run_id)
        unwritten += 1
        if unwritten >= flush_every or now() - written_s >= flush_s:
            table.write()
            unwritten, written_s = 0, now()
        status(tally.line(now()))

    status(tally.line(now()))
    try:
        try:
            submit()
            for future in futures:
                take(future)
                submit()
        except KeyboardInterrupt:
            tally.interrupted = True
            if flying:
                say(f"gcs campaign: interrupted: {len(flying)} run(s) in flight finish and are kept "
                    "(Ctrl-C again to leave them)")  # fmt: skip
            try:
                for future in futures:
                    take(future)
            except KeyboardInterrupt:
                for future in list(futures.futures):
                    future.cancel()
    finally:
        table.write()
    return tally
