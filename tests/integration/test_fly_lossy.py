"""`gcs fly` through the fault relay (gcs/relay.py): lossy, delayed and corrupting links, both directions.

Each flight must complete within the tracking bound (RMS ≤ 5 cm, max ≤ 15 cm) or abort with the exit code
its reason says (10 tracking, 11 link lost, 12 left offboard, 13 preflight) — and in both cases the vehicle,
watched on its GCS link outside the relay, ends disarmed on the ground. The square mission in real time
(the relay's delays are wall-clock; with --connect so are gcs's rate and timeouts): ~30 s a flight, four
flights (rig/flights.py). The full matrix (both missions, both modes, more conditions) is
scripts/link_faults.py, its table in docs/reliability-link.md.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from rig.flights import CONDITIONS, LossyFlight, fly_through_relay
from rig.ports import free_instance

REPO = Path(__file__).resolve().parents[2]
SQUARE = REPO / "missions" / "square.yaml"


def _fly(tmp_path: Path, mode: str, condition: str, seed: int = 1) -> LossyFlight:
    instance = free_instance(100, span=60, relay=True)
    return fly_through_relay(SQUARE, mode, CONDITIONS[condition], instance=instance, log_dir=tmp_path,
                             seed=seed, cwd=REPO, fly_timeout_s=150, settle_s=45)  # fmt: skip


def _explain(f: LossyFlight) -> str:
    return f"{f.verdict[1]}: {f.row()} stderr: {f.stderr_tail} vehicle: {f.statustext}"


@pytest.mark.slow
@pytest.mark.parametrize(
    ("mode", "condition", "faulted"),
    [
        ("attitude", "loss 20%", "lost"),
        ("position", "loss 5%", "lost"),
        ("position", "corrupt 1%", "corrupted"),
    ],
)
def test_a_faulty_link_completes_within_the_bound_or_aborts_safely(
    tmp_path: Path, mode: str, condition: str, faulted: str
) -> None:
    f = _fly(tmp_path, mode, condition)
    ok, _ = f.verdict
    assert ok, _explain(f)
    up, down = f.row()[faulted]
    assert up > 0
    assert down > 0  # the faults did act, both ways
    if f.exit_code == 0:  # measured: all three complete (RMS 0.8 / 2.1 / 2.1 cm, max 1.5 / 3.4 / 3.6 cm)
        assert f.summary is not None
        assert f.summary["rate_hz"] > 90


@pytest.mark.slow
def test_a_delayed_link_completes_within_the_bound_or_aborts_safely(tmp_path: Path) -> None:
    f = _fly(tmp_path, "position", "delay 50+20 ms")
    assert f.vehicle_safe, _explain(f)
    ok, _ = f.verdict
    # Was a finding: uncompensated, 50+-20 ms each way flew a round trip late (RMS 13 cm, max 18 cm). The
    # flight now leads its setpoints by the least TIMESYNC round trip.
    assert ok, _explain(f)
