"""QGroundControl ``.plan`` and ``QGC WPL 110`` ``.waypoints`` missions: read into the same Mission as YAML.

The strongest check: missions/qgc/square.plan and square.waypoints (the square of missions/square.yaml
around its home, without its times: QGC plans carry none) plan to the same trajectory as the same square
written in local x, y, z, within a millimetre. Every unsupported item is a located error naming it.
"""

from __future__ import annotations

import contextlib
import copy
import json
import math
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from gcs.errors import MissionError
from gcs.mission import load_mission, parse_mission
from gcs.mission.qgc_plan import parse_plan
from gcs.mission.wpl import parse_wpl

ROOT = Path(__file__).resolve().parents[2]
PLAN = ROOT / "missions" / "qgc" / "square.plan"
WPL = ROOT / "missions" / "qgc" / "square.waypoints"
SQUARE_LOCAL = """name: square
frame: enu
home: {lat: 47.3977, lon: 8.5456, alt: 488.0}
planner: {speed: 2.0}
fence: {cylinder: {radius: 8}}
waypoints:
  - {x: 0, y: 0, z: 1.5, yaw_deg: 0}
  - {x: 4, y: 0, z: 2.0, yaw_deg: 90}
  - {x: 4, y: 4, z: 2.0, hold_s: 1}
  - {x: 0, y: 4, z: 1.5}
  - {x: 0, y: 0, z: 1.5, yaw_deg: 0}
"""


def _max_difference_m(a: Any, b: Any) -> float:
    t = np.linspace(0.0, a.duration, 2001)
    return float(np.max(np.linalg.norm(a.position(t) - b.position(t), axis=-1)))


@pytest.mark.parametrize("path", [PLAN, WPL], ids=["plan", "waypoints"])
def test_qgc_square_plans_as_the_local_square(path: Path) -> None:
    import gcs

    mission = load_mission(path)
    local = parse_mission(SQUARE_LOCAL, source="square.yaml")
    assert mission.name == "square"
    assert mission.fence == (local.fence if path == PLAN else None)  # a WPL file has no fence
    assert mission.planner == local.planner
    for a, b in zip(mission.waypoints, local.waypoints, strict=True):
        assert math.dist(a.pos_m, b.pos_m) < 1e-4
        assert math.remainder(a.yaw_rad - b.yaw_rad, 2 * math.pi) == pytest.approx(0.0, abs=1e-12)
        assert a.stop == b.stop
        assert a.hold_s == b.hold_s  # the third corner's 1 s hold time (p1)
    assert [w.line for w in mission.waypoints] == (
        [43, 62, 81, 100, 119] if path == PLAN else [3, 4, 5, 6, 7]
    )
    ours, theirs = gcs.plan(mission).trajectory, gcs.plan(local).trajectory
    assert ours.duration == pytest.approx(theirs.duration, abs=1e-4)  # µs: the files round to 1e-10°
    assert _max_difference_m(ours, theirs) < 1e-3  # measured 9.4 µm (the files round to 1e-10°)
    yaw_t = np.linspace(0.0, ours.duration, 2001)
    assert np.max(np.abs(ours.yaw_at(yaw_t) - theirs.yaw_at(yaw_t))) < 1e-4  # rad


def _plan() -> dict[str, Any]:
    doc = json.loads(PLAN.read_text())
    return copy.deepcopy(doc)


def _item(command: int, params: list[Any], frame: int = 3) -> dict[str, Any]:
    return {"autoContinue": True, "command": command, "frame": frame, "params": params, "type": "SimpleItem"}


def _error(doc: dict[str, Any]) -> str:
    with pytest.raises(MissionError) as err:
        parse_plan(json.dumps(doc, indent=4), source="m.plan")
    return str(err.value)


def test_unsupported_command_names_the_item_and_command() -> None:
    doc = _plan()
    doc["mission"]["items"][3] = _item(183, [1, 1500, 0, 0, 0, 0, 0], frame=2)
    msg = _error(doc)
    assert msg.startswith("m.plan:81:13: mission.items[3]: MAV_CMD_DO_SET_SERVO (183) is not supported; "
                          "supported: MAV_CMD_NAV_WAYPOINT (16)"), msg  # fmt: skip


def test_complex_item_frame_and_autocontinue_are_refused() -> None:
    doc = _plan()
    doc["mission"]["items"][2] = {"type": "ComplexItem", "complexItemType": "survey"}
    assert 'm.plan:62:13: mission.items[2]: the complex item "survey"' in _error(doc)
    doc = _plan()
    doc["mission"]["items"][3]["frame"] = 10
    doc["mission"]["items"][4]["autoContinue"] = False
    msg = _error(doc)
    assert "mission.items[3]: MAV_CMD_NAV_WAYPOINT (16) in MAV_FRAME_GLOBAL_TERRAIN_ALT (10)" in msg
    assert "mission.items[4]: MAV_CMD_NAV_WAYPOINT (16) with autocontinue 0" in msg


