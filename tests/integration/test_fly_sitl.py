"""`gcs fly` against the real autopilots: ArduCopter SITL and PX4 SITL (SIH) from ``../shared/sitl``.

Each test starts one autopilot (rig/sitl.py: its own temporary directory, ports and process group, ready
when its own messages say so), flies on it as a user would — ``gcs fly MISSION --connect …`` as a
subprocess — and watches it on a second link the way a second ground station would (no HEARTBEATs of its
own, so it never counts as a GCS):

1. square and warehouse, position and attitude mode, each mission twice in a row on the running autopilot
   (the second warehouse starts where the first ended: the transfer phase is flown): completed,
   landed within 0.5 m of the final waypoint, tracking of the vehicle's reported position within bounds,
   and afterwards every parameter gcs set back as it was and the vehicle in its mode of before;
   The warehouse's polygon fence goes up by the MAVLink fence protocol on every warehouse flight, the first
   warehouse flight puts the plan on the vehicle as its mission (``--upload-mission``); both are read back
   and put back, and a reader of the test's own (rig GroundLink.download) finds the vehicle's lists as
   they were afterwards;
2. ``--no-land`` (with ``--upload-mission``): gcs exits and the vehicle still hovers at the final waypoint
   10 s later, holding the plan's mission and fence, which the test's reader downloads and checks against
   the mission file's waypoints and fence placed about the vehicle's origin with WGS-84's radii;
3. gcs killed (SIGKILL) mid-flight: the vehicle lands by itself within its loss timeout plus a few seconds.

The SITLs run faster than real time (ArduCopter ``--speedup``, PX4 ``PX4_SIM_SPEED_FACTOR``) and gcs with the
same ``--sim-speed``: every duration below is in vehicle seconds unless it says wall. Skipped, with the
reason, where ``../shared/sitl`` is absent.
"""

from __future__ import annotations

import json
import math
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from rig.sitl import ArduCopterSitl, Px4Sitl, Sitl, sitl_missing_reason
from rig.watch import GroundLink
from tests.scene_checks import assert_tree, records

REPO = Path(__file__).resolve().parents[2]
# Vehicle time runs this many times real time (gcs's --sim-speed alike). ArduCopter flies the same at 4x as at
# 1x on an idle machine, but not on a busy one: with two other processes spinning on this 2-core box, a stall
# of gcs of 0.25 s wall is a second of vehicle time at 4x, beyond GUID_TIMEOUT (measured: square position RMS
# 12.7 cm, peak 44 cm); PX4's position loop on SIH lags more at 4x (warehouse peak 0.31 m against 0.27 m at
# 1x). Both at 2x.
SPEEDS = {"arducopter": 2.0, "px4": 2.0}
OBSERVER_SYSID = 251

# (mission, mode) in flight order: each mission twice in a row on the same autopilot. The square starts and
# ends at the origin; the warehouse ends at (6, 6), so its second flight begins with a transfer (and the
# square's 8 m fence would refuse a flight from there).
FLIGHTS = [
    ("square", "position"),
    ("square", "attitude"),
    ("warehouse", "position"),
    ("warehouse", "attitude"),
]

