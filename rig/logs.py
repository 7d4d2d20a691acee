"""Flight logs compared across runs: every message without what the wall clock put in it."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from mcap.reader import make_reader


def log_messages(path: Path) -> list[tuple[str, str]]:
    """Every message of a log, in file order, as (topic, canonical JSON) without its wall-clock parts:
    ``timestamp`` fields at any depth, and SYSTEM_TIME's ``time_unix_usec`` (so its raw bytes too)."""
    out = []
    with path.open("rb") as f:
        for _schema, channel, message in make_reader(f).iter_messages(log_time_order=False):
            d = without_stamps(json.loads(message.data))
            if d.get("name") == "SYSTEM_TIME":
                d["fields"].pop("time_unix_usec", None)
                d.pop("raw_b64", None)
            out.append((channel.topic, json.dumps(d, sort_keys=True)))
    return out


def without_stamps(v: Any) -> Any:
    """A message without its ``timestamp`` fields (wall-clock anchored), at any depth."""
    if isinstance(v, dict):
        return {k: without_stamps(x) for k, x in v.items() if k != "timestamp"}
    if isinstance(v, list):
        return [without_stamps(x) for x in v]
    return v
