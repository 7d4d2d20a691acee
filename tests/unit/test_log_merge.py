"""`gcs log merge`: a flight log and its vehicle's log as one file, on one time base. The logs are written by
the real Recorder on two ManualClocks whose epochs differ, as the flight's and `gcs sim`'s do."""

from __future__ import annotations

from pathlib import Path

import pytest
from mcap.reader import make_reader
from pymavlink.dialects.v20 import common as mavlink2

from gcs.cli.main import main
from gcs.clock import ManualClock
from gcs.exitcode import ExitCode
from gcs.recorder import Recorder, check, inspect, iter_records
from gcs.recorder import messages as m
from gcs.recorder.merge import estimate_offset, merge_logs, vehicle_log_for
from gcs.recorder.reader import LogError, scan
from tests.mcap_independent import assert_counts_match, mcap_counts

E_FLIGHT = 1_800_000_000_000_000_000
OFFSET = 736_431_653  # the vehicle's epoch is this much later (measured on a real flight: 0.736 s)
STEPS = 200  # 10 ms each


def _frame(msg: object, sysid: int) -> object:
    msg.pack(mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=1))  # type: ignore[attr-defined]
    return msg


def write_pair(folder: Path, *, up_ns: int = 0, down_ns: int = 0, mavlink: bool = True,
               vehicle_tf_schema: str = "foxglove.FrameTransform") -> tuple[Path, Path]:  # fmt: skip
    """A flight log and its vehicle log: grants go up (received ``up_ns`` later), attitudes come down
    (``down_ns`` later), each side logs its own poses and a ``/tf``."""
    flight, vehicle = folder / "flight.mcap", folder / "flight-vehicle.mcap"
    fc, vc = ManualClock(E_FLIGHT), ManualClock(E_FLIGHT + OFFSET)
    with Recorder(flight, clock=fc, chunk_size=8192, metadata={"mission": "pair"}) as fr, \
            Recorder(vehicle, clock=vc, chunk_size=8192, metadata={"source": "gcs sim"}) as vr:  # fmt: skip
        fr.write("/tf", "foxglove.FrameTransform", m.ned_in_map(E_FLIGHT), E_FLIGHT)
        tf = m.ned_in_map(E_FLIGHT + OFFSET)
        if vehicle_tf_schema != "foxglove.FrameTransform":
            tf = m.pose_in_frame(E_FLIGHT + OFFSET, "map", (0, 0, 0), (1, 0, 0, 0))
        vr.write("/tf", vehicle_tf_schema, tf, E_FLIGHT + OFFSET)
        for k in range(STEPS):
            t = k * 10_000_000  # vehicle time, ns
            tf_, tv = E_FLIGHT + t, E_FLIGHT + OFFSET + t
            if mavlink:
                grant = _frame(mavlink2.MAVLink_system_time_message((tf_ // 1000), t // 1_000_000), 255)
                fr.write("/mavlink/out", "gcs.MavlinkMessage", m.mavlink_record("out", grant), tf_)
                vr.write("/sim/mavlink/in", "gcs.MavlinkMessage", m.mavlink_record("in", grant), tv + up_ns)
                att = _frame(
                    mavlink2.MAVLink_attitude_message(t // 1_000_000, 0.0, 0.0, k * 0.01, 0, 0, 0), 1
                )
                vr.write("/sim/mavlink/out", "gcs.MavlinkMessage", m.mavlink_record("out", att), tv)
                fr.write("/mavlink/in", "gcs.MavlinkMessage", m.mavlink_record("in", att), tf_ + down_ns)
            x = k * 0.01
            fr.write("/vehicle/pose", "foxglove.PoseInFrame",
                     m.pose_in_frame(tf_, "map", (x, 0.0, 1.0), (1, 0, 0, 0)), tf_)  # fmt: skip
            vr.write("/sim/truth/pose", "foxglove.PoseInFrame",
                     m.pose_in_frame(tv, "map", (x, 0.0, 1.0), (1, 0, 0, 0)), tv)  # fmt: skip
    return flight, vehicle


def gcs_log(capsys: pytest.CaptureFixture[str], *args: object) -> tuple[int, str, str]:
    capsys.readouterr()
    code = main(["log", *map(str, args)])
    out, err = capsys.readouterr()
    return code, out, err


def test_merge_keeps_every_message_schema_channel_and_metadata_in_log_time_order(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    flight, vehicle = write_pair(tmp_path)
    out = tmp_path / "merged.mcap"
    code, stdout, err = gcs_log(capsys, "merge", flight, "-o", out)  # VEHICLE: the sibling by default
    assert code == ExitCode.OK, err
    a, b = assert_counts_match(flight), assert_counts_match(vehicle)
    merged = assert_counts_match(out)
    expect = dict(a)
    for key, n in b.items():
        expect[key] = expect.get(key, 0) + n
    assert merged == expect  # /tf is in both, with the same schema: one channel with both messages
    assert merged[("/tf", "foxglove.FrameTransform")] == 2
    na, nb = sum(a.values()), sum(b.values())
    assert stdout.startswith(f"{out}: {na + nb} messages ({na} + {nb}) on 7 channels, 3 schemas, 3 metadata")
    assert "topics in both logs, merged as one channel each: /tf" in stdout
    with out.open("rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None
        assert sorted(c.topic for c in summary.channels.values()) == sorted(
            ["/tf", "/mavlink/out", "/mavlink/in", "/vehicle/pose", "/sim/mavlink/in", "/sim/mavlink/out",
             "/sim/truth/pose"]
        )  # fmt: skip
        meta = [(md.name, dict(md.metadata)) for md in reader.iter_metadata()]
        times = [msg.log_time for _, _, msg in reader.iter_messages(log_time_order=False)]
    assert meta[:2] == [("gcs", {"mission": "pair"}), ("gcs", {"source": "gcs sim"})]
    assert meta[2][0] == "gcs.merge"
    assert meta[2][1]["flight"] == str(flight)
    assert meta[2][1]["vehicle"] == str(vehicle)
    assert times == sorted(times)  # written in log-time order, not one file after the other
    assert check(out).ok
    assert inspect(out).state == "finished"


def test_the_vehicle_clock_offset_is_measured_and_the_vehicle_log_moved_onto_the_flight_time_base(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    flight, vehicle = write_pair(tmp_path)
    offset = estimate_offset(scan(flight), scan(vehicle))
    assert offset is not None
    assert offset.offset_ns == OFFSET
    assert offset.pairs == 2 * STEPS
    out = tmp_path / "merged.mcap"
    code, stdout, err = gcs_log(capsys, "merge", flight, vehicle, "-o", out)
    assert code == ExitCode.OK, err
    assert (
        "the vehicle log's clock reads 0.736 s ahead of the flight log's (median over 400 MAVLink" in stdout
    )
    assert "its times are moved by -0.736 s onto the flight log's" in stdout
    flown = {r.log_time_ns: r.decoded() for r in iter_records(out) if r.topic == "/vehicle/pose"}
    truth = {r.log_time_ns: r.decoded() for r in iter_records(out) if r.topic == "/sim/truth/pose"}
    assert truth.keys() == flown.keys()  # the same instants: one time base
    for t, msg in truth.items():
        assert msg["pose"] == flown[t]["pose"]
        assert msg["timestamp"] == flown[t]["timestamp"]  # the in-message stamps moved too
        assert msg["timestamp"]["sec"] * 1_000_000_000 + msg["timestamp"]["nsec"] == t
    assert check(out).ok
    kept = tmp_path / "kept.mcap"
    code, stdout, err = gcs_log(capsys, "merge", flight, vehicle, "-o", kept, "--keep-times")
    assert code == ExitCode.OK, err
    assert "times kept as recorded (--keep-times)" in stdout
    raw = [r.log_time_ns for path in (flight, vehicle) for r in iter_records(path)]
    assert sorted(raw) == [r.log_time_ns for r in iter_records(kept)]


def test_the_offset_lies_between_the_two_directions_latencies(tmp_path: Path) -> None:
    # Up: the vehicle logs a grant 2 ms after it was sent; down: the flight logs an attitude 5 ms late.
    flight, _ = write_pair(tmp_path, up_ns=2_000_000, down_ns=5_000_000)
    result = merge_logs(flight, None, tmp_path / "m.mcap")
    assert result.offset is not None
    assert OFFSET - 5_000_000 <= result.offset.offset_ns <= OFFSET + 2_000_000
    assert (result.offset.p01_ns, result.offset.p99_ns) == (OFFSET - 5_000_000, OFFSET + 2_000_000)
    assert result.shift_ns == -result.offset.offset_ns


def test_without_a_common_mavlink_message_times_are_kept_and_it_says_so(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    flight, vehicle = write_pair(tmp_path, mavlink=False)
    out = tmp_path / "m.mcap"
    code, stdout, err = gcs_log(capsys, "merge", flight, vehicle, "-o", out)
    assert code == ExitCode.OK, err
    assert "time bases NOT compared: the logs share no MAVLink message" in stdout
    with out.open("rb") as f:
        meta = {md.name: dict(md.metadata) for md in make_reader(f).iter_metadata()}
    assert meta["gcs.merge"]["aligned"] == "false"
    assert meta["gcs.merge"]["vehicle_shift_ns"] == "0"
    assert sum(mcap_counts(out).values()) == sum(mcap_counts(flight).values()) + sum(
        mcap_counts(vehicle).values()
    )


def test_a_topic_in_both_logs_with_another_schema_is_refused_and_nothing_is_written(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    flight, vehicle = write_pair(tmp_path, vehicle_tf_schema="foxglove.PoseInFrame")
    before = sorted(p.name for p in tmp_path.iterdir())
    code, stdout, err = gcs_log(capsys, "merge", flight, vehicle, "-o", tmp_path / "m.mcap")
    assert code == ExitCode.FAILED
    assert err.startswith("gcs log: topic '/tf' is in both logs with different schemas: ")
    assert "schema 'foxglove.FrameTransform'" in err
    assert "schema 'foxglove.PoseInFrame'" in err
    assert stdout == ""
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # no output, no temporary file


def test_the_default_vehicle_log_is_the_sibling_and_a_missing_one_is_named(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert vehicle_log_for(tmp_path / "x.mcap") == tmp_path / "x-vehicle.mcap"
    flight, vehicle = write_pair(tmp_path)
    vehicle.unlink()
    code, _, err = gcs_log(capsys, "merge", flight, "-o", tmp_path / "m.mcap")
    assert code == ExitCode.FAILED
    assert err == (f"gcs log: {vehicle}: no such file (the vehicle log beside {flight}; name it: "
                   "gcs log merge FLIGHT VEHICLE -o OUT)\n")  # fmt: skip


def test_an_unfinished_input_or_an_output_over_an_input_is_refused(tmp_path: Path) -> None:
    flight, vehicle = write_pair(tmp_path)
    with pytest.raises(LogError, match="is the input"):
        merge_logs(flight, vehicle, vehicle)
    with pytest.raises(LogError, match="is the input"):
        merge_logs(flight, flight, tmp_path / "m.mcap")
    data = vehicle.read_bytes()
    vehicle.write_bytes(data[: len(data) - 100])  # cut inside its summary
    with pytest.raises(LogError, match=r"the vehicle log is unfinished: .*`gcs log repair .*` first"):
        merge_logs(flight, vehicle, tmp_path / "m.mcap")
    assert not (tmp_path / "m.mcap").exists()
