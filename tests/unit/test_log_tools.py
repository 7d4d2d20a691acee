"""`gcs log info|check|repair|export|plot` tell the truth about files that are not whole: not MCAP, empty,
cut at any point, a byte flipped in a chunk. Every log here is written by the real Recorder (ManualClock,
small chunks: many of them) and read back by independent readers too (tests/mcap_independent.py)."""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.records import Message
from mcap.stream_reader import breakup_chunk

from gcs.cli.main import main
from gcs.clock import ManualClock
from gcs.exitcode import ExitCode
from gcs.recorder import Recorder, check, inspect, iter_records
from gcs.recorder import messages as m
from gcs.recorder.reader import LogError, indexed_messages, repair, scan
from tests.mcap_independent import (
    NODE_MISSING,
    assert_counts_match,
    gcs_counts,
    mcap_counts,
    node_counts,
    node_read,
)

POSES, EVENTS = 301, 11  # 100 Hz for 3 s; 10 Hz for the first second
TOTAL = POSES + EVENTS + 1  # and one /home


def write_log(path: Path, *, chunk_size: int = 4096) -> Path:
    clock = ManualClock()
    t0 = clock.now_ns()
    with Recorder(path, clock=clock, chunk_size=chunk_size, metadata={"mission": "test"}) as rec:
        for i in range(POSES):
            t = t0 + i * 10_000_000
            pose = m.pose_in_frame(t, "map", (i * 0.01, 0.0, 1.0), (1.0, 0.0, 0.0, 0.0))
            rec.write("/vehicle/pose", "foxglove.PoseInFrame", pose, t)
            if i % 10 == 0 and i <= 100:
                rec.write("/events", "foxglove.Log", m.log(t, "info", f"event {i}"), t)
        rec.write("/home", "foxglove.LocationFix", m.location_fix(t0, "map", 47.0, 8.0, 400.0), t0)
    return path


@pytest.fixture(scope="module")
def log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_log(tmp_path_factory.mktemp("logs") / "flight.mcap")


def chunks(path: Path) -> list[tuple[int, int, int]]:
    """(offset, length, messages) of every chunk, by the mcap package's index (not gcs's reader)."""
    with path.open("rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None
        out = []
        for ci in summary.chunk_indexes:
            f.seek(ci.chunk_start_offset + 9)
            from mcap.data_stream import ReadDataStream
            from mcap.records import Chunk

            chunk = Chunk.read(ReadDataStream(f))
            n = sum(isinstance(r, Message) for r in breakup_chunk(chunk))
            out.append((ci.chunk_start_offset, ci.chunk_length, n))
    return out


def gcs_log(capsys: pytest.CaptureFixture[str], *args: object) -> tuple[int, str, str]:
    """`gcs log ...` in this process: (exit code, stdout, stderr). An exception would fail the test."""
    capsys.readouterr()
    code = main(["log", *map(str, args)])
    out, err = capsys.readouterr()
    return code, out, err


def cut(src: Path, dst: Path, n: int) -> Path:
    dst.write_bytes(src.read_bytes()[:n])
    return dst


# -- a whole file ---------------------------------------------------------------------------------


def test_a_finished_log_reads_the_same_with_independent_readers(log: Path) -> None:
    counts = assert_counts_match(log)
    assert counts == {("/vehicle/pose", "foxglove.PoseInFrame"): POSES, ("/events", "foxglove.Log"): EVENTS,
                      ("/home", "foxglove.LocationFix"): 1}  # fmt: skip
    assert len(chunks(log)) >= 10
    assert check(log).ok
    assert indexed_messages(log) == TOTAL


def test_info_gives_each_topic_its_rate_over_its_own_span(
    log: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code, out, err = gcs_log(capsys, "info", log)
    assert code == ExitCode.OK, err
    assert "state     finished" in out
    assert "duration  3.000 s" in out
    rows = {line.split()[0]: line.split()[1:] for line in out.splitlines() if line.startswith("  /")}
    # /events: 11 messages over its own 1 s (not the file's 3 s: that would be 3.67 Hz); /home: one, no rate.
    assert rows["/vehicle/pose"][:4] == ["301", "100.00", "Hz", "3.000"]
    assert rows["/events"][:4] == ["11", "10.00", "Hz", "1.000"]
    assert rows["/home"][:3] == ["1", "—", "—"]
    info = inspect(log)
    assert {c.topic: c.rate_hz for c in info.channels}["/home"] is None
    assert "metadata  gcs: mission=test" in out


# -- not MCAP at all ------------------------------------------------------------------------------


def _not_mcap(kind: str, folder: Path) -> tuple[Path, str]:
    """A file of ``kind`` and the words its one line must have."""
    path = folder / f"{kind}.mcap"
    if kind == "random":
        data = np.random.default_rng(20261218).integers(0, 256, 4096, dtype=np.uint8).tobytes()
        path.write_bytes(data)
        return path, f"not an MCAP file (starts with {data[:8]!r}"
    if kind == "text":
        path.write_text("mission: square\nwaypoints: []\n")
        return path, "not an MCAP file (starts with b'mission:'"
    if kind == "png":
        path.write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(64))
        return path, "not an MCAP file (starts with b'\\x89PNG\\r\\n\\x1a\\n'"
    if kind == "empty":
        path.write_bytes(b"")
        return path, "empty file (0 bytes)"
    if kind == "folder":
        path.mkdir()
        return path, "is a folder"
    assert kind == "missing"
    return path, "no such file"


def _action(action: str, path: Path, out: Path) -> list[object]:
    return {
        "info": ["info", path],
        "check": ["check", path],
        "repair": ["repair", path, "-o", out],
        "export": ["export", path, "--topic", "/events", "--csv", out],
        "plot": ["plot", path, "-o", out],
        "merge": ["merge", path, path.with_name("other.mcap"), "-o", out],
    }[action]


@pytest.mark.parametrize("action", ["info", "check", "repair", "export", "plot", "merge"])
@pytest.mark.parametrize("kind", ["random", "text", "png", "empty", "folder", "missing"])
def test_a_file_that_is_not_mcap_fails_every_action_in_one_located_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], kind: str, action: str
) -> None:
    path, words = _not_mcap(kind, tmp_path)
    (tmp_path / "other.mcap").write_bytes(b"")
    out = tmp_path / "out.file"
    code, stdout, err = gcs_log(capsys, *_action(action, path, out))
    assert code == ExitCode.FAILED
    assert err.count("\n") == 1, err
    assert err.startswith(f"gcs log: {path}: "), err
    assert words in err, err
    assert stdout == ""
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted({path.name, "other.mcap"} - {"missing.mcap"})