def test_land_loiter_and_amsl_frame() -> None:
    doc = _plan()
    items = doc["mission"]["items"]
    items[3]["params"][0] = 0.0  # no hold at the third corner...
    items[4] = _item(19, [5, 0, 0, 0, *items[4]["params"][4:6], 489.5], frame=0)  # ... a loiter at the fourth
    items.append(_item(21, [0, 0, 0, None, 0, 0, 0]))  # land where the last waypoint is
    m = parse_plan(json.dumps(doc), source="m.plan")
    assert [w.stop for w in m.waypoints] == [False, False, False, True, False, False]
    assert m.waypoints[3].z_m == pytest.approx(1.5, abs=1e-5)  # 489.5 AMSL = 1.5 above the 488 m home
    assert m.waypoints[-1].pos_m == pytest.approx((0.0, 0.0, 0.0), abs=1e-5)
    items.append(_item(16, [0, 0, 0, None, 47.3977, 8.5456, 2]))
    assert "after MAV_CMD_NAV_LAND (21) at mission.items[6]" in _error(doc)


def test_speed_home_and_json_errors() -> None:
    doc = _plan()
    doc["mission"]["items"].insert(3, _item(178, [1, 150, -1, 0, 0, 0, 0], frame=2))
    assert "mission.items[3]: (as waypoints[1].speed) expected a value <= 100, got 150" in _error(doc)
    doc = _plan()
    del doc["mission"]["items"][0]  # no DO_CHANGE_SPEED: the hover speed of a multirotor plan
    doc["mission"]["hoverSpeed"] = 1.25
    assert parse_plan(json.dumps(doc)).planner.speed_mps == 1.25
    doc["mission"]["hoverSpeed"] = 150
    speed_error = "m.plan:25:23: mission.hoverSpeed: (as planner.speed) expected a value <= 100, got 150"
    assert speed_error in _error(doc)
    doc["mission"]["hoverSpeed"] = 1.25
    doc["mission"]["plannedHomePosition"] = [97.0, 8.5, 488]
    assert "expected a home latitude in [-90, 90]" in _error(doc)
    del doc["mission"]["plannedHomePosition"]
    assert "mission: missing 'plannedHomePosition'" in _error(doc)
    doc = _plan()
    doc["mission"]["items"][1]["params"][4] = "47.3"
    assert "mission.items[1].params[4]: expected a number or null, got the string" in _error(doc)
    with pytest.raises(MissionError, match=r"x\.plan:2:16: not a QGroundControl plan: JSON syntax error"):
        parse_plan('{"fileType": "Plan",\n "mission": [1,', source="x.plan")
    with pytest.raises(MissionError, match=r'expected a QGroundControl plan \(fileType "Plan"\)'):
        parse_plan('{"fileType": "GeoFence"}', source="x.plan")


def test_geofence_circle_rectangle_and_refusals() -> None:
    doc = _plan()
    doc["geoFence"] = {"circles": [], "polygons": [{"inclusion": True, "version": 1, "polygon": [
        [47.3976, 8.5455], [47.3976, 8.5458], [47.3979, 8.5458], [47.3979, 8.5455]]}]}  # fmt: skip
    fence = parse_plan(json.dumps(doc)).fence
    assert fence is not None
    assert fence.box is not None
    assert fence.box[0] == pytest.approx((-7.55, 15.10), abs=0.01)  # 1e-4 deg of longitude at 47.4° N
    assert fence.box[1] == pytest.approx((-11.12, 22.24), abs=0.01)
    assert fence.box[2] is None
    doc["geoFence"]["polygons"][0]["polygon"][2] = [47.3980, 8.5459]  # not a rectangle: a polygon fence
    fence = parse_plan(json.dumps(doc)).fence
    assert fence is not None
    assert fence.shape == "polygon"
    assert fence.polygon is not None
    expected = [(-7.55, -11.12), (15.10, -11.12), (22.65, 33.36), (-7.55, 22.24)]  # counter-clockwise
    np.testing.assert_allclose(fence.polygon, expected, atol=0.01)
    doc["geoFence"]["polygons"][0]["polygon"].append([47.3976, 8.5455])  # a closing vertex: dropped
    assert parse_plan(json.dumps(doc)).fence == fence
    doc["geoFence"]["polygons"][0]["polygon"][1:3] = [[47.3980, 8.5459], [47.3976, 8.5458]]  # a bow tie
    assert "geoFence.polygons[0]: (as fence.polygon.vertices[" in _error(doc)
    assert "expected a simple polygon" in _error(doc)
    doc = _plan()
    doc["geoFence"]["circles"][0]["circle"]["center"] = [47.3978, 8.5456]
    assert "geoFence.circles[0]: a geofence circle centred 11.1 m from home" in _error(doc)
    doc["geoFence"]["circles"][0]["inclusion"] = False
    assert "an exclusion circle is not supported" in _error(doc)
    doc = _plan()
    doc["geoFence"]["circles"][0]["circle"]["radius"] = 3  # the square's corners lie 5.66 m out
    assert "outside the fence" in _error(doc)


