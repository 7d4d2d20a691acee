"""The fleet file: what it reads, and every mistake located in the file that has it."""

from __future__ import annotations

from pathlib import Path

import pytest

from gcs.errors import FleetError, MissionError, MissionIssue
from gcs.fleet import is_fleet_file, load_fleet
from gcs.fleet.loader import MAX_VEHICLES

LINE = """name: line
frame: enu
waypoints:
  - {x: 0, y: 0, z: 2}
  - {x: 10, y: 0, z: 2}
"""
FLEET = """name: pair
separation_m: 2.0
frame: enu
vehicles:
  - {id: v1, sysid: 1, mission: line.yaml}
  - {id: v2, sysid: 2, mission: line.yaml, start_s: 0.5, offset: [0, 3, 0]}
  - id: v3
    connect: "udpin:127.0.0.1:14542"
    planner: {speed: 1.5}
    waypoints:
      - {x: 0, y: -5, z: 3}
      - {x: 0, y: 5, z: 3}
"""


def _write(tmp_path: Path, fleet: str, **files: str) -> Path:
    (tmp_path / "line.yaml").write_text(LINE)
    for name, text in files.items():
        (tmp_path / name).write_text(text)
    path = tmp_path / "fleet.yaml"
    path.write_text(fleet)
    return path


def _issues(path: Path) -> tuple[MissionIssue, ...]:
    with pytest.raises(MissionError) as info:
        load_fleet(path)
    return info.value.issues


def test_reads_vehicles_files_inline_offsets_and_starts(tmp_path: Path) -> None:
    fleet = load_fleet(_write(tmp_path, FLEET))
    assert fleet.name == "pair"
    assert fleet.separation_m == 2.0
    assert [v.id for v in fleet.vehicles] == ["v1", "v2", "v3"]
    v1, v2, v3 = fleet.vehicles
    assert (v1.sysid, v1.connect, v1.start_s, v1.offset_m) == (1, None, 0.0, (0.0, 0.0, 0.0))
    assert (v2.start_s, v2.offset_m) == (0.5, (0.0, 3.0, 0.0))
    assert v1.mission.name == "line"
    assert (v3.sysid, v3.connect) == (None, "udpin:127.0.0.1:14542")
    assert v3.mission.name == "v3"
    assert v3.mission.planner.speed_mps == 1.5
    assert [w.pos_m for w in v3.mission.waypoints] == [(0, -5, 3), (0, 5, 3)]
    assert v3.mission.source == str(tmp_path / "fleet.yaml")


def test_defaults(tmp_path: Path) -> None:
    fleet = load_fleet(_write(tmp_path, "vehicles:\n  - {id: a, sysid: 7, mission: line.yaml}\n"))
    assert fleet.name == "fleet"
    assert fleet.separation_m == 1.0
    assert fleet.frame == "enu"
    assert fleet.home is None


def test_is_fleet_file_tells_fleets_from_missions(tmp_path: Path, repo: Path) -> None:
    path = _write(tmp_path, FLEET)
    assert is_fleet_file(path)
    assert not is_fleet_file(tmp_path / "line.yaml")
    assert not is_fleet_file(tmp_path / "missing.yaml")
    assert not is_fleet_file(repo / "missions" / "qgc" / "square.plan")
    (tmp_path / "bad.yaml").write_text("vehicles: [\n")
    assert not is_fleet_file(tmp_path / "bad.yaml")


