"""Every exit code of the ``gcs`` commands, in one place (docs/flying.md, "Abort rules and exit codes").

An :class:`enum.IntEnum`, so ``sys.exit(ExitCode.TRACKING)`` and ``code == 10`` both work and a summary's
JSON carries the number.
"""

from __future__ import annotations

from enum import IntEnum


class ExitCode(IntEnum):
    OK = 0
    FAILED = 1  # an error that is not the user's input: a port in use, an unreadable log, a relay failure
    USAGE = 2  # invalid mission, options or files: nothing was flown
    UNPLANNABLE = 3  # a valid mission that cannot be planned (infeasible, no time scaling helps)
    LINK = 4  # the link cannot be opened or used
    LINK_TIMEOUT = 5  # nothing, or not the expected answer, arrived in time
    COMMAND_REJECTED = 6  # the vehicle refused a command or a parameter
    TRACKING = 10  # tracking error or disturbance beyond its bound: held, then landed
    LINK_LOST = 11  # the vehicle went silent in flight
    LEFT_OFFBOARD = 12  # the vehicle left the offboard mode (pilot, failsafe): not fought
    PREFLIGHT = 13  # the vehicle never became ready, refused to arm, take off or switch mode
    LOG_FAILED = 14  # the flight log could not be written during the flight (disk full, ...)
    FLEET = 15  # another vehicle of the fleet failed first: this one held (hold-all) or landed (land-all)
    INTERRUPTED = 130  # Ctrl-C / SIGTERM: held, then landed

    @property
    def label(self) -> str:
        """What a summary says: ``completed``, ``tracking``, ``link lost``, ..."""
        return "completed" if self is ExitCode.OK else self.name.lower().replace("_", " ")