# Tracking of the vehicle's reported position over every phase (RMS, max), m. The bound is
# 8 / 20 cm, asserted where it is met; elsewhere the measured figures plus about a quarter, as a regression
# guard. Measured (docs/flying.md; ArduCopter at 4x, PX4 at 2x, four runs each): ArduCopter position
# 3.5-6.1 / 6.2-9.2 cm, attitude warehouse 6.5-6.7 / 14.0-15.3 cm, attitude square 10.8-10.9 / 21.2-21.8
# cm (the drag of the model against the SITL's: disturbance estimation, the next issue, closes it); PX4
# SIH low-noise attitude 12.0-19.4 / 23-35 cm, position 18.5-20.9 / 30-41 cm (SIH's 1 kg quad with
# 1 N·s/m of drag against the default model's 0.468 kg and 0.25 N·s/m).
BOUNDS: dict[tuple[str, str, str], tuple[float, float]] = {
    ("arducopter", "square", "position"): (0.08, 0.20),
    ("arducopter", "square", "attitude"): (0.08, 0.15),
    ("arducopter", "warehouse", "position"): (0.08, 0.20),
    ("arducopter", "warehouse", "attitude"): (0.06, 0.15),
    ("px4", "square", "position"): (0.27, 0.52),
    ("px4", "square", "attitude"): (0.24, 0.44),
    ("px4", "warehouse", "position"): (0.25, 0.42),
    ("px4", "warehouse", "attitude"): (0.17, 0.35),
}
# PX4's own position loop lags SIH's 1 N·s/m of drag by up to 0.27-0.31 m on the warehouse's 0.3 m corridor,
# where gcs's default abort is the corridor's width: the abort is allowed a little more here, and the
# disturbance estimation of the next issue closes the gap (docs/flying.md).
EXTRA: dict[tuple[str, str, str], tuple[str, ...]] = {
    ("px4", "warehouse", "position"): ("--max-error", "0.5")
}


def _skip_unless(kind: str) -> None:
    reason = sitl_missing_reason(kind)
    if reason is not None:
        pytest.skip(reason)


def _port(connection: str) -> int:
    return int(connection.rsplit(":", 1)[1])


def _observer(sitl: Sitl, *, ardupilot_: bool) -> GroundLink:
    """A second ground station's view of the vehicle (mode, armed, position), on the SITL's observer link:
    ArduCopter's SERIAL1 (TCP), PX4's GCS link (UDP). It asks for LOCAL_POSITION_NED at 10 Hz on its own
    link and sends no HEARTBEAT (a heartbeat would count as a ground station and keep a GCS failsafe from
    firing)."""
    port = _port(sitl.observer_connection)
    kw: dict[str, Any] = {"sysid": sitl.sysid, "source": (OBSERVER_SYSID, 190), "position_interval_us": 1e5}
    return GroundLink.tcp(port, **kw) if ardupilot_ else GroundLink.udp(port, **kw)


def _fly(sitl: Sitl, speed: float, mission: str, mode: str, log: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "gcs.cli.main", "fly", str(REPO / "missions" / f"{mission}.yaml"),
            "--connect", sitl.connection, "--mode", mode, "--sim-speed", f"{speed:g}", "--log", str(log),
            "--json", *extra]  # fmt: skip


def _run(cmd: list[str], timeout_wall_s: float = 300.0) -> dict[str, Any]:
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_wall_s, cwd=REPO, check=False)
    assert res.stdout, res.stderr
    summary: dict[str, Any] = json.loads(res.stdout)
    summary["_returncode"], summary["_stderr"] = res.returncode, res.stderr
    return summary


def _diagnosis(kind: str, mission: str, mode: str, s: dict[str, Any], obs: GroundLink) -> str:
    """What a failed assertion shows: enough of the flight to tell what happened without its log (CI keeps
    none): the result, the modes, the estimator resets gcs followed, the origin, the errors by phase, the
    vehicle's own words (gcs's and the observer's, as far as it has read) and gcs's stderr."""
    keys = ("rms_error_m", "max_error_m", "landing_error_m", "modes", "estimator_resets", "origin_ned_m",
            "phases", "vehicle_messages", "streams_hz", "link", "log")  # fmt: skip
    lines = [f"{kind} {mission} {mode}: {s['result']}", *(f"  {k}: {s.get(k)}" for k in keys)]
    lines += [f"  observer heard: {obs.texts[-15:]}", f"  stderr: {s['_stderr'][-600:]}"]
    return "\n".join(lines)


def _check_the_logs_scene(log: Path, *, home_differs: bool) -> None:
    """The flight log of a real autopilot forms a scene (one frame tree, every frame reached from ``map``)
    with a GPS track from the vehicle's own fixes, and its home compared with the mission's: ArduCopter
    starts at the mission's (rig/sitl.py), PX4 SITL at its own (Montreal: a warning)."""
    f = records(log)
    assert_tree([f])
    fixes = [d for _, d in f["/vehicle/fix"]]
    assert len(fixes) > 20
    assert all((d["latitude"], d["longitude"]) != (0.0, 0.0) for d in fixes), "no fix is no point"
    assert f["/vehicle/home"], "the vehicle's HOME_POSITION is recorded"
    warned = [d["message"] for _, d in f["/events"] if "from the mission's home" in d["message"]]
    assert bool(warned) == home_differs, warned