@pytest.mark.parametrize(
    ("old", "new", "at", "field", "words"),
    [
        ("sysid: 2,", "sysid: 256,", "256", "vehicles[1].sysid", "<= 255"),
        ("sysid: 2,", "sysid: 1.5,", "1.5", "vehicles[1].sysid", "whole number"),
        ("sysid: 2,", "sysid: 1,", "1, mission: line.yaml, start", "vehicles[1].sysid", "duplicate sysid 1"),
        ("id: v2,", "id: v1,", "v1, sysid: 2", "vehicles[1].id", "duplicate id 'v1'"),
        ("id: v2,", "id: 'v 2',", "'v 2'", "vehicles[1].id", "letters, digits"),
        ("start_s: 0.5", "start_s: -1", "-1", "vehicles[1].start_s", ">= 0"),
        ("offset: [0, 3, 0]", "offset: [0, 3]", "[0, 3]", "vehicles[1].offset", "[x, y, z]"),
        ("offset: [0, 3, 0]", "offset: [0, x, 0]", "x, 0]", "vehicles[1].offset[1]", "distance in m"),
        ("mission: line.yaml, start_s", "mission: nope.yaml, start_s", "nope", "vehicles[1].mission",
         "does not exist"),
        ("mission: line.yaml, start_s", "misson: line.yaml, start_s", "misson", "vehicles[1].misson",
         "did you mean 'mission'"),
        ("separation_m: 2.0", "separation_m: 0", "0\n", "separation_m", "> 0"),
        ("frame: enu", "frame: ecef", "ecef", "frame", "expected one of enu, ned"),
        ("udpin:127.0.0.1:14542", "udpin:127.0.0.1", '"udpin:127.0.0.1"', "vehicles[2].connect",
         "udpin:HOST:PORT"),
        ("{x: 0, y: 5, z: 3}", "{x: 0, y: 5, z: high}", "high", "vehicles[2].waypoints[1].z", "coordinate"),
        ("planner: {speed: 1.5}", "planner: {sped: 1.5}", "sped", "vehicles[2].planner.sped", "unknown key"),
        ("  - id: v3\n", "  - id: v3\n    mission: line.yaml\n", "- {x: 0, y: -5", "vehicles[2].waypoints",
         "not both"),
        ("sysid: 2,", "sysid: 2, sysid: 3,", "sysid: 3", "vehicles[1].sysid", "duplicate key"),
    ],
)  # fmt: skip
def test_mistakes_are_located_in_the_fleet_file(
    tmp_path: Path, old: str, new: str, at: str, field: str, words: str
) -> None:
    assert old in FLEET
    text = FLEET.replace(old, new)
    offset = text.index(at)
    line = text.count("\n", 0, offset) + 1
    col = offset - (text.rfind("\n", 0, offset) + 1) + 1
    issues = _issues(_write(tmp_path, text))
    hits = [i for i in issues if i.location.field == field]
    assert hits, [str(i) for i in issues]
    issue = hits[0]
    assert issue.location.file == str(tmp_path / "fleet.yaml")
    assert (issue.location.line, issue.location.column) == (line, col), str(issue)
    assert words in issue.message
    assert str(issue).startswith(f"{tmp_path / 'fleet.yaml'}:{line}:{col}: {field}: ")


def test_a_vehicle_needs_a_sysid_or_a_connection_and_a_mission(tmp_path: Path) -> None:
    issues = _issues(_write(tmp_path, "vehicles:\n  - {id: a}\n"))
    text = "\n".join(str(i) for i in issues)
    assert "vehicles[0]: expected 'sysid' (1..255) or 'connect'" in text
    assert "vehicles[0]: missing 'mission'" in text


def test_problems_in_a_mission_file_are_located_there(tmp_path: Path) -> None:
    bad = LINE.replace("{x: 10, y: 0, z: 2}", "{x: 10, y: 0, z: 2, speed: -3}")  # no negative speed
    issues = _issues(_write(tmp_path, FLEET, **{"line.yaml": bad}))
    assert any(i.location.file == str(tmp_path / "line.yaml") and i.location.line == 5 for i in issues)


def test_frames_and_homes_must_agree(tmp_path: Path) -> None:
    ned = LINE.replace("frame: enu", "frame: ned")
    issues = _issues(_write(tmp_path, FLEET.replace("line.yaml}", "ned.yaml}"), **{"ned.yaml": ned}))
    assert any("frame is NED" in i.message and i.location.field == "vehicles[0].mission" for i in issues)
    home_a = LINE + "home: {lat: 47.0, lon: 8.0, alt: 400}\n"
    home_b = LINE + "home: {lat: 47.001, lon: 8.0, alt: 400}\n"
    fleet = FLEET.replace("mission: line.yaml}", "mission: a.yaml}").replace(
        "mission: line.yaml, start", "mission: b.yaml, start"
    )
    issues = _issues(_write(tmp_path, fleet, **{"a.yaml": home_a, "b.yaml": home_b}))
    assert any(i.location.field == "vehicles[1].mission" and "not vehicles[0]'s home" in i.message
               for i in issues)  # fmt: skip
    same = load_fleet(_write(tmp_path, fleet, **{"a.yaml": home_a, "b.yaml": home_a}))
    assert same.home is not None
    assert same.home.lat_deg == 47.0
    fleet_home = "home: {lat: 47.0, lon: 8.0, alt: 400}\n" + fleet
    issues = _issues(_write(tmp_path, fleet_home, **{"a.yaml": home_a, "b.yaml": home_b}))
    assert any("not the fleet's home" in i.message for i in issues)