# -- cut files ------------------------------------------------------------------------------------


def _cut_point(log: Path, where: str) -> int:
    ch = chunks(log)
    size = log.stat().st_size
    return {
        "magic": 5,
        "header": 12,
        "first chunk": ch[0][0] + ch[0][1] // 2,
        "after the first chunk": ch[0][0] + ch[0][1],
        "inside the fourth chunk": ch[3][0] + 20,
        "before the footer": size - 8 - 29,
        "inside the closing magic": size - 3,
    }[where]


@pytest.mark.parametrize("where", ["magic", "header", "first chunk"])
def test_a_file_cut_before_its_first_chunk_ends_has_nothing_to_recover(
    log: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], where: str
) -> None:
    n = _cut_point(log, where)
    path = cut(log, tmp_path / "cut.mcap", n)
    words = {
        "magic": f"truncated at byte {n} inside the MCAP magic",
        "header": f"truncated at byte {n} inside the Header record at byte 8",
        "first chunk": f"truncated at byte {n} inside the Chunk record at byte {chunks(log)[0][0]} (chunk 1,",
    }[where]
    for action in ("info", "check", "repair", "export", "plot"):
        code, _, err = gcs_log(capsys, *_action(action, path, tmp_path / "out.file"))
        assert code == ExitCode.FAILED, (action, err)
        assert err.startswith(f"gcs log: {path}: "), err
        assert words in err, err
        assert err.count("\n") == 1, err
        if where == "first chunk":
            assert "nothing can be recovered" in err
        assert not (tmp_path / "out.file").exists()
    assert mcap_counts(path) == {}  # the mcap package gets nothing either


@pytest.mark.parametrize(
    "where",
    ["after the first chunk", "inside the fourth chunk", "before the footer", "inside the closing magic"],
)
def test_a_file_cut_after_a_whole_chunk_is_unfinished_and_repair_recovers_every_whole_chunk(
    log: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], where: str
) -> None:
    n = _cut_point(log, where)
    path = cut(log, tmp_path / "cut.mcap", n)
    ch = chunks(log)
    whole = {"after the first chunk": ch[0][2], "inside the fourth chunk": sum(c[2] for c in ch[:3])}.get(
        where, TOTAL
    )
    # gcs's reader and the independent ones agree on what a cut file holds.
    counts = assert_counts_match(path)
    assert sum(counts.values()) == whole
    code, out, err = gcs_log(capsys, "info", path)
    assert code == ExitCode.OK, err
    assert "state     UNFINISHED (the writer did not close it: " in out
    assert f"messages  {whole}\n" in out
    if where == "inside the fourth chunk":
        assert f"truncated at byte {n} inside the Chunk record at byte {ch[3][0]} (chunk 4," in out
    if where in ("before the footer", "inside the closing magic"):
        assert "every message is there, no index" in out
    code, out, err = gcs_log(capsys, "check", path)
    assert code == ExitCode.FAILED
    assert "unfinished (the writer did not close it)" in out
    assert f"`gcs log repair` recovers {whole} messages" in out
    assert "(an indexed reader gets 0 from this one)" in out
    code, out, err = gcs_log(capsys, "export", path, "--topic", "/vehicle/pose", "--csv", tmp_path / "p.csv")
    assert code == ExitCode.OK, err
    poses = counts[("/vehicle/pose", "foxglove.PoseInFrame")]
    assert f"{poses} rows (the file is unfinished" in out
    assert len((tmp_path / "p.csv").read_text().splitlines()) == poses + 1
    fixed = tmp_path / "fixed.mcap"
    code, out, err = gcs_log(capsys, "repair", path, "-o", fixed)
    assert code == ExitCode.OK, err
    assert out.startswith(f"{fixed}: {whole} messages on ")
    assert assert_counts_match(fixed) == counts
    assert check(fixed).ok
    assert gcs_log(capsys, "check", fixed)[0] == ExitCode.OK
    # what was recovered is what was written, in order
    xs = [r.decoded()["pose"]["position"]["x"] for r in iter_records(fixed) if r.topic == "/vehicle/pose"]
    assert xs == pytest.approx([i * 0.01 for i in range(poses)])
    assert [(n, md) for n, md in inspect(fixed).metadata] == [("gcs", {"mission": "test"})]


