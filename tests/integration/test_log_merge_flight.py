"""The log tools on a real flight's logs: the square with the bundled vehicle (lockstep, as fast as the
machine goes), its two logs read by independent readers, merged into one on the flight's time base."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from gcs.bundled import free_instance
from gcs.recorder import check, iter_records
from tests.mcap_independent import assert_counts_match

REPO = Path(__file__).resolve().parents[2]


def gcs(*args: str | Path, timeout: float = 240) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "gcs.cli.main", *map(str, args)], capture_output=True,
                          text=True, timeout=timeout, cwd=REPO, check=False)  # fmt: skip


@pytest.fixture(scope="module")
def flight(tmp_path_factory: pytest.TempPathFactory) -> Path:
    log = tmp_path_factory.mktemp("flight") / "square.mcap"
    res = gcs("fly", REPO / "missions" / "square.yaml", "--sim-speed", "max", "--instance",
              str(free_instance(70)), "--log", log, "--json")  # fmt: skip
    assert res.returncode == 0, res.stderr + res.stdout
    assert json.loads(res.stdout)["result"] == "completed"
    return log


def test_a_flights_two_logs_read_the_same_with_independent_readers(flight: Path) -> None:
    vehicle = flight.with_name("square-vehicle.mcap")
    flown, sim = assert_counts_match(flight), assert_counts_match(vehicle)
    assert flown[("/setpoint", "gcs.Setpoint")] > 1000
    assert sim[("/sim/truth", "gcs.GroundTruth")] > 1000
    assert check(flight).ok
    assert check(vehicle).ok


def _truth_vs_telemetry_m(path: Path) -> np.ndarray:
    """|ground truth − telemetry| at each telemetry message's log time (truth interpolated at it)."""
    truth = [(r.log_time_ns, r.decoded()["pos_m"]) for r in iter_records(path) if r.topic == "/sim/truth"]
    tele = [(r.log_time_ns, r.decoded()["pos_ned_m"]) for r in iter_records(path) if r.topic == "/telemetry"]
    tt = np.array([t for t, _ in truth], dtype=float)
    p = np.array([x for _, x in truth])
    out = []
    for t, x in tele:
        at = np.array([np.interp(t, tt, p[:, k]) for k in range(3)])
        out.append(float(np.linalg.norm(at - np.array(x))))
    return np.array(out)


def test_merging_a_flight_puts_its_vehicle_log_on_the_flight_time_base(flight: Path, tmp_path: Path) -> None:
    vehicle = flight.with_name("square-vehicle.mcap")
    out = tmp_path / "merged.mcap"
    res = gcs("log", "merge", flight, "-o", out)
    assert res.returncode == 0, res.stderr
    a, b, merged = assert_counts_match(flight), assert_counts_match(vehicle), assert_counts_match(out)
    assert sum(merged.values()) == sum(a.values()) + sum(b.values())
    assert set(merged) == set(a) | set(b)
    assert check(out).ok
    with out.open("rb") as f:
        meta = {md.name: dict(md.metadata) for md in make_reader(f).iter_metadata() if md.name == "gcs.merge"}
    offset_ns = int(meta["gcs.merge"]["offset_ns"])
    # The two logs' epochs differ by the vehicle process's start-up (measured here: 0.74 s).
    assert 0 < offset_ns < 10_000_000_000
    assert f"the vehicle log's clock reads {offset_ns / 1e9:.3f} s ahead of the flight log's" in res.stdout
    assert int(meta["gcs.merge"]["offset_pairs"]) > 5000
    # On one time base the simulator's truth and the flight's telemetry agree (measured: median 7 mm,
    # 95 % 3.8 cm); kept as recorded they are ~0.7 s apart (median 0.38 m, 95 % 1.66 m at 2.4 m/s).
    aligned = _truth_vs_telemetry_m(out)
    assert np.median(aligned) < 0.03
    assert np.percentile(aligned, 95) < 0.10
    kept = tmp_path / "kept.mcap"
    res = gcs("log", "merge", flight, "-o", kept, "--keep-times")
    assert res.returncode == 0, res.stderr
    assert np.percentile(_truth_vs_telemetry_m(kept), 95) > 0.5