def test_an_inline_mission_reads_geodetic_waypoints_about_the_fleets_home(tmp_path: Path) -> None:
    text = """home: {lat: 47.3977, lon: 8.5456, alt: 488.0}
vehicles:
  - id: g
    sysid: 1
    waypoints:
      - {lat: 47.3977, lon: 8.5456, alt: 2}
      - {lat: 47.3978, lon: 8.5456, alt: 2}
"""
    v = load_fleet(_write(tmp_path, text)).vehicles[0]
    north = v.mission.waypoints[1].pos_m
    assert north[1] == pytest.approx(11.1, abs=0.1)
    assert north[2] == pytest.approx(2.0, abs=1e-3)


def test_too_many_vehicles_and_none(tmp_path: Path) -> None:
    many = "vehicles:\n" + "".join(
        f"  - {{id: v{i}, sysid: {i % 255 + 1}, mission: line.yaml}}\n" for i in range(MAX_VEHICLES + 1)
    )
    issues = _issues(_write(tmp_path, many))
    assert any(f"at most {MAX_VEHICLES} vehicles" in i.message for i in issues)
    assert any("at least 1 vehicle" in i.message for i in _issues(_write(tmp_path, "vehicles: []\n")))


def test_unknown_top_level_key_is_refused(tmp_path: Path) -> None:
    issues = _issues(_write(tmp_path, FLEET.replace("name: pair", "nmae: pair")))
    assert str(issues[0]).startswith(f"{tmp_path / 'fleet.yaml'}:1:1: nmae: unknown key 'nmae'")


def test_a_fleet_file_as_a_vehicles_mission_is_refused(tmp_path: Path) -> None:
    path = _write(tmp_path, FLEET)
    inner = FLEET.replace("mission: line.yaml}", "mission: fleet.yaml}")
    issues = _issues(_write(tmp_path, inner, **{"other.yaml": inner}))
    assert path.exists()
    assert any("is a fleet file, not a mission" in i.message for i in issues)


def test_duplicates_are_reported_with_the_other_problems(tmp_path: Path) -> None:
    text = FLEET.replace("sysid: 2,", "sysid: 1,").replace("planner: {speed: 1.5}", "planner: {speed: 0}")
    issues = _issues(_write(tmp_path, text))
    fields = {i.location.field for i in issues}
    assert {"vehicles[1].sysid", "vehicles[2].planner.speed"} <= fields


def test_the_error_is_a_fleet_error(tmp_path: Path) -> None:
    with pytest.raises(FleetError, match="vehicles"):
        load_fleet(_write(tmp_path, "vehicles: 3\n"))
    with pytest.raises(FleetError, match="YAML syntax error"):
        load_fleet(_write(tmp_path, "vehicles: [\n"))
    with pytest.raises(FleetError, match="file not found"):
        load_fleet(tmp_path / "none.yaml")


def test_is_fleet_text_sees_vehicles_however_spelled() -> None:
    from gcs.fleet.loader import is_fleet_text

    assert is_fleet_text("vehicles: []\n")
    assert is_fleet_text('"\\x76ehicles": []\n')  # an escape spells it: composed, found
    assert is_fleet_text("'vehicles': []\n")
    assert not is_fleet_text("name: a\nwaypoints: [{x: 0, y: 0, z: 1}]\n")
    assert not is_fleet_text("name: vehicles\n")  # a value, not a top-level key


def test_a_mission_that_cannot_name_vehicles_is_not_composed(monkeypatch: pytest.MonkeyPatch) -> None:
    import gcs.fleet.loader as fleet_loader

    def refuse(text: str, source: str) -> None:
        raise AssertionError("composed")

    monkeypatch.setattr(fleet_loader, "compose_located", refuse)
    assert not fleet_loader.is_fleet_text("name: a\nwaypoints: [{x: 0, y: 0, z: 1}]\n")
