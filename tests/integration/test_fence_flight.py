"""The vehicle's own geofence: a real ``gcs sim`` process, its fence set over MAVLink (PARAM_SET on UDP,
127.0.0.1), and a real ``gcs fly`` whose mission crosses it. The vehicle must fail safe by itself: leave
OFFBOARD for AUTO.LAND, say why in a STATUSTEXT, stop near the fence, land and disarm; ``gcs fly`` sees it
leave OFFBOARD and stops with exit code 12 instead of fighting it.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from gcs.exitcode import ExitCode
from rig.ports import API_PORT as API
from rig.ports import free_instance
from rig.procs import start_sim, stop
from rig.watch import GroundLink

REPO = Path(__file__).resolve().parents[2]
FENCE_RADIUS_M = 2.5  # the square mission flies to 4 m east of home first


def test_the_vehicle_fails_safe_when_a_flight_crosses_its_geofence(tmp_path: Path) -> None:
    instance = free_instance(60)
    ground = GroundLink.bundled(instance)
    sim = start_sim(instance, speed=1)
    fly: subprocess.Popen[str] | None = None
    try:
        assert ground.wait(lambda: ground.mode != "", 30), "no heartbeat from the vehicle"
        assert ground.set_param("GF_MAX_HOR_DIST", FENCE_RADIUS_M), ground.params
        fly = subprocess.Popen(
            [sys.executable, "-m", "gcs.cli.main", "fly", str(REPO / "missions" / "square.yaml"), "--connect",
             f"udpin:127.0.0.1:{API + instance}", "--log", str(tmp_path / "fence.mcap"), "--json",
             "--vehicle-fence", "off",  # the mission's own (8 m) fence would replace the one set here
             # The vehicle's heartbeat says it left OFFBOARD up to a second after it did, while the plan
             # runs on: the default 1 m abort would race it (exit 10 or 12 by the heartbeat's phase).
             "--max-error", "5"],
            cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        )  # fmt: skip
        assert ground.wait(lambda: ground.mode == "OFFBOARD", 60), ground.history
        assert ground.wait(lambda: ground.mode == "AUTO.LAND", 30), (ground.history, ground.texts)
        assert any("geofence" in t for t in ground.texts), ground.texts
        assert ground.wait(lambda: not ground.armed, 30), (ground.history, ground.texts)
        out, err = fly.communicate(timeout=30)
        assert fly.returncode == ExitCode.LEFT_OFFBOARD, err
        summary = json.loads(out)
        assert summary["result"].startswith("aborted: the vehicle left OFFBOARD (now AUTO.LAND)"), summary
        # ... and the user is told why, in the vehicle's own words
        assert "Failsafe: geofence breach, land" in summary["vehicle_messages"], summary["vehicle_messages"]
    finally:
        stop(fly, sim)
        ground.close()
    modes = ground.history
    assert modes[modes.index("OFFBOARD") + 1] == "AUTO.LAND"  # straight from OFFBOARD to land
    # It failed safe at the fence (telemetry at 30 Hz lags a few cm), not at the mission's 4 m, and stopped
    # within a braking distance beyond it.
    breach_hor_m = ground.text_hor_m("geofence")  # how far from home when it said "geofence"
    assert breach_hor_m is not None
    assert FENCE_RADIUS_M - 0.2 <= breach_hor_m < FENCE_RADIUS_M + 0.2, breach_hor_m
    assert ground.max_hor_m < FENCE_RADIUS_M + 1.0, ground.max_hor_m


def test_gcs_fly_sets_the_mission_fence_on_the_vehicle_before_arming_and_restores_it(tmp_path: Path) -> None:
    """The square mission declares an 8 m cylinder with a 4 m ceiling: gcs fly must put it on the vehicle
    (PARAM_SET, read back) before it arms, fly, and after the vehicle disarms put back what was there. The
    vehicle broadcasts every parameter change on all its links, so a second ground link sees each one."""
    instance = free_instance(100)
    ground = GroundLink.bundled(instance)
    sim = start_sim(instance, speed=1)
    fly: subprocess.Popen[str] | None = None
    try:
        assert ground.wait(lambda: ground.mode != "", 30), "no heartbeat from the vehicle"
        assert ground.set_param("GF_MAX_VER_DIST", 50.0), ground.params  # "before": not the default 0
        fly = subprocess.Popen(
            [sys.executable, "-m", "gcs.cli.main", "fly", str(REPO / "missions" / "square.yaml"), "--connect",
             f"udpin:127.0.0.1:{API + instance}", "--log", str(tmp_path / "fenced.mcap"), "--json"],
            cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        )  # fmt: skip
        assert ground.wait(lambda: fly.poll() is not None, 120), "gcs fly did not finish"
        out, err = fly.communicate(timeout=30)
        ground.wait(lambda: False, 0.5)  # the last broadcasts
    finally:
        stop(fly, sim)
        ground.close()
    assert fly.returncode == 0, err
    summary = json.loads(out)
    assert summary["vehicle_fence"]["set"] == {"GF_MAX_HOR_DIST": 8.0, "GF_MAX_VER_DIST": 4.0}, summary
    assert summary["vehicle_fence"]["before"] == {"GF_MAX_HOR_DIST": 0.0, "GF_MAX_VER_DIST": 50.0}
    assert summary["vehicle_fence"]["restored"] is True
    hist = [(name, value, armed) for name, value, armed in ground.param_history if name.startswith("GF_MAX")]
    set_radius = [i for i, h in enumerate(hist) if h[:2] == ("GF_MAX_HOR_DIST", 8.0)]
    set_ceiling = [i for i, h in enumerate(hist) if h[:2] == ("GF_MAX_VER_DIST", 4.0)]
    assert set_radius, hist
    assert set_ceiling, hist
    assert not hist[set_radius[0]][2], hist  # set while still disarmed
    assert not hist[set_ceiling[0]][2], hist
    # ... and put back after it disarmed, the last word on each
    assert hist[-2:] == [("GF_MAX_VER_DIST", 50.0, False), ("GF_MAX_HOR_DIST", 0.0, False)], hist  # reversed
    assert "OFFBOARD" in ground.history, ground.history  # between the two, it flew
    assert ground.ever_armed
