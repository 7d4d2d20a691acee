"""The lines ``gcs fly`` prints as a flight goes: one per phase when it ends, with its duration and result.

One format for the library's ``progress`` callback and the CLI: ``connect            0.02 s  connected to
PX4 (system 1, component 1)``; a failed phase says ``FAILED after`` and why.
"""

from __future__ import annotations

NAME_WIDTH = 18


def phase_line(name: str, duration_s: float, detail: str = "", *, failed: bool = False) -> str:
    """A phase's line: its name, its duration (s) and what it did (or why it failed)."""
    took = f"FAILED after {duration_s:.2f} s" if failed else f"{duration_s:7.2f} s"
    return f"{name:<{NAME_WIDTH}}{took}" + (f"  {detail}" if detail else "")
