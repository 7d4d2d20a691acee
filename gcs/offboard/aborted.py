"""The typed end of a flight that did not complete (its own module: the flight's steps raise it without
importing the flight)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from gcs.errors import GcsError
from gcs.exitcode import ExitCode

if TYPE_CHECKING:
    from gcs.offboard.flight import FlightSummary


class FlightAborted(GcsError):
    """The flight ended early; ``exit_code`` says why (docs/flying.md, "Abort rules and exit codes")."""

    def __init__(self, message: str, exit_code: ExitCode, summary: FlightSummary | None = None) -> None:
        super().__init__(message)
        self.exit_code = exit_code
        self.summary = summary
