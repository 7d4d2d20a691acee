"""The library API (gcs.plan, gcs.fly): what ``gcs plan --json`` reports, and a flight's composition against
a link that never answers (no sockets, a clock that only moves when the link waits)."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

import gcs
from gcs.clock import ManualClock, WallClock
from gcs.errors import InfeasibleTrajectory, MissionError, PlanningError
from gcs.exitcode import ExitCode
from gcs.mission import load_mission, parse_mission
from gcs.recorder import RecorderError, check, inspect

REPO = Path(__file__).resolve().parents[2]
SQUARE = REPO / "missions" / "square.yaml"
WAREHOUSE = REPO / "missions" / "warehouse.yaml"


def cli_plan(*args: str | Path) -> dict[str, Any]:
    res = subprocess.run([sys.executable, "-m", "gcs.cli.main", "plan", *map(str, args), "--json"],
                         capture_output=True, text=True, timeout=120, cwd=REPO, check=False)  # fmt: skip
    assert res.stdout, res.stderr
    info: dict[str, Any] = json.loads(res.stdout)
    return info


TIMES = ("solve_ms", "feasibility_ms", "scaling_ms")


def same(api: dict[str, Any], cli: dict[str, Any]) -> None:
    """Equal but for the planning times, compared as JSON (exact floats, NaN equal to NaN)."""
    a = {k: v for k, v in api.items() if k not in TIMES}
    c = {k: v for k, v in cli.items() if k not in TIMES}
    assert json.dumps(a, sort_keys=True) == json.dumps(c, sort_keys=True)


def _limited(tmp_path: Path) -> Path:
    text = SQUARE.read_text().replace("limits: {velocity: 5.0, acceleration: 4.0}",
                                      "limits: {velocity: 1.5, tilt_deg: 10}")  # fmt: skip
    path = tmp_path / "limited.yaml"
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    ("mission", "kwargs", "flags"),
    [
        (SQUARE, {}, []),
        (WAREHOUSE, {}, []),  # corridors, untimed, a fence
        (SQUARE, {"method": "septic"}, ["--method", "septic"]),
        (SQUARE, {"method": "linear", "feasibility": False}, ["--method", "linear", "--no-feasibility"]),
    ],
    ids=["square", "warehouse", "method", "no-feasibility"],
)
def test_gcs_plan_is_what_the_command_reports(
    mission: Path, kwargs: dict[str, Any], flags: list[str]
) -> None:
    plan = gcs.plan(mission, **kwargs)
    assert plan.summary()["solve_ms"] == plan.solve_ms > 0
    assert plan.summary()["feasibility_ms"] == plan.feasibility_ms >= 0
    assert plan.summary()["scaling_ms"] == plan.scaling_ms >= 0
    same(plan.summary(), cli_plan(mission, *flags))


def test_the_planning_time_is_split_into_solve_feasibility_and_scaling(tmp_path: Path) -> None:
    scaled = gcs.plan(_limited(tmp_path))
    assert scaled.time_scale > 1.0  # re-solved at other segment times: the search took time
    assert scaled.solve_ms > 0
    assert scaled.feasibility_ms > 0
    assert scaled.scaling_ms > 0
    unscaled = gcs.plan(_limited(tmp_path), scale=False)
    assert unscaled.feasibility_ms > 0
    assert unscaled.scaling_ms == 0.0  # no search
    unchecked = gcs.plan(SQUARE, feasibility=False)
    assert unchecked.solve_ms > 0
    assert unchecked.feasibility_ms == 0.0  # nothing checked
    assert unchecked.scaling_ms == 0.0  # nothing scaled


def test_time_scaling_is_reported_as_the_command_does(tmp_path: Path) -> None:
    path = _limited(tmp_path)
    plan = gcs.plan(path)
    assert plan.feasible is True
    assert plan.time_scale > 1.0  # slowed down to meet the 1.5 m/s and 10° limits
    assert plan.trajectory.duration == pytest.approx(12.0 * plan.time_scale)
    same(plan.summary(), cli_plan(path))


def test_unscaled_the_plan_says_what_is_broken_and_the_command_exits_3(tmp_path: Path) -> None:
    path = _limited(tmp_path)
    plan = gcs.plan(path, scale=False)
    assert plan.feasible is False
    assert plan.time_scale == 1.0
    assert any("speed 2.36 m/s at t=2.170 s is above its limit 1.5 m/s" in v for v in plan.violations)
    same(plan.summary(), cli_plan(path, "--no-scale"))  # printed before the exit 3
    with pytest.raises(InfeasibleTrajectory, match="speed"):
        gcs.fly(plan, link=_Silent())  # not flown


def test_a_mission_object_plans_like_its_file() -> None:
    from_file = gcs.plan(SQUARE)
    inline = gcs.plan(parse_mission(SQUARE.read_text(), source=str(SQUARE)))
    loaded = gcs.plan(load_mission(SQUARE))
    untimed = dict.fromkeys(TIMES, 0)
    assert from_file.summary() | untimed == inline.summary() | untimed
    assert loaded.trajectory.to_json() == from_file.trajectory.to_json()
    assert from_file.vehicle.name == "default"
    assert from_file.vehicle_file is None


def test_the_typed_errors_carry_their_exit_codes(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text(SQUARE.read_text().replace("t: 6.0", "t: 2.0"))
    with pytest.raises(MissionError) as err:
        gcs.plan(bad)
    assert err.value.exit_code == ExitCode.USAGE
    assert "waypoints[2].t" in str(err.value)
    lines = ["planner: {method: global_poly}", "waypoints:"] + [
        f"  - {{x: {i}, y: 0, z: 1}}" for i in range(40)
    ]
    with pytest.raises(PlanningError, match="Runge") as perr:
        gcs.plan(parse_mission("\n".join(lines)))
    assert perr.value.exit_code == ExitCode.UNPLANNABLE


def test_import_gcs_is_light_and_the_api_is_there() -> None:
    code = (
        "import sys, gcs\n"
        "heavy = [m for m in ('numpy', 'pymavlink', 'gcs.api', 'gcs.offboard') if m in sys.modules]\n"
        "assert not heavy, heavy\n"
        "import gcs.plan_api\n"
        "assert gcs.plan is gcs.plan_api.plan\n"
        "assert 'gcs.offboard.flight' not in sys.modules  # planning does not import the flight\n"
        "assert gcs.fly is __import__('gcs.fly_api').fly_api.fly\n"
        "print(sorted(set(gcs.__all__) - set(dir(gcs))))\n"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, cwd=REPO,
                         check=False)  # fmt: skip
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == "[]"
    with pytest.raises(AttributeError):
        gcs.nothing_of_that_name  # noqa: B018


class _Silent:
    """A transport nobody answers; it keeps the flight's time (a ManualClock moved by its waits), as a
    lockstep link does."""

    def __init__(self) -> None:
        self.clock = ManualClock()
        self.sent: list[bytes] = []
        self.closed = False

    def send(self, data: bytes) -> None:
        self.sent.append(data)

    def recv(self, timeout_s: float) -> bytes | None:
        self.clock.advance(timeout_s)
        return None

    def close(self) -> None:
        self.closed = True


def test_an_aborted_flight_raises_with_its_summary_and_exit_code(tmp_path: Path) -> None:
    link, log = _Silent(), tmp_path / "f.mcap"
    options = gcs.default_options(SQUARE, link=link, discovery_timeout_s=3.0)
    aborted: list[gcs.FlightAborted] = []
    with pytest.raises(gcs.FlightAborted, match="no heartbeat") as err:
        gcs.fly(SQUARE, link=link, recorder=log, options=options, on_abort=aborted.append)
    assert err.value.exit_code == ExitCode.PREFLIGHT
    assert aborted == [err.value]
    summary = err.value.summary
    assert isinstance(summary, gcs.FlightSummary)
    assert summary.result.startswith("aborted: no heartbeat")
    assert summary.log == str(log)
    assert summary.log_error is None
    assert summary.link["datagrams"] == 0
    info = dataclasses.asdict(summary)
    assert list(info) == [f.name for f in dataclasses.fields(gcs.FlightSummary)]
    json.dumps(info)  # what gcs fly --json prints
    assert 3.0 <= link.clock.monotonic() < 4.0  # the link's clock was the flight's
    assert link.sent
    assert not link.closed
    assert inspect(log).finished
    assert check(log).ok
    topics = {c.topic for c in inspect(log).channels}
    assert {"/plan/trajectory", "/mavlink/out", "/events"} <= topics
    assert not (tmp_path / "f-vehicle.mcap").exists()  # no bundled vehicle, no vehicle log


def test_no_recorder_writes_nothing(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    options = gcs.default_options(SQUARE, link="x", discovery_timeout_s=1.0)
    with pytest.raises(gcs.FlightAborted) as err:
        gcs.fly(SQUARE, link=_Silent(), options=options)
    assert err.value.summary is not None
    assert err.value.summary.log is None
    assert list(tmp_path.iterdir()) == []


def test_default_options_are_the_missions() -> None:
    square = gcs.default_options(SQUARE)  # the bundled vehicle
    assert square.vehicle_fence == load_mission(SQUARE).fence
    assert square.max_error_m == 1.0
    assert square.drag_known
    assert square.discovery_timeout_s == 10.0
    fast = gcs.default_options(SQUARE, sim=gcs.SimOptions(speed=4), mode="position")
    assert fast.discovery_timeout_s == 40.0
    assert fast.mode == "position"
    connected = gcs.default_options(WAREHOUSE, link="udpin:127.0.0.1:14540")
    assert not connected.drag_known  # the default file does not describe a vehicle connected to
    corridor = load_mission(WAREHOUSE).planner.corridor
    assert corridor is not None
    assert connected.max_error_m == corridor.width_m


def test_arguments_that_do_not_go_together_are_refused_before_anything_starts(tmp_path: Path) -> None:
    link = _Silent()
    with pytest.raises(gcs.FlyUsageError, match="bundled vehicle"):
        gcs.fly(SQUARE, link=link, sim=gcs.SimOptions(speed=2))
    with pytest.raises(ValueError, match="own clock"):
        gcs.fly(SQUARE, link=link, clock=WallClock())
    with pytest.raises(ValueError, match="bundled vehicle brings its clock"):
        gcs.fly(SQUARE, clock=WallClock())
    with pytest.raises(gcs.FlyUsageError, match="signing key"):
        gcs.fly(SQUARE, sim=gcs.SimOptions(require_signing=True))
    with pytest.raises(gcs.FlyUsageError, match="32 bytes"):
        gcs.fly(SQUARE, link=link, signing_key=b"short")
    with pytest.raises(PlanningError, match="not checked"):
        gcs.fly(gcs.plan(SQUARE, feasibility=False), link=link)
    bad = tmp_path / "bad.yml"
    bad.write_text("wind:\n  mean_ned_mps: [1.0, 2.0]\n")
    with pytest.raises(gcs.ScenarioFileError, match=r"bad\.yml:2"):
        gcs.fly(SQUARE, sim=gcs.SimOptions(scenario=bad))
    with pytest.raises(RecorderError, match="does not exist"):
        gcs.fly(SQUARE, link=link, recorder=tmp_path / "missing" / "f.mcap")
    assert link.sent == []
    assert not link.closed


def test_a_log_folder_gets_a_new_timestamped_log(tmp_path: Path) -> None:
    options = gcs.default_options(SQUARE, link="x", discovery_timeout_s=1.0)
    with pytest.raises(gcs.FlightAborted) as err:
        gcs.fly(SQUARE, link=_Silent(), options=options, recorder=gcs.LogFolder(tmp_path / "flights"))
    logs = list((tmp_path / "flights").iterdir())
    assert len(logs) == 1
    assert logs[0].name.endswith("-square.mcap")
    assert err.value.summary is not None
    assert err.value.summary.log == str(logs[0])
