"""A flight's log files: where they go, checked before anything starts, and the recorder behind the flight.

A flight writes its log (``gcs.recorder``) and, with the bundled vehicle, the vehicle's own beside it
(``<log>-vehicle.mcap``). Both paths are checked — and the room for the flight's size — before the vehicle
is started or connected to (:func:`check_logs`): an unusable path is a ``RecorderError`` (exit 1) and
nothing is left behind. In flight, :class:`FlightLog` turns the first failed write into an abort.
"""

from __future__ import annotations

import datetime as dt
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from gcs.exitcode import ExitCode

if TYPE_CHECKING:
    from gcs.recorder import Recorder

LOG_BYTES_PER_S = 120_000  # both logs of a 100 Hz flight together (about 110 kB/s measured), per second
LOG_EXTRA_S = 60.0  # beyond the trajectory: takeoff, transfer, final hold, landing


@dataclass(frozen=True)
class LogFolder:
    """A new log in ``path``, named ``<UTC time>-<mission>.mcap``; the folder is made if it is missing
    (``gcs fly`` without ``--log``: ``flights/``)."""

    path: Path = Path("flights")

    def new_log(self, mission_name: str) -> Path:
        stamp = dt.datetime.now(tz=dt.UTC).strftime("%Y%m%dT%H%M%SZ")
        return Path(self.path) / f"{stamp}-{mission_name}.mcap"


def vehicle_log_path(log_path: Path) -> Path:
    """The bundled vehicle's log beside the flight's: ``flight.mcap`` → ``flight-vehicle.mcap``."""
    return log_path.with_name(log_path.stem + "-vehicle.mcap")


def log_bytes_needed(duration_s: float, rate_hz: float) -> int:
    """Room asked for both logs of a flight of this trajectory duration: twice the measured rate."""
    return int(2 * LOG_BYTES_PER_S * (duration_s + LOG_EXTRA_S) * max(1.0, rate_hz / 100.0))


def check_logs(
    log_path: Path | None, *, make_folder: bool, vehicle_log: Path | None, need_bytes: int
) -> None:
    """Refuse an unusable log path before anything starts or connects (``RecorderError``, exit 1): nothing
    is left behind. ``make_folder``: the log's folder is created (a :class:`LogFolder`); otherwise it must
    exist."""
    from gcs.recorder.writer import RecorderError, check_log_path

    if log_path is not None:
        if make_folder and not log_path.parent.exists():
            try:
                log_path.parent.mkdir(parents=True)
            except OSError as exc:
                why = exc.strerror or exc
                raise RecorderError(f"{log_path}: cannot create {log_path.parent}: {why}") from None
        check_log_path(log_path, need_bytes=need_bytes)
    if vehicle_log is not None:
        check_log_path(vehicle_log)


class FlightLog:
    """The recorder behind the flight's callbacks (none: nothing is written). The first failed write (disk
    full, ...) aborts the flight once — hold, then land, ``ExitCode.LOG_FAILED`` — and later writes are
    dropped, so the landing is not disturbed by the log; :meth:`note` (events after the flight) never
    aborts."""

    def __init__(self, rec: Recorder | None) -> None:
        self.rec = rec
        self.failed: Exception | None = None

    def write(self, topic: str, schema: str, msg: dict[str, Any]) -> None:
        from gcs.offboard.flight import FlightAborted

        if self._write(topic, schema, msg):
            return
        raise FlightAborted(f"{self.failed}; holding, then landing", ExitCode.LOG_FAILED)

    def note(self, topic: str, schema: str, msg: dict[str, Any]) -> None:
        self._write(topic, schema, msg)

    def close(self) -> None:
        """Finish the file; a failure is kept in :attr:`failed` (the file is repairable up to it)."""
        from gcs.errors import GcsError

        if self.rec is None:
            return
        try:
            self.rec.close()
        except GcsError as exc:
            self.failed = self.failed or exc

    def _write(self, topic: str, schema: str, msg: dict[str, Any]) -> bool:
        from gcs.recorder import RecorderError

        if self.failed is not None or self.rec is None:
            return True
        try:
            self.rec.write(topic, schema, msg)
        except RecorderError as exc:
            self.failed = exc
            return False
        return True