WGS84_A, WGS84_E2 = 6378137.0, 6.69437999014e-3


def _ned_offset_m(lat0: float, lon0: float, lat: float, lon: float) -> np.ndarray:
    """North and east metres of (lat, lon) from (lat0, lon0), nearby, from the WGS-84 radii of curvature."""
    phi = math.radians(lat0)
    w = math.sqrt(1.0 - WGS84_E2 * math.sin(phi) ** 2)
    return np.array([math.radians(lat - lat0) * WGS84_A * (1.0 - WGS84_E2) / w**3,
                     math.radians(lon - lon0) * WGS84_A / w * math.cos(phi)])  # fmt: skip


def _check_lists_hold_the_plan(obs: GroundLink, s: dict[str, Any], *, ap: bool) -> None:
    """After a ``--no-land --upload-mission`` flight the vehicle still holds the plan: its mission is a
    take-off and the warehouse's waypoints (no landing), its fence the warehouse polygon, each point where
    the mission file puts it about the vehicle's origin (the summary's) plus the mission origin's place in
    the vehicle's frame."""
    import yaml

    doc = yaml.safe_load((REPO / "missions" / "warehouse.yaml").read_text())
    origin = s["vehicle_mission"]["origin"]
    off = np.array(s["origin_ned_m"][:2])

    def where(item: Any) -> np.ndarray:
        return _ned_offset_m(origin["lat_deg"], origin["lon_deg"], item.x * 1e-7, item.y * 1e-7) - off

    items = obs.download(mavlink.MAV_MISSION_TYPE_MISSION)[1 if ap else 0 :]  # ArduPilot's home first
    wps = doc["waypoints"]
    assert [i.command for i in items] == [mavlink.MAV_CMD_NAV_TAKEOFF] + [mavlink.MAV_CMD_NAV_WAYPOINT] * len(
        wps
    )
    for item, wp in zip(items[1:], wps, strict=True):
        np.testing.assert_allclose(where(item), [wp["y"], wp["x"]], atol=0.02)  # NED from ENU x, y
        assert abs(item.z - wp["z"]) < 0.011
    fence = obs.download(mavlink.MAV_MISSION_TYPE_FENCE)
    vertices = doc["fence"]["polygon"]["vertices"]
    assert [int(i.param1) for i in fence] == [len(vertices)] * len(vertices)
    for item, (x, y) in zip(fence, vertices, strict=True):
        np.testing.assert_allclose(where(item), [y, x], atol=0.02)


def _lists(obs: GroundLink) -> tuple[list[tuple[int, int, int]], list[tuple[int, int, int]]]:
    """The vehicle's mission (home left out) and fence as (command, lat, lon), by the test's own reader."""
    mission = [(i.command, i.x, i.y) for i in obs.download(mavlink.MAV_MISSION_TYPE_MISSION)]
    fence = [(i.command, i.x, i.y) for i in obs.download(mavlink.MAV_MISSION_TYPE_FENCE)]
    return mission, fence


def _final_ned(mission: str) -> np.ndarray:
    """The mission's last waypoint, NED, from the file itself (x east, y north, z up)."""
    import yaml

    wp = yaml.safe_load((REPO / "missions" / f"{mission}.yaml").read_text())["waypoints"][-1]
    return np.array([wp["y"], wp["x"], -wp["z"]])


PARAMS = {
    "arducopter": ["FS_GCS_ENABLE", "GUID_TIMEOUT", "GUID_OPTIONS", "FENCE_ENABLE", "FENCE_TYPE",
                   "FENCE_RADIUS", "FENCE_ALT_MAX"],
    "px4": ["COM_OBL_RC_ACT", "GF_MAX_HOR_DIST", "GF_MAX_VER_DIST"],  # FENCE_TYPE: the polygon bit
}  # fmt: skip


