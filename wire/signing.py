"""MAVLink 2 signing: the timestamp's epoch and units, and key files."""

from __future__ import annotations

import stat
from pathlib import Path

SIGNING_EPOCH_UNIX_S = 1420070400  # 2015-01-01T00:00:00Z: signing timestamps count 10 µs from here


class KeyFileError(ValueError):
    """A signing key file that cannot be used; the message says which file and why."""


def signing_timestamp(unix_s: float) -> int:
    """The signing timestamp (10 µs units since 2015-01-01) of a Unix time."""
    return max(0, int((unix_s - SIGNING_EPOCH_UNIX_S) * 100_000))


def read_key(path: str | Path, *, private: bool = True) -> bytes:
    """The 32-byte secret from a file of 64 hex characters (whitespace ignored); with ``private``, a file
    that others (group or world) may read is refused, as ssh refuses such a key."""
    path = Path(path)
    try:
        mode = path.stat().st_mode
        text = "".join(path.read_text(encoding="ascii").split())
    except (OSError, UnicodeDecodeError) as exc:
        raise KeyFileError(f"{path}: cannot read the signing key: {exc}") from None
    if private and mode & (stat.S_IRWXG | stat.S_IRWXO):
        raise KeyFileError(f"{path}: the signing key is readable by others (mode {stat.filemode(mode)}); "
                           f"run: chmod 600 {path}")  # fmt: skip
    try:
        key = bytes.fromhex(text)
    except ValueError:
        key = b""
    if len(key) != 32:
        raise KeyFileError(f"{path}: expected the 32-byte key as 64 hex characters")
    return key
