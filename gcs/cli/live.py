"""``--live [PORT]`` of ``gcs fly`` and ``gcs sim``: the arguments, and the live view started and announced.

The server is :class:`gcs.recorder.live.LiveServer` (docs/recorder.md, "Live view"); it is started before
anything flies, so a port in use is a one-line error (exit 1) with nothing started.
"""

from __future__ import annotations

import argparse
import sys
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from gcs.recorder.live import LiveServer

DEFAULT_PORT = 8765  # gcs.recorder.live.DEFAULT_PORT, without importing the SDK for --help
LOOPBACK = "127.0.0.1"


def port(text: str) -> int:
    """A TCP port, 0 (any free one) to 65535."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a port number (0 to 65535), got {text!r}") from None
    if not 0 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"expected a port number (0 to 65535), got {text!r}")
    return value


def add_live_argument(p: argparse.ArgumentParser, what: str) -> None:
    """``--live [PORT]`` (8765 when no port is given; 0: any free one)."""
    p.add_argument("--live", nargs="?", type=port, const=DEFAULT_PORT, default=None, metavar="PORT",
                   help=f"serve {what} over the Foxglove WebSocket protocol while it runs, for the Foxglove "
                   f"app's live view (port default {DEFAULT_PORT}; 0: any free one); bound to --bind "
                   "(default 127.0.0.1: this machine only)")  # fmt: skip


def start(command: str, live_port: int | None, bind: str) -> LiveServer | None:
    """The live view on ``bind:live_port`` (None without ``--live``), announced on stderr."""
    if live_port is None:
        return None
    from gcs.recorder.live import LiveServer

    server = LiveServer(live_port, host=bind, name=f"gcs {command}")
    sys.stderr.write(f"gcs {command}: live view on {server.url} (Foxglove: Open connection → Foxglove "
                     f"WebSocket → {server.url})\n")  # fmt: skip
    app = server.app_url()
    if app is not None:
        sys.stderr.write(f"gcs {command}: or open {app}\n")
    sys.stderr.flush()
    return server
