"""The campaign's typed errors: a user's mistake (exit 2, located), and an output that cannot be written."""

from __future__ import annotations

from gcs.errors import GcsError
from gcs.exitcode import ExitCode


class CampaignError(GcsError):
    """A campaign file, option or results table that cannot be used; the message says where and why.
    Nothing was flown (exit 2)."""

    exit_code = ExitCode.USAGE


class ResultsError(GcsError):
    """The results table cannot be written (exit 1): what finished is in the last table written."""

    exit_code = ExitCode.FAILED


class NoFreeInstance(GcsError):
    """Every bundled vehicle instance in the range tried has a port in use (exit 1)."""

    exit_code = ExitCode.FAILED
