"""Vehicle files: the packaged default loads; every class of invalid file gives a located error."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import pytest
import yaml

from gcs.errors import MissionError, MissionIssue
from gcs.vehicle import Vehicle, default_vehicle, load_vehicle, parse_vehicle

GOOD = """\
name: test
mass_kg: 0.468
inertia_kgm2: [4.856e-3, 4.856e-3, 8.801e-3]
arm_length_m: 0.225
thrust_factor: 2.98e-6
drag_factor: 1.14e-7
rotor_inertia_kgm2: 3.357e-5
rotor_speed_min_radps: 100
rotor_speed_max_radps: 1000
motor_time_constant_s: 0.02
linear_drag_coeff: 0.25
"""


def _issues(tmp_path: Path, text: str) -> list[MissionIssue]:
    path = tmp_path / "v.yaml"
    path.write_text(text)
    with pytest.raises(MissionError) as info:
        load_vehicle(path)
    for issue in info.value.issues:
        assert issue.location.file == str(path)
    return list(info.value.issues)


def _one(tmp_path: Path, text: str) -> MissionIssue:
    issues = _issues(tmp_path, text)
    assert len(issues) == 1, [str(i) for i in issues]
    return issues[0]


def _with(key: str, value: str) -> str:
    lines = [f"{key}: {value}" if line.startswith(f"{key}:") else line for line in GOOD.splitlines()]
    return "\n".join(lines) + "\n"


def _line_of(text: str, key: str) -> int:
    return next(i for i, line in enumerate(text.splitlines(), 1) if line.startswith(f"{key}:"))


def test_default_vehicle_is_the_documented_0468_kg_model() -> None:
    v = default_vehicle()
    assert v.name == "default"
    assert (v.mass_kg, v.arm_length_m, v.thrust_factor, v.drag_factor) == (0.468, 0.225, 2.98e-6, 1.14e-7)
    assert v.inertia_kgm2 == (4.856e-3, 4.856e-3, 8.801e-3)
    assert v.rotor_inertia_kgm2 == 3.357e-5
    assert (v.rotor_speed_min_radps, v.rotor_speed_max_radps) == (100.0, 1000.0)
    assert v.motor_time_constant_s == 0.02
    assert v.linear_drag_coeff == 0.25
    assert v.gravity_mps2 == 9.81


def test_derived_quantities_follow_the_thrust_model() -> None:
    v = default_vehicle()
    mg = 0.468 * 9.81
    assert v.weight_n == pytest.approx(mg, rel=1e-15)
    assert v.hover_thrust_n == pytest.approx(mg, rel=1e-15)
    assert v.max_thrust_n == pytest.approx(4 * 2.98e-6 * 1000.0**2, rel=1e-15)
    assert v.min_thrust_n == pytest.approx(4 * 2.98e-6 * 100.0**2, rel=1e-15)
    assert v.hover_rotor_speed_radps == pytest.approx(math.sqrt(mg / (4 * 2.98e-6)), rel=1e-15)
    assert v.hover_rotor_speed_radps == pytest.approx(620.6, abs=0.05)
    assert v.thrust_to_weight == pytest.approx(11.92 / mg, rel=1e-14)
    assert v.inertia_matrix.tolist() == [[4.856e-3, 0, 0], [0, 4.856e-3, 0], [0, 0, 8.801e-3]]


def test_default_file_is_flat_plain_yaml_for_the_simulator(repo: Path) -> None:
    """The simulator reads the file with yaml.safe_load, without gcs: every value a plain number."""
    data = yaml.safe_load((repo / "gcs" / "data" / "vehicles" / "default.yaml").read_text())
    assert data.pop("name") == "default"
    inertia = data.pop("inertia_kgm2")
    assert len(inertia) == 3
    assert all(isinstance(x, float) for x in inertia)
    assert all(isinstance(x, float) for x in data.values()), data
    v = default_vehicle()
    for key, value in data.items():
        assert getattr(v, key) == value


def test_good_file_loads_and_names_itself_after_the_file(tmp_path: Path) -> None:
    path = tmp_path / "racer.yaml"
    path.write_text(GOOD.replace("name: test\n", ""))
    v = load_vehicle(path)
    assert v.name == "racer"
    assert v.gravity_mps2 == 9.81  # optional, standard gravity
    assert v == dataclasses.replace(default_vehicle(), name="racer")
    assert parse_vehicle(GOOD + "gravity_mps2: 3.71\n").gravity_mps2 == 3.71


def test_unknown_key_suggests_the_closest(tmp_path: Path) -> None:
    text = GOOD + "mass_kgs: 0.5\n"
    issue = _one(tmp_path, text)
    assert issue.location.line == _line_of(text, "mass_kgs")
    assert issue.location.column == 1
    assert issue.location.field == "mass_kgs"
    assert "did you mean 'mass_kg'?" in issue.message


def test_missing_key_is_named(tmp_path: Path) -> None:
    issue = _one(tmp_path, GOOD.replace("drag_factor: 1.14e-7\n", ""))
    assert issue.location.field == "drag_factor"
    assert "missing required key 'drag_factor'" in issue.message


@pytest.mark.parametrize(
    ("key", "value", "expected"),
    [
        ("mass_kg", "heavy", "expected a number, got a string 'heavy'"),
        ("mass_kg", ".nan", "expected a finite number"),
        ("thrust_factor", ".inf", "expected a finite number"),
        ("arm_length_m", "[0.2]", "expected a number, got a list"),
        ("mass_kg", "0", "expected a value > 0, got 0"),
        ("thrust_factor", "-2.98e-6", "expected a value > 0"),
        ("drag_factor", "0", "expected a value > 0"),
        ("rotor_inertia_kgm2", "-1.0", "expected a value >= 0"),
        ("linear_drag_coeff", "-0.25", "expected a value >= 0"),
    ],
)
def test_bad_numbers_are_located(tmp_path: Path, key: str, value: str, expected: str) -> None:
    text = _with(key, value)
    issue = _one(tmp_path, text)
    assert issue.location.field == key
    assert issue.location.line == _line_of(text, key)
    assert issue.location.column == len(key) + 3
    assert expected in issue.message


def test_zero_rotor_inertia_and_drag_are_allowed() -> None:
    v = parse_vehicle(
        GOOD.replace("3.357e-5", "0").replace("linear_drag_coeff: 0.25", "linear_drag_coeff: 0")
    )
    assert (v.rotor_inertia_kgm2, v.linear_drag_coeff) == (0.0, 0.0)


@pytest.mark.parametrize(
    ("value", "field", "expected"),
    [
        ("4.856e-3", "inertia_kgm2", "expected a list of 3 principal moments"),
        ("[4.856e-3, 4.856e-3]", "inertia_kgm2", "got 2 values"),
        ("[4.856e-3, 0, 8.801e-3]", "inertia_kgm2[1]", "expected a value > 0, got 0"),
        ("[4.856e-3, .nan, 8.801e-3]", "inertia_kgm2[1]", "expected a finite number"),
        ("[1.0e-3, 1.0e-3, 8.801e-3]", "inertia_kgm2", "Ix + Iy >= Iz"),
    ],
)
def test_bad_inertia_is_located(tmp_path: Path, value: str, field: str, expected: str) -> None:
    issue = _one(tmp_path, _with("inertia_kgm2", value))
    assert issue.location.field == field
    assert issue.location.line == _line_of(GOOD, "inertia_kgm2")
    assert expected in issue.message


def test_min_rotor_speed_must_be_below_max(tmp_path: Path) -> None:
    text = _with("rotor_speed_min_radps", "1000")
    issue = _one(tmp_path, text)
    assert issue.location.field == "rotor_speed_min_radps"
    assert issue.location.line == _line_of(text, "rotor_speed_min_radps")
    assert "expected a value < rotor_speed_max_radps (1000), got 1000" in issue.message


def test_vehicle_that_cannot_hover_is_refused(tmp_path: Path) -> None:
    text = _with("mass_kg", "1.5")  # weight 14.7 N > max thrust 11.9 N
    issue = _one(tmp_path, text)
    assert issue.location.field == "rotor_speed_max_radps"
    assert issue.location.line == _line_of(text, "rotor_speed_max_radps")
    assert "cannot hover" in issue.message
    assert "11.92 N" in issue.message
    assert "14.71 N" in issue.message


def test_vehicle_whose_idle_thrust_lifts_it_is_refused(tmp_path: Path) -> None:
    issue = _one(tmp_path, _with("rotor_speed_min_radps", "700"))  # hover needs 620.6 rad/s
    assert issue.location.field == "rotor_speed_min_radps"
    assert "cannot hover" in issue.message
    assert "620.6 rad/s" in issue.message


def test_every_problem_is_reported_together(tmp_path: Path) -> None:
    text = _with("mass_kg", "-1").replace("drag_factor: 1.14e-7", "drag_factr: 1.14e-7")
    issues = _issues(tmp_path, text)
    fields = {i.location.field for i in issues}
    assert fields == {"mass_kg", "drag_factr", "drag_factor"}


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("", "the file is empty"),
        ("- 1\n- 2\n", "expected a mapping"),
        ("mass_kg: [1,\n", "YAML syntax error"),
        ("name: 3\n" + GOOD.replace("name: test\n", ""), "expected a string"),
    ],
)
def test_malformed_files_are_refused(tmp_path: Path, text: str, expected: str) -> None:
    issues = _issues(tmp_path, text)
    assert any(expected in i.message for i in issues), [str(i) for i in issues]


def test_missing_file_is_a_mission_error(tmp_path: Path) -> None:
    with pytest.raises(MissionError, match="file not found"):
        load_vehicle(tmp_path / "nope.yaml")


def test_direct_construction_checks_values_too() -> None:
    v = default_vehicle()
    with pytest.raises(ValueError, match="mass_kg: expected a value > 0"):
        dataclasses.replace(v, mass_kg=0.0)
    with pytest.raises(ValueError, match="finite"):
        dataclasses.replace(v, drag_factor=math.nan)
    with pytest.raises(ValueError, match="cannot hover"):
        dataclasses.replace(v, rotor_speed_max_radps=500.0)
    with pytest.raises(ValueError, match="3 principal moments"):
        dataclasses.replace(v, inertia_kgm2=(1.0, 1.0))  # type: ignore[arg-type]
    assert isinstance(dataclasses.replace(v, inertia_kgm2=[1e-3, 1e-3, 1.5e-3]).inertia_kgm2, tuple)  # type: ignore[arg-type]
    assert isinstance(Vehicle(**{**dataclasses.asdict(v), "mass_kg": 1}).mass_kg, float)