def test_validation_is_the_yaml_loaders_and_located_in_the_plan() -> None:
    doc = _plan()
    doc["mission"]["items"][2]["params"][4:6] = doc["mission"]["items"][1]["params"][4:6]
    doc["mission"]["items"][2]["params"][3] = None
    doc["mission"]["items"][2]["params"][6] = 1.5  # the same as the take-off: a zero-length segment
    msg = _error(doc)
    assert "m.plan:62:13: mission.items[2]: (as waypoints[1]) same position" in msg, msg


SQUARE_WPL = WPL.read_text()


def _wpl_error(text: str) -> str:
    with pytest.raises(MissionError) as err:
        parse_wpl(text, source="m.waypoints")
    return str(err.value)


def test_wpl_errors_are_located() -> None:
    lines = SQUARE_WPL.splitlines()
    bad = [*lines[:3], lines[3].replace("\t16\t", "\t183\t", 1), *lines[4:]]
    assert "m.waypoints:4:1: item 2: MAV_CMD_DO_SET_SERVO (183) is not supported" in _wpl_error(
        "\n".join(bad)
    )
    assert "m.waypoints:1:1: expected the first line 'QGC WPL 110'" in _wpl_error("QGC WPL 100\n" + lines[1])
    short = "\n".join([*lines[:2], "1\t0\t3\t16\t0\t0"])
    assert "m.waypoints:3:1: item 1: expected 12 fields" in _wpl_error(short)
    word = "\n".join([*lines[:2], lines[2].replace("47.3977000000", "north", 1)])
    assert "m.waypoints:3:55: item 1.lat: expected a number, got 'north'" in _wpl_error(word)
    skipped = "\n".join([*lines[:2], lines[3]])
    assert "m.waypoints:3:1: item 1: expected item index 1, got 2" in _wpl_error(skipped)
    assert "m.waypoints:1:1: home (item 0): the plan has no home position" in _wpl_error("QGC WPL 110\n")
    assert "expected at least 2 positions" in _wpl_error("\n".join(lines[:3]))


def test_wpl_yaw_zero_is_unset_and_360_is_north() -> None:
    m = parse_wpl(SQUARE_WPL)
    assert [round(math.degrees(w.yaw_rad)) for w in m.waypoints] == [0, 90, 90, 90, 0]


@pytest.mark.parametrize("suffix", [".plan", ".waypoints"])
def test_cli_plan_reports_a_bad_file_and_exits_2(tmp_path: Path, suffix: str) -> None:
    source = PLAN if suffix == ".plan" else WPL
    bad = tmp_path / f"bad{suffix}"
    bad.write_text(source.read_text().replace("\t16\t", "\t183\t").replace('"command": 16', '"command": 183'))
    out = subprocess.run([sys.executable, "-m", "gcs.cli.main", "plan", str(bad)], capture_output=True,
                         text=True, timeout=120, check=False)  # fmt: skip
    assert out.returncode == 2, out.stderr
    assert "MAV_CMD_DO_SET_SERVO (183) is not supported" in out.stderr
    assert "Traceback" not in out.stderr


def test_mutated_files_are_mission_errors_never_crashes() -> None:
    import random
    import re

    rng = random.Random(15)
    tokens = ["null", '"x"', "[]", "{}", "1e400", "-1", "0", "NaN", "Infinity", "true", "[1,2]", '{"a":1}',
              "99999999999999999999999", "0.5", '"SimpleItem"', '"ComplexItem"']  # fmt: skip
    value = re.compile(r'-?\d+(\.\d+)?|null|true|false|"[^"]*"')
    text = PLAN.read_text()
    for _ in range(300):
        s = text
        for _ in range(rng.randint(1, 3)):
            a, b = rng.choice([m.span() for m in value.finditer(s)])
            s = s[:a] + rng.choice(tokens) + s[b:]
        with contextlib.suppress(MissionError):
            parse_plan(s, source="f.plan")
    for _ in range(300):
        rows = SQUARE_WPL.splitlines()
        for _ in range(rng.randint(1, 3)):
            r = rng.randrange(len(rows))
            fields = rows[r].split("\t")
            fields[rng.randrange(len(fields))] = rng.choice(
                ["nan", "inf", "-1", "0", "1e400", "x", "183", "2", "1.5", ""]
            )
            rows[r] = "\t".join(fields)
        with contextlib.suppress(MissionError):
            parse_wpl("\r\n".join(rows), source="f.waypoints")
    with pytest.raises(MissionError, match="nested too deeply"):
        parse_plan("[" * 100_000)
