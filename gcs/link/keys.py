"""The MAVLink 2 signing key a flight uses: a key file, refused with its reason (exit 2)."""

from __future__ import annotations

from pathlib import Path

from gcs.errors import GcsError
from gcs.exitcode import ExitCode
from wire.signing import KeyFileError, read_key


class SigningKeyError(GcsError):
    exit_code = ExitCode.USAGE


def read_signing_key(path: Path) -> bytes:
    """The 32-byte MAVLink 2 secret from a file of 64 hex characters, refused if others can read it."""
    try:
        return read_key(path, private=True)
    except KeyFileError as exc:
        raise SigningKeyError(str(exc)) from None
