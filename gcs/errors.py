"""Typed errors shared across gcs.

Every error a user can cause or fix carries the information needed to fix it; the CLI turns each into one
message and an exit code (see :mod:`gcs.cli.main`). Programming errors stay ordinary exceptions.
"""

from __future__ import annotations

from dataclasses import dataclass

from gcs.exitcode import ExitCode


class GcsError(Exception):
    """Base of every error gcs raises on purpose."""

    exit_code: int = ExitCode.FAILED


@dataclass(frozen=True)
class Location:
    """Where in a mission file a problem sits; ``line`` and ``column`` are 1-based (0: the file as a whole,
    e.g. one that does not exist: no position is shown)."""

    file: str
    line: int
    column: int
    field: str

    def __str__(self) -> str:
        where = f"{self.file}:{self.line}:{self.column}" if self.line > 0 else self.file
        return f"{where}: {self.field}" if self.field else where


@dataclass(frozen=True)
class MissionIssue:
    """One problem found while reading a mission: where it is and what was expected."""

    location: Location
    message: str

    def __str__(self) -> str:
        return f"{self.location}: {self.message}"


class MissionError(GcsError):
    """The mission file is invalid; ``issues`` lists every problem found, each located."""

    exit_code = ExitCode.USAGE
    what = "mission"  # what the file is, for the command's message ("invalid mission (2 problems)")

    def __init__(self, issues: list[MissionIssue]) -> None:
        if not issues:
            raise ValueError("MissionError needs at least one issue")
        self.issues = tuple(issues)
        super().__init__("\n".join(str(i) for i in self.issues))


class FleetError(MissionError):
    """The fleet file, or a vehicle's mission in it, is invalid; ``issues`` as for a mission."""

    what = "fleet"


class PlanningError(GcsError):
    """A valid mission that cannot be planned as asked (the reason says why)."""

    exit_code = ExitCode.UNPLANNABLE


class InfeasibleTrajectory(PlanningError):
    """A trajectory was computed but breaks a limit or constraint the mission requires."""
