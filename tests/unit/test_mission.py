"""Mission files: valid ones load in SI units; every class of invalid one gives a located error."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from gcs.errors import MissionError, MissionIssue
from gcs.fleet import is_fleet_file
from gcs.mission import load_mission, parse_mission

GOOD = """\
name: square
frame: enu
home: {lat: 47.3977, lon: 8.5456, alt: 488.0}
planner:
  method: min_snap
  yaw_method: min_accel
  speed: 2.0
  limits: {velocity: 5.0, acceleration: 4.0, yaw_rate_dps: 90}
waypoints:
  - {x: 0, y: 0, z: 1.5, yaw_deg: 0, t: 0}
  - {x: 4, y: 0, z: 2.0, yaw_deg: 90, t: 3.0}
  - {x: 4, y: 4, z: 2.0, t: 6.0, stop: true}
  - {x: 0, y: 4, z: 1.5, t: 9.0}
"""


def _issues(tmp_path: Path, text: str) -> list[MissionIssue]:
    path = tmp_path / "m.yaml"
    path.write_text(text)
    with pytest.raises(MissionError) as info:
        load_mission(path)
    for issue in info.value.issues:
        assert issue.location.file == str(path)
    return list(info.value.issues)


def _one(tmp_path: Path, text: str) -> MissionIssue:
    issues = _issues(tmp_path, text)
    assert len(issues) == 1, [str(i) for i in issues]
    return issues[0]


def test_good_mission_loads_in_si_units() -> None:
    m = parse_mission(GOOD, source="good.yaml")
    assert m.name == "square"
    assert m.timed
    assert len(m.waypoints) == 4
    assert m.waypoints[1].yaw_rad == pytest.approx(math.pi / 2)
    # yaw_deg defaults to the previous waypoint's yaw.
    assert m.waypoints[2].yaw_rad == pytest.approx(math.pi / 2)
    assert m.waypoints[2].stop
    assert m.planner.limits.yaw_rate_radps == pytest.approx(math.pi / 2)
    assert m.home is not None
    assert m.home.alt_m == 488.0
    assert m.waypoints[0].line == 10


def test_defaults_when_optional_sections_are_missing() -> None:
    m = parse_mission("waypoints:\n  - {x: 0, y: 0, z: 1}\n  - {x: 1, y: 0, z: 1}\n", source="<s>")
    assert m.frame == "enu"
    assert m.planner.method == "min_snap"
    assert not m.timed
    assert m.waypoints[0].yaw_rad == 0.0


def test_yaml_syntax_error_is_located(tmp_path: Path) -> None:
    issue = _one(tmp_path, "waypoints:\n  - {x: 0, y: 0, z: 1\n  - {x: 1}\n")
    assert "YAML syntax error" in issue.message
    assert issue.location.line == 3


def test_unknown_key_suggests_the_close_one(tmp_path: Path) -> None:
    text = GOOD.replace("speed: 2.0", "sped: 2.0")
    issue = _one(tmp_path, text)
    assert issue.location.field == "planner.sped"
    assert (issue.location.line, issue.location.column) == (7, 3)
    assert "did you mean 'speed'" in issue.message


def test_unknown_waypoint_key_is_located_on_its_line(tmp_path: Path) -> None:
    text = GOOD.replace("{x: 0, y: 4, z: 1.5, t: 9.0}", "{x: 0, y: 4, z: 1.5, t: 9.0, yaw: 3}")
    issue = _one(tmp_path, text)
    assert issue.location.field == "waypoints[3].yaw"
    assert issue.location.line == 13
    assert "did you mean 'yaw_deg'" in issue.message


def test_wrong_type_says_what_was_expected(tmp_path: Path) -> None:
    issue = _one(tmp_path, GOOD.replace("{x: 4, y: 0, z: 2.0,", "{x: four, y: 0, z: 2.0,"))
    assert issue.location.field == "waypoints[1].x"
    assert (issue.location.line, issue.location.column) == (11, 9)
    assert "expected a coordinate in metres" in issue.message
    assert "'four'" in issue.message


@pytest.mark.parametrize("bad", [".nan", ".inf", "-.inf"])
def test_nan_and_inf_are_rejected(tmp_path: Path, bad: str) -> None:
    issue = _one(tmp_path, GOOD.replace("z: 2.0, t: 6.0", f"z: {bad}, t: 6.0"))
    assert issue.location.field == "waypoints[2].z"
    assert "finite" in issue.message


def test_booleans_are_not_numbers(tmp_path: Path) -> None:
    issue = _one(tmp_path, GOOD.replace("speed: 2.0", "speed: true"))
    assert issue.location.field == "planner.speed"
    assert "a boolean" in issue.message


def test_missing_required_field(tmp_path: Path) -> None:
    issue = _one(tmp_path, GOOD.replace("{x: 0, y: 4, z: 1.5, t: 9.0}", "{x: 0, y: 4, t: 9.0}"))
    assert issue.location.field == "waypoints[3].z"
    assert "missing required key 'z'" in issue.message


def test_missing_waypoints_section(tmp_path: Path) -> None:
    issue = _one(tmp_path, "name: x\n")
    assert issue.location.field == "waypoints"
    assert "missing" in issue.message


@pytest.mark.parametrize("body", ["waypoints: []\n", "waypoints:\n  - {x: 0, y: 0, z: 0}\n"])
def test_fewer_than_two_waypoints(tmp_path: Path, body: str) -> None:
    issue = _one(tmp_path, body)
    assert issue.location.field == "waypoints"
    assert "at least 2 waypoints" in issue.message


def test_non_increasing_times(tmp_path: Path) -> None:
    issue = _one(tmp_path, GOOD.replace("t: 6.0", "t: 2.5"))
    assert issue.location.field == "waypoints[2].t"
    assert issue.location.line == 12
    assert "expected > 3" in issue.message


def test_first_time_must_be_zero(tmp_path: Path) -> None:
    issue = _one(tmp_path, GOOD.replace("yaw_deg: 0, t: 0}", "yaw_deg: 0, t: 1}"))
    assert issue.location.field == "waypoints[0].t"


def test_mixed_timed_and_untimed(tmp_path: Path) -> None:
    issue = _one(tmp_path, GOOD.replace(", t: 9.0}", "}"))
    assert issue.location.field == "waypoints[3].t"
    assert "every waypoint has 't' or none does" in issue.message


def test_identical_consecutive_positions_without_times(tmp_path: Path) -> None:
    text = "waypoints:\n  - {x: 1, y: 2, z: 3}\n  - {x: 1, y: 2, z: 3}\n"
    issue = _one(tmp_path, text)
    assert issue.location.field == "waypoints[1]"
    assert issue.location.line == 3
    assert "no length and no duration" in issue.message


def test_identical_positions_with_a_turn_are_fine_untimed() -> None:
    m = parse_mission("waypoints:\n  - {x: 1, y: 2, z: 3}\n  - {x: 1, y: 2, z: 3, yaw_deg: 90}\n")
    assert len(m.waypoints) == 2


@pytest.mark.parametrize(
    ("old", "new", "field", "fragment"),
    [
        ("speed: 2.0", "speed: -1", "planner.speed", "> 0"),
        ("speed: 2.0", "speed: 0", "planner.speed", "> 0"),
        ("velocity: 5.0", "velocity: 1e9", "planner.limits.velocity", "<= 100"),
        ("lat: 47.3977", "lat: 147.3977", "home.lat", "<= 90"),
        ("{x: 4, y: 4,", "{x: 4e9, y: 4,", "waypoints[2].x", "<="),
        ("method: min_snap", "method: min_snapp", "planner.method", "did you mean 'min_snap'"),
        ("frame: enu", "frame: NEU", "frame", "expected one of enu, ned"),
        ("yaw_method: min_accel", "yaw_method: global_poly", "planner.yaw_method", "not a yaw method"),
        ("stop: true", "stop: 1", "waypoints[2].stop", "true or false"),
    ],
)
def test_absurd_or_wrong_values(tmp_path: Path, old: str, new: str, field: str, fragment: str) -> None:
    issue = _one(tmp_path, GOOD.replace(old, new))
    assert issue.location.field == field
    assert fragment in issue.message
    assert issue.location.line > 0
    assert issue.location.column > 0


def test_duplicate_key(tmp_path: Path) -> None:
    issue = _one(tmp_path, GOOD.replace("frame: enu\n", "frame: enu\nframe: ned\n"))
    assert issue.location.field == "frame"
    assert issue.location.line == 3
    assert "duplicate" in issue.message


def test_every_problem_is_reported_at_once(tmp_path: Path) -> None:
    text = GOOD.replace("speed: 2.0", "speed: -2").replace("{x: 4, y: 4,", "{x: [4], y: 4,")
    fields = {i.location.field for i in _issues(tmp_path, text)}
    assert fields == {"planner.speed", "waypoints[2].x"}


@pytest.mark.parametrize("text", ["", "# only a comment\n", "- 1\n- 2\n", "just a string\n"])
def test_empty_or_wrong_top_level(tmp_path: Path, text: str) -> None:
    issue = _one(tmp_path, text)
    assert issue.location.line >= 1


def test_missing_file_is_a_mission_error(tmp_path: Path) -> None:
    with pytest.raises(MissionError, match="file not found"):
        load_mission(tmp_path / "nope.yaml")


def test_message_format_names_file_line_column_and_field(tmp_path: Path) -> None:
    issue = _one(tmp_path, GOOD.replace("speed: 2.0", "speed: fast"))
    assert str(issue).startswith(f"{tmp_path / 'm.yaml'}:7:10: planner.speed: expected")


def test_example_missions_all_load(repo: Path) -> None:
    # missions/paper links to the shipped figure missions (gcs/data/paper): rglob does not follow links
    paths = sorted({*(repo / "missions").rglob("*.yaml"), *(repo / "missions" / "paper").glob("*.yaml")})
    # fleets: tests/unit/test_fleet_cli.py; campaigns (missions/campaigns): tests/unit/test_campaign_model.py
    missions = [p for p in paths if not is_fleet_file(p) and "campaigns" not in p.parts]
    assert len(missions) >= 10
    assert len(missions) < len(paths)  # the fleet examples were seen, and told apart
    for path in missions:
        load_mission(path)