def _flights_then_faults(kind: str, sitl: Sitl, tmp_path: Path) -> None:
    ap = kind == "arducopter"
    name = "arducopter" if ap else "px4"
    speed = SPEEDS[name]
    # No rig readiness wait: the first gcs fly starts right after boot and must wait for the vehicle itself.
    before = sitl.read_params(PARAMS[name])
    obs = _observer(sitl, ardupilot_=ap)
    try:
        assert obs.wait(lambda: obs.mode != "", 10), "the observer hears no heartbeat"
        mode_before = obs.mode
        mission_before, fence_before = _lists(obs)
        rows = []
        for i, (mission, mode) in enumerate(FLIGHTS):
            upload = ("--upload-mission",) if i == 2 else ()
            s = _run(_fly(sitl, speed, mission, mode, tmp_path / f"{i}-{mission}-{mode}.mcap",
                          *EXTRA.get((name, mission, mode), ()), *upload))  # fmt: skip
            rows.append((mission, mode, s))
            what = _diagnosis(kind, mission, mode, s, obs)
            assert s["_returncode"] == 0, what
            assert s["result"] == "completed", what
            assert s["landing_error_m"] <= 0.5, what
            rms, peak = BOUNDS[(name, mission, mode)]
            assert s["rms_error_m"] <= rms, what
            assert s["max_error_m"] <= peak, what
            assert {"trajectory", "hold"} <= set(s["phases"]), s["phases"]
            if i == 3:  # the second warehouse starts where the first ended, at (6, 6): a transfer first
                assert s["phases"]["transfer"]["samples"] > 0, s["phases"]
            assert s["flight_params"]["restored"] or not s["flight_params"]["set"], s["flight_params"]
            if mission == "square":  # the square's fence goes on the vehicle for the flight
                assert s["vehicle_fence"]["restored"], s["vehicle_fence"]
            else:  # the warehouse's polygon by the fence protocol, read back and put back
                polygon = s["vehicle_fence"]["polygon"]
                assert polygon["verified"], s["vehicle_fence"]
                assert polygon["restored"], s["vehicle_fence"]
            if upload:
                assert s["vehicle_mission"]["verified"], s["vehicle_mission"]
                assert s["vehicle_mission"]["restored"], s["vehicle_mission"]
            if mode == "attitude":
                assert 0.2 < (s["hover_thrust"] or 0.0) < 0.7, s["thrust_model"]
        # Everything as it was: parameters, mode, mission and fence (ArduPilot's home, its item 0, moves to
        # where it armed, and is not there at all before its first fix: its list right after boot is empty).
        assert sitl.read_params(PARAMS[name]) == before
        mission_after, fence_after = _lists(obs)
        assert (mission_after[1:] if ap else mission_after) == (mission_before[1:] if ap else mission_before)
        assert fence_after == fence_before
        assert obs.wait(lambda: obs.mode == mode_before, 10), (obs.history, mode_before)
        _print_rows(kind, rows)
        _check_the_logs_scene(tmp_path / "0-square-position.mcap", home_differs=not ap)

        # --no-land: hovering at the final waypoint 10 s (vehicle time) after gcs has exited.
        s = _run(_fly(sitl, speed, "warehouse", "attitude", tmp_path / "no-land.mcap", "--no-land",
                      "--upload-mission"))  # fmt: skip
        assert s["_returncode"] == 0, s["_stderr"][-400:]
        assert s["result"] == "completed", s
        assert "still armed" in s["vehicle_mission"]["notes"][-1], s["vehicle_mission"]
        _check_lists_hold_the_plan(obs, s, ap=ap)
        obs.wait(lambda: False, 10.0 / speed)  # watched, 10 s (vehicle) after gcs exited
        obs.wait(lambda: False, 0.5)  # a fresh position
        final = _final_ned("warehouse") + np.array([0.0, 0.0, s["origin_ned_m"][2]])
        assert obs.armed, obs.history
        assert obs.mode == ("GUIDED" if ap else "HOLD"), obs.history
        assert float(np.linalg.norm(obs.pos_ned - final)) < 0.5, (obs.pos_ned, final)
        # The user lands it; what gcs set is back already (its failsafe would land it by itself otherwise).
        assert s["flight_params"]["restored"] or not s["flight_params"]["set"], s["flight_params"]
        obs.command(mavlink.MAV_CMD_NAV_LAND, 0, 0, 0, math.nan, math.nan, math.nan, math.nan)
        assert obs.wait(lambda: not obs.armed, 120 / speed + 10), obs.history

        # gcs killed mid-flight: the vehicle lands by itself.
        log = tmp_path / "killed.mcap"
        # Position mode: GUIDED integrates the last velocity and acceleration targets (the 24.8 m case).
        cmd = _fly(sitl, speed, "warehouse", "position", log, *EXTRA.get((name, "warehouse", "position"), ()))
        fly = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                               start_new_session=True)  # fmt: skip
        try:
            streaming = "GUIDED" if ap else "OFFBOARD"
            ground_z = float(obs.pos_ned[2])  # PX4's local z on the ground is not 0
            up = lambda: ground_z - obs.pos_ned[2] > 1.0  # noqa: E731
            assert obs.wait(lambda: obs.mode == streaming and obs.armed and up(), 120), obs.history
            obs.wait(lambda: False, 4.0 / speed)  # watched, 4 s (vehicle) into the stream
            fly.send_signal(signal.SIGKILL)
            fly.wait(timeout=10)
        finally:
            if fly.poll() is None:
                fly.kill()
                fly.wait(timeout=10)
        killed_at, at_kill = time.monotonic(), obs.pos_ned.copy()
        # ArduCopter: FS_GCS_TIMEOUT (5 s) after the last heartbeat, LAND; PX4: COM_OF_LOSS_T (1 s), then
        # COM_OBL_RC_ACT = 4 (Land) as gcs set it for the flight.
        timeout_s = (5.0 if ap else 1.0) + 3.0
        assert obs.wait(lambda: obs.mode in ("LAND", "AUTO.LAND"), timeout_s / speed + 2), obs.history
        landing_after_s = (time.monotonic() - killed_at) * speed
        assert obs.wait(lambda: not obs.armed, 90 / speed + 10), obs.history
        drift_m = float(np.linalg.norm((obs.pos_ned - at_kill)[:2]))
        assert drift_m < 3.0, (drift_m, obs.history)  # was 24.8 m (GUIDED extrapolated for 3 s)
        print(f"\n{kind}: killed mid-flight, landing after {landing_after_s:.1f} s, {drift_m:.2f} m from "
              "where "
              f"gcs died; modes {obs.history}")  # fmt: skip
    finally:
        obs.close()


