"""Reading MCAP files with readers that share no code with gcs's reader (``gcs.recorder.reader``), for tests.

- :func:`mcap_counts`: the ``mcap`` PyPI package's own readers: ``mcap.reader.make_reader`` (the seeking
  reader, through the summary and chunk index) for a finished file, its ``StreamReader`` (record by
  record, CRCs checked, until the first record that does not read) for one without a footer.
- :func:`node_counts`: Foxglove's TypeScript ``@mcap/core`` under Node (``tests/node/read_mcap.mjs``), which
  shares no code with either. Optional: it needs ``node`` and ``npm ci --prefix tests/node`` (not part of
  the README's install; the tests that need it skip and say so, :data:`NODE_MISSING`).
- :func:`assert_counts_match`: messages per (topic, schema) from gcs's ``inspect`` equal each reader's.
"""

from __future__ import annotations

import json
import shutil
import struct
import subprocess
from collections import Counter
from pathlib import Path

import zstandard
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader

from gcs.recorder import inspect

NODE_DIR = Path(__file__).resolve().parent / "node"
NODE_SCRIPT = NODE_DIR / "read_mcap.mjs"

Counts = dict[tuple[str, str], int]  # (topic, schema name) → messages


def _node_missing() -> str | None:
    if shutil.which("node") is None:
        return "node is not installed: the @mcap/core (TypeScript) reader cannot run"
    if not (NODE_DIR / "node_modules" / "@mcap" / "core").is_dir():
        return ("@mcap/core is not installed: run `npm ci --prefix tests/node` (optional, not part of the "
                "README's install) to read every test log with Foxglove's TypeScript reader too")  # fmt: skip
    return None


NODE_MISSING = _node_missing()


def _has_footer(path: Path) -> bool:
    with path.open("rb") as f:
        f.seek(0, 2)
        if f.tell() < 16:
            return False
        f.seek(-8, 2)
        return f.read(8) == b"\x89MCAP0\r\n"


def mcap_counts(path: str | Path) -> Counts:
    """Messages per (topic, schema) as the ``mcap`` package reads them (see the module's doc)."""
    p = Path(path)
    counts: Counter[tuple[str, str]] = Counter()
    with p.open("rb") as f:
        if _has_footer(p):
            for schema, channel, _ in make_reader(f, validate_crcs=True).iter_messages(log_time_order=False):
                counts[(channel.topic, schema.name if schema else "")] += 1
            return dict(counts)
        schemas: dict[int, Schema] = {}
        channels: dict[int, Channel] = {}
        try:
            for record in StreamReader(f, validate_crcs=True).records:
                if isinstance(record, Schema):
                    schemas[record.id] = record
                elif isinstance(record, Channel):
                    channels[record.id] = record
                elif isinstance(record, Message):
                    ch = channels[record.channel_id]
                    sc = schemas.get(ch.schema_id)
                    counts[(ch.topic, sc.name if sc else "")] += 1
        except (McapError, ValueError, EOFError, struct.error, zstandard.ZstdError):  # the first bad record
            pass
    return dict(counts)


def node_read(path: str | Path) -> dict[str, object]:
    """What ``tests/node/read_mcap.mjs`` says of ``path`` (needs :data:`NODE_MISSING` to be None)."""
    assert NODE_MISSING is None, NODE_MISSING
    res = subprocess.run(["node", str(NODE_SCRIPT), str(path)], capture_output=True, text=True, timeout=300,
                         check=False)  # fmt: skip
    assert res.returncode == 0, res.stderr
    out: dict[str, object] = json.loads(res.stdout)
    return out


def node_counts(path: str | Path) -> Counts | None:
    """Messages per (topic, schema) as ``@mcap/core`` reads them; None when it is not installed."""
    if NODE_MISSING is not None:
        return None
    counts: Counter[tuple[str, str]] = Counter()
    for ch in node_read(path)["channels"]:  # type: ignore[attr-defined]
        if ch["messages"]:
            counts[(ch["topic"], ch["schema"])] += ch["messages"]
    return dict(counts)


def gcs_counts(path: str | Path) -> Counts:
    counts: Counter[tuple[str, str]] = Counter()
    for c in inspect(path).channels:
        if c.messages:
            counts[(c.topic, c.schema)] += c.messages
    return dict(counts)


def assert_counts_match(path: str | Path) -> Counts:
    """gcs's per-(topic, schema) message counts of ``path`` equal the ``mcap`` package's and, where it is
    installed, ``@mcap/core``'s; returns them."""
    ours = gcs_counts(path)
    theirs = mcap_counts(path)
    assert theirs == ours, f"{path}: the mcap package reads {theirs}, gcs {ours}"
    node = node_counts(path)
    if node is not None:
        assert node == ours, f"{path}: @mcap/core reads {node}, gcs {ours}"
    return ours
