"""The SITL rig (rig/sitl.py) against the real autopilots: start, wait until ready to arm, the flight link
usable by a ground station afterwards, parameters set at boot and read back, and nothing left behind."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

import rig.sitl
from rig.sitl import ArduCopterSitl, Px4Sitl, Sitl, sitl_missing_reason
from rig.watch import heartbeat_on

ARDUPILOT, PX4 = 3, 12


def _skip_unless(kind: str) -> None:
    reason = sitl_missing_reason(kind)
    if reason is not None:
        pytest.skip(reason)


def _assert_gone(sitl: Sitl, pgid: int, workdir: Path) -> None:
    assert not sitl.alive()
    assert not sitl.process_group_alive()
    with pytest.raises(ProcessLookupError):
        os.killpg(pgid, 0)
    assert not workdir.exists()
    assert sitl.log_tail(5), "the console's last lines stay available after stop()"
    assert sitl.stop() == sitl.returncode  # a second stop() is harmless


def test_arducopter_ready_and_stopped() -> None:
    _skip_unless("arducopter")
    with ArduCopterSitl(speedup=8, params={"MAV_GCS_SYSID": 254}) as sitl:
        pgid, workdir = sitl.pid, sitl.workdir
        assert workdir is not None
        assert workdir.is_dir()
        assert os.getpgid(pgid) == pgid  # a process group (and session) of its own
        n = sitl.instance
        assert n is not None
        ready = sitl.wait_ready(60)
        assert ready.autopilot == ARDUPILOT
        assert ready.sysid == sitl.sysid == 1
        assert "EKF3 IMU0 is using GPS" in ready.statustexts
        assert sitl.connection == f"tcp:127.0.0.1:{5760 + 10 * n}"
        # SERIAL0 was never touched by the readiness check; the observer's SERIAL1 answers as well
        assert heartbeat_on(sitl.connection, sitl.sysid) == ARDUPILOT
        assert heartbeat_on(sitl.connection, sitl.sysid) == ARDUPILOT  # and again after a reconnect
        assert heartbeat_on(sitl.observer_connection, sitl.sysid) == ARDUPILOT
        params = sitl.read_params(["MAV_GCS_SYSID", "FS_GCS_ENABLE"])
        assert params == {"MAV_GCS_SYSID": 254, "FS_GCS_ENABLE": 0}  # set at boot; the stock default
        assert sitl.alive()
    _assert_gone(sitl, pgid, workdir)


@pytest.mark.parametrize("lownoise", [True, False], ids=["px4_lownoise", "px4"])
def test_px4_ready_and_stopped(lownoise: bool) -> None:
    kind = "px4_lownoise" if lownoise else "px4"
    _skip_unless(kind)
    with Px4Sitl(speedup=4, lownoise=lownoise, params={"COM_DISARM_PRFLT": 20}) as sitl:
        pgid, workdir = sitl.pid, sitl.workdir
        assert workdir is not None
        assert sitl.kind == kind
        assert os.getpgid(pgid) == pgid
        n = sitl.instance
        assert n is not None
        ready = sitl.wait_ready(60)
        assert ready.autopilot == PX4
        assert ready.sysid == sitl.sysid == 1 + n
        assert ready.sim_rate is None or ready.sim_rate > 2.0  # PX4_SIM_SPEED_FACTOR works with SIH
        assert sitl.connection == f"udpin:127.0.0.1:{14540 + n}"
        # the readiness check bound the API link's port and let it go: PX4 still sends there, for gcs
        assert heartbeat_on(sitl.connection, sitl.sysid) == PX4
        assert heartbeat_on(sitl.observer_connection, sitl.sysid) == PX4
        params = sitl.read_params(["COM_DISARM_PRFLT", "MAV_SYS_ID"])
        assert params == {"COM_DISARM_PRFLT": 20.0, "MAV_SYS_ID": sitl.sysid}
        assert sitl.alive()
    _assert_gone(sitl, pgid, workdir)
    assert not Path(f"/tmp/px4-sock-{n}").exists()


def test_missing_binaries_give_a_reason(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setattr(rig.sitl, "SITL_DIR", tmp_path)
    for kind in rig.sitl.KINDS:
        reason = sitl_missing_reason(kind)
        assert reason is not None
        assert str(tmp_path) in reason
    with pytest.raises(ValueError, match="unknown SITL kind"):
        sitl_missing_reason("gazebo")