def _print_rows(kind: str, rows: list[tuple[str, str, dict[str, Any]]]) -> None:
    print(f"\n{kind} (vehicle's reported position against the plan, every phase)")
    for mission, mode, s in rows:
        print(f"  {mission:9} {mode:8} RMS {s['rms_error_m'] * 100:5.1f} cm"
              f"  max {s['max_error_m'] * 100:5.1f} cm"
              f"  landed {s['landing_error_m'] * 100:5.1f} cm  {s['duration_s']:5.1f} s")  # fmt: skip


def test_arducopter_sitl_flies_every_mission_and_mode_and_fails_safe(tmp_path: Path) -> None:
    _skip_unless("arducopter")
    with ArduCopterSitl(speedup=SPEEDS["arducopter"]) as sitl:
        _flights_then_faults("arducopter", sitl, tmp_path)


def test_px4_sitl_flies_every_mission_and_mode_and_fails_safe(tmp_path: Path) -> None:
    _skip_unless("px4_lownoise")
    # NAV_DLL_ACT > 0, as on real vehicles: PX4 refuses to arm without a ground station's heartbeats.
    with Px4Sitl(speedup=SPEEDS["px4"], lownoise=True, params={"NAV_DLL_ACT": 3}) as sitl:
        _flights_then_faults("px4", sitl, tmp_path)