# -- a flipped byte -------------------------------------------------------------------------------


def _flip(src: Path, dst: Path, at: int, bit: int = 0x10) -> Path:
    data = bytearray(src.read_bytes())
    data[at] ^= bit
    dst.write_bytes(bytes(data))
    return dst


def test_a_byte_flipped_inside_a_chunk_is_reported_and_repair_keeps_the_other_chunks(
    log: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    ch = chunks(log)
    off, length, lost = ch[4]
    path = _flip(log, tmp_path / "flip.mcap", off + length // 2)
    code, out, err = gcs_log(capsys, "info", path)
    assert code == ExitCode.FAILED
    assert "state     DAMAGED (chunk 5 (the Chunk record at byte" in out
    assert f"messages  {TOTAL - lost} (the summary counts {TOTAL})" in out
    assert err.startswith(f"gcs log: {path}: damaged: chunk 5 (the Chunk record at byte {off}, ")
    assert "fails its CRC" in err or "does not decompress" in err
    assert "Traceback" not in err
    code, out, err = gcs_log(capsys, "check", path)
    assert code == ExitCode.FAILED
    assert f"{lost} of the {TOTAL} messages the summary counts cannot be read" in out
    # an indexed reader stops at the bad chunk; repair reads past it
    before = indexed_messages(path)
    assert before < TOTAL - lost
    assert f"`gcs log repair` recovers {TOTAL - lost} messages on 3 channels" in out
    assert f"(an indexed reader gets {before} from this one); {lost} counted by the summary are lost" in out
    code, out, err = gcs_log(capsys, "export", path, "--topic", "/events", "--csv", tmp_path / "e.csv")
    assert code == ExitCode.FAILED
    assert err.startswith(f"gcs log: {path}: damaged: chunk 5")
    assert not (tmp_path / "e.csv").exists()
    fixed = tmp_path / "fixed.mcap"
    code, out, err = gcs_log(capsys, "repair", path, "-o", fixed)
    assert code == ExitCode.OK, err
    assert f"{TOTAL - lost} messages on 3 channels recovered" in out
    assert "skipped: chunk 5" in out
    assert f"{lost} messages the summary counts are lost" in out
    assert sum(assert_counts_match(fixed).values()) == TOTAL - lost
    assert check(fixed).ok


def test_a_flipped_byte_of_a_chunk_record_is_caught_or_changes_no_message(log: Path, tmp_path: Path) -> None:
    # The record's framing and chunk header (opcode, length, times, size, CRC, compression, data length: its
    # first 53 bytes), then bytes of its compressed data picked by a seeded RNG. No CRC covers the header's
    # log times: they are checked against the messages'. A few flips of compressed bits decode to the very
    # same data (no CRC of the compressed bytes exists unless the writer enables data CRCs): every message
    # is then intact, which is checked. Measured over every byte of three chunks, bits 0 and 7 (3,438
    # flips): 3,415 reported, 23 decoding to identical data, none changing a message unreported.
    off, length, _ = chunks(log)[2]
    original = [(msg.channel_id, msg.log_time, msg.data) for msg in scan(log).messages]
    rng = np.random.default_rng(7)
    data = rng.choice(np.arange(off + 53, off + 9 + length), 60, replace=False)
    spots = [(at, 0x01) for at in range(off, off + 53)] + [
        (int(at), 1 << int(rng.integers(8))) for at in data
    ]
    damaged, harmless = 0, 0
    for at, bit in spots:
        s = scan(_flip(log, tmp_path / "f.mcap", at, bit))
        if s.state == "damaged":
            damaged += 1
            assert s.problem() is not None
            assert s.problem().startswith("damaged: ")  # type: ignore[union-attr]
        else:
            assert [(msg.channel_id, msg.log_time, msg.data) for msg in s.messages] == original, (
                at - off,
                bit,
            )
            harmless += 1
    assert damaged >= len(spots) - 5, (damaged, harmless)


def test_damage_where_repair_cannot_add_anything_is_said_so(tmp_path: Path) -> None:
    # A finished file whose last chunk is bad: an indexed reader gets every other message already.
    path = write_log(tmp_path / "a.mcap")
    off, length, lost = chunks(path)[-1]
    bad = _flip(path, tmp_path / "b.mcap", off + length // 2)
    result = check(bad)
    assert result.advice is not None
    if indexed_messages(bad) == TOTAL - lost:  # the mcap package read every chunk before the last one
        assert result.advice.startswith("nothing more can be recovered")
    dry = repair(bad, None)
    assert dry.messages == TOTAL - lost
    assert not (tmp_path / "b.repaired.mcap").exists()


def test_a_header_only_file_has_nothing_to_recover(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # A writer killed before its first chunk closed: the header and metadata, nothing else.
    path = write_log(tmp_path / "a.mcap")
    first = chunks(path)[0][0]
    cut_at = cut(path, tmp_path / "h.mcap", first)
    with pytest.raises(
        LogError, match=r"ends at byte \d+ after the Metadata record.*nothing can be recovered"
    ):
        inspect(cut_at)
    code, _, err = gcs_log(capsys, "repair", cut_at)
    assert code == ExitCode.FAILED
    assert "nothing can be recovered" in err
    assert not (tmp_path / "h.repaired.mcap").exists()


def test_repair_refuses_to_overwrite_its_input(log: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = gcs_log(capsys, "repair", log, "-o", log)
    assert code == ExitCode.FAILED
    assert "is the input" in err
    assert check(log).ok


def test_the_header_record_cannot_be_skipped(tmp_path: Path) -> None:
    path = tmp_path / "x.mcap"
    path.write_bytes(b"\x89MCAP0\r\n" + struct.pack("<BQ", 0x05, 4) + b"abcd")
    with pytest.raises(LogError, match="byte 8 is Message, not the Header record"):
        scan(path)


# -- Foxglove's TypeScript reader -----------------------------------------------------------------


@pytest.mark.skipif(NODE_MISSING is not None, reason=NODE_MISSING or "")
def test_foxglove_typescript_reader_agrees(log: Path, tmp_path: Path) -> None:
    assert node_counts(log) == gcs_counts(log)
    whole = node_read(log)
    assert whole["mode"] == "indexed"
    assert whole["error"] is None
    assert whole["metadata"] == [{"name": "gcs", "metadata": {"mission": "test"}}]
    ch = chunks(log)
    part = cut(log, tmp_path / "cut.mcap", ch[3][0] + 20)
    got = node_read(part)
    assert got["mode"] == "stream"
    assert got["messages"] == sum(c[2] for c in ch[:3]) == inspect(part).messages


def test_iter_records_reads_a_file_being_written_but_not_a_file_that_is_not_mcap(
    log: Path, tmp_path: Path
) -> None:
    # A recorder buffers its start: for a moment the file is empty, then it has a header and no chunk.
    first = chunks(log)[0]
    for n in (0, 5, 12, first[0], first[0] + first[1] // 2):
        assert list(iter_records(cut(log, tmp_path / "w.mcap", n))) == []
    assert len(list(iter_records(cut(log, tmp_path / "w.mcap", first[0] + first[1])))) == first[2]
    (tmp_path / "t.mcap").write_text("not a log")
    with pytest.raises(LogError, match="not an MCAP file"):
        list(iter_records(tmp_path / "t.mcap"))


def test_a_finished_file_without_a_chunk_index_is_told_repair_adds_one(tmp_path: Path) -> None:
    import json

    from mcap.writer import CompressionType, IndexType, Writer

    from gcs.recorder import schema_text

    path = tmp_path / "noindex.mcap"
    with path.open("wb") as f:
        w = Writer(f, compression=CompressionType.ZSTD, index_types=IndexType.NONE)
        w.start("gcs", "test")
        sid = w.register_schema("foxglove.Log", "jsonschema", schema_text("foxglove.Log"))
        cid = w.register_channel("/events", "json", sid)
        for i in range(5):
            w.add_message(cid, i, json.dumps(m.log(i, "info", f"event {i}")).encode(), i)
        w.finish()
    result = check(path)
    assert result.problems == ["no chunk index"]
    assert result.advice == "`gcs log repair` writes the same 5 messages with a chunk index"
    assert repair(path, tmp_path / "fixed.mcap").messages == 5
    assert check(tmp_path / "fixed.mcap").ok
