"""Bad missions: a bounded run of the fuzzer (rig/fuzz_missions.py; the large runs: scripts/fuzz_missions.py),
real-subprocess cases, and one regression test for each loader bug the fuzzer found.

The fuzzer's properties (see its docstring): an invalid mission makes ``gcs plan`` and ``gcs fly`` exit 2
with every problem located and the defect's field named, and ``gcs fly`` never opens a socket, starts a
process or writes a log for it; a valid one exits 0 or 3 and both commands agree; never a traceback.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings

from gcs.errors import MissionError, MissionIssue
from gcs.mission import load_mission, parse_mission
from gcs.mission.loader import MAX_ISSUES, decode_source
from rig.fuzz_missions import Case, cases, run_case, run_cli

REPO = Path(__file__).resolve().parents[2]
GOOD = """\
name: square
planner: {limits: {velocity: 5.0}}
waypoints:
  - {x: 0, y: 0, z: 1.5, t: 0}
  - {x: 4, y: 0, z: 2.0, t: 3.0}
  - {x: 4, y: 4, z: 2.0, t: 6.0}
"""


@settings(
    max_examples=250,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.filter_too_much],
)
@given(case=cases())
def test_bad_missions_are_refused_located_and_never_flown(case: Case) -> None:
    result = run_case(case)
    assert not result.problems, "\n".join(result.problems)


# ----- the harness can fail: the stubs see a valid mission reach the vehicle, the checks see a bad exit -----
def test_a_valid_mission_reaches_the_stubbed_process_or_socket(tmp_path: Path) -> None:
    path = tmp_path / "m.yaml"
    path.write_text(GOOD)
    # in lockstep (the default) gcs binds the bundled vehicle's link before it starts the vehicle
    bundled = run_cli(["fly", str(path), "--log", str(tmp_path / "a.mcap")])
    assert (bundled.code, bundled.reached, bundled.error) == (None, ["socket"], "")
    free = run_cli(["fly", str(path), "--log", str(tmp_path / "c.mcap"), "--lockstep", "off"])
    assert (free.code, free.reached, free.error) == (None, ["subprocess"], "")
    udp = ["--connect", "udpin:127.0.0.1:14999"]
    connect = run_cli(["fly", str(path), "--log", str(tmp_path / "b.mcap"), *udp])
    assert (connect.code, connect.reached, connect.error) == (None, ["socket"], "")
    # a valid mission does get as far as its flight log (opened before a connection; with the bundled
    # vehicle just after it starts, since the vehicle's link can be the flight's clock)
    assert (tmp_path / "b.mcap").exists()
    assert not (tmp_path / "a.mcap").exists()


def test_the_checks_catch_a_mission_wrongly_accepted_or_refused() -> None:
    accepted = run_case(Case("probe", GOOD.encode(), "invalid", ("waypoints",)))
    assert any("expected exit 2" in p for p in accepted.problems)
    refused = run_case(Case("probe", b"waypoints: 3\n", "valid"))
    assert any("expected exit 0 or 3" in p for p in refused.problems)
    bad_z = GOOD.replace("z: 2.0, t: 3.0", "z: x, t: 3.0").encode()  # the problem is at waypoints[1].z
    unnamed = run_case(Case("probe", bad_z, "invalid", ("waypoints[2].z",)))
    assert any("no problem names" in p for p in unnamed.problems)


# ----- end to end: real processes, no traceback -------------------------------------------------------------
END_TO_END = {
    "deep.yaml": b"waypoints: " + b"[" * 5000 + b"]" * 5000 + b"\n",
    "nul.yaml": b"name: a\x00b\nwaypoints: []\n",
    "latin1.yaml": "name: Zürich\nwaypoints: []\n".encode("latin-1"),
    "huge.yaml": GOOD.replace("x: 4, y: 4", "x: " + "9" * 5000 + ", y: 4").encode(),
    "tag.yaml": GOOD.replace("z: 2.0, t: 6.0", "z: !!float abc, t: 6.0").encode(),
}


def _gcs(*args: str | Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "gcs.cli.main", *map(str, args)], cwd=REPO,
                          capture_output=True, text=True, timeout=60, check=False)  # fmt: skip


@pytest.mark.parametrize("name", sorted(END_TO_END))
def test_gcs_plan_process_refuses_bad_files_without_a_traceback(tmp_path: Path, name: str) -> None:
    path = tmp_path / name
    path.write_bytes(END_TO_END[name])
    res = _gcs("plan", path)
    assert res.returncode == 2, res.stderr
    assert "Traceback" not in res.stderr + res.stdout
    lines = res.stderr.splitlines()
    assert lines[0].startswith("gcs plan: invalid mission")
    assert lines[1].startswith(f"  {path}:")
    line, column = lines[1][len(f"  {path}:") :].split(":")[:2]
    assert int(line) >= 1
    assert int(column) >= 1


def test_gcs_fly_process_refuses_a_bad_file_before_connecting(tmp_path: Path) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text(GOOD.replace("t: 6.0", "t: 2.0"))  # times going back
    res = _gcs("fly", path, "--log", tmp_path / "f.mcap", "--connect", "udpin:127.0.0.1:14999")
    assert res.returncode == 2, res.stderr
    assert f"{path}:6:29: waypoints[2].t: times must increase strictly" in res.stderr
    assert "Traceback" not in res.stderr
    assert not (tmp_path / "f.mcap").exists()


# ----- regressions: each a bug the fuzzer found in the loader -----------------------------------------------
def _issues(tmp_path: Path, data: bytes | str) -> list[MissionIssue]:
    path = tmp_path / "m.yaml"
    path.write_bytes(data.encode() if isinstance(data, str) else data)
    with pytest.raises(MissionError) as info:
        load_mission(path)
    for issue in info.value.issues:
        assert issue.location.file == str(path)
        assert issue.location.line >= 1
        assert issue.location.column >= 1
    return list(info.value.issues)


@pytest.mark.parametrize(
    ("literal", "fragment"),
    [
        ("9" * 400, "finite"),  # was OverflowError: int too large to convert to float
        ("9" * 5000, "finite"),  # was ValueError: exceeds the limit (4300 digits) for integer conversion
        ("-" + "9" * 400, "finite"),
        ("!!float abc", "tagged tag:yaml.org,2002:float"),  # was ValueError from PyYAML's constructor
        ("!!int abc", "tagged tag:yaml.org,2002:int"),
        ("!!int 1.5", "tagged tag:yaml.org,2002:int"),
        ("1:30", "base-60"),  # was read as 90 (YAML 1.1 sexagesimal)
    ],
)
def test_numbers_that_crashed_or_were_misread_are_refused(
    tmp_path: Path, literal: str, fragment: str
) -> None:
    (issue,) = _issues(tmp_path, GOOD.replace("z: 2.0, t: 6.0", f"z: 2.0, t: {literal}"))
    assert issue.location.field == "waypoints[2].t"
    assert (issue.location.line, issue.location.column) == (6, 29)
    assert fragment in issue.message
    assert len(issue.message) < 200  # a 5000-digit value is cut in the message


def test_a_bool_tag_that_is_no_boolean_is_refused(tmp_path: Path) -> None:
    # was KeyError from PyYAML's bool constructor
    (issue,) = _issues(tmp_path, GOOD.replace("t: 6.0}", "t: 6.0, stop: !!bool maybe}"))
    assert issue.location.field == "waypoints[2].stop"
    assert "expected true or false" in issue.message


@pytest.mark.parametrize(
    ("literal", "value"), [("017", 17.0), ("-010", -10.0), ("0o17", 15.0), ("1e3", 1000.0)]
)
def test_numbers_are_read_as_yaml_1_2_reads_them(literal: str, value: float) -> None:
    # `017` was octal 15 (YAML 1.1): a waypoint at x: 010 landed at 8 m; `0o17` (YAML 1.2 octal) was refused
    m = parse_mission(f"home: {{lat: 0, lon: 0, alt: {literal}}}\n" + GOOD)
    assert m.home is not None
    assert m.home.alt_m == value


def test_deep_nesting_is_a_located_error_not_a_recursion_error(tmp_path: Path) -> None:
    (issue,) = _issues(tmp_path, "name: x\nwaypoints: " + "[" * 20000 + "]" * 20000 + "\n")
    assert "nesting deeper than" in issue.message
    assert issue.location.line == 2


def test_a_control_character_is_located_where_it_is(tmp_path: Path) -> None:
    (issue,) = _issues(tmp_path, GOOD.replace("name: square", "name: squ\x07are"))  # was line 0, column 0
    assert (issue.location.line, issue.location.column) == (1, 10)
    assert "U+0007" in issue.message


def test_an_undecodable_byte_is_located_where_it_is(tmp_path: Path) -> None:
    data = GOOD.replace("name: square", "name: Zürich").encode("latin-1")  # was line 0, column 0
    (issue,) = _issues(tmp_path, data)
    assert (issue.location.line, issue.location.column) == (1, 8)
    assert "not UTF-8" in issue.message
    assert "fc" in issue.message


@pytest.mark.parametrize("encoding", ["utf-8-sig", "utf-16", "utf-16-be", "utf-32"])
def test_unicode_files_with_a_byte_order_mark_are_read(encoding: str) -> None:
    text = GOOD.replace("name: square", "name: Zürich")
    data = text.encode(encoding)
    if encoding == "utf-16-be":
        data = b"\xfe\xff" + data
    assert decode_source(data, "m.yaml") == text
    assert parse_mission(decode_source(data, "m.yaml")).name == "Zürich"


def test_utf16_without_a_byte_order_mark_is_refused_located(tmp_path: Path) -> None:
    (issue,) = _issues(tmp_path, GOOD.encode("utf-16-le"))
    assert "U+0000" in issue.message


@pytest.mark.parametrize("vehicle", ['"a\\0b"', "v" * 5000])
def test_a_vehicle_path_the_os_rejects_is_a_located_error(tmp_path: Path, vehicle: str) -> None:
    # was ValueError (embedded null byte) or OSError (file name too long) out of Path.resolve / is_file
    (issue,) = _issues(tmp_path, f"vehicle: {vehicle}\n" + GOOD)
    assert issue.location.field == "vehicle"
    assert "expected 'default' or a vehicle file" in issue.message
    assert len(issue.message) < 300


@pytest.mark.parametrize("step", ["5.0e-324", "1.0e-9", "0.0009"])
def test_waypoint_times_closer_than_a_millisecond_are_refused(tmp_path: Path, step: str) -> None:
    # 5e-324 s passed the loader and ended in "ValueError: acc_mps2 is not finite" inside planning
    (issue,) = _issues(tmp_path, GOOD.replace("t: 3.0", f"t: {step}"))
    assert issue.location.field == "waypoints[1].t"
    assert "at least 0.001 s" in issue.message


def test_a_millisecond_between_waypoint_times_is_fine() -> None:
    assert parse_mission(GOOD.replace("t: 3.0", "t: 0.001")).waypoints[1].t_s == 0.001


@pytest.mark.parametrize(
    ("planner", "field"),
    [
        ("{speed: 5.0e-324}", "planner.speed"),
        ("{limits: {acceleration: 1.0e-9}}", "planner.limits.acceleration"),
        ("{limits: {velocity: 1.0e-300}}", "planner.limits.velocity"),
        ("{limits: {yaw_rate_dps: 0.001}}", "planner.limits.yaw_rate_dps"),
        ("{time_weight: 1.0e-12}", "planner.time_weight"),
    ],
)
def test_positive_values_too_tiny_to_plan_with_are_refused(tmp_path: Path, planner: str, field: str) -> None:
    # acceleration 5e-324 overflowed the trapezoid allocation (RuntimeWarning, then an infinite plan)
    (issue,) = _issues(tmp_path, GOOD.replace("{limits: {velocity: 5.0}}", planner))
    assert issue.location.field == field
    assert "tinier ones overflow the plan" in issue.message


@pytest.mark.parametrize("name", ['"a/b"', "../../etc/x", '"a\\0b"', '"tab\\there"', '""', "..", "x" * 101])
def test_a_name_that_cannot_name_a_log_file_is_refused(tmp_path: Path, name: str) -> None:
    # gcs fly names its log flights/<time>-<name>.mcap: '/' escaped the folder, NUL crashed Path
    (issue,) = _issues(tmp_path, GOOD.replace("name: square", f"name: {name}"))
    assert issue.location.field == "name"
    assert "it names the flight log" in issue.message


def test_names_may_be_any_printable_text() -> None:
    assert (
        parse_mission(GOOD.replace("name: square", "name: 'Zürich Süd (2) #3'")).name == "Zürich Süd (2) #3"
    )


def test_aliases_cannot_multiply_the_problems_without_end(tmp_path: Path) -> None:
    # 3000 aliases of a 300-key mapping were 900,000 problems (minutes and gigabytes); now the reader stops
    anchor = "{" + ", ".join(f"k{i}: {i}" for i in range(300)) + ", x: 0, y: 0, z: 0}"
    text = f"base: &w {anchor}\nwaypoints: [{', '.join(['*w'] * 3000)}]\n"
    issues = _issues(tmp_path, text)
    assert len(issues) == MAX_ISSUES + 1
    assert issues[-1].message == f"stopped after {MAX_ISSUES} problems"


def test_megabyte_values_are_cut_in_messages(tmp_path: Path) -> None:
    (issue,) = _issues(tmp_path, GOOD.replace("name: square", "name: [" + "a" * 1_000_000 + "]"))
    assert len(str(issue)) < 300


@pytest.mark.parametrize(
    ("second", "why"),
    [
        ("{x: 1, y: 2, z: 3, yaw_deg: 360}", "heading"),  # was ValueError: snap_mps4 is not finite
        ("{x: 1.0000000000001, y: 2, z: 3}", "within 1e-06 m"),  # 1e-13 m: time scaling shrank it to NaN
        ("{x: 1, y: 2.0000005, z: 3, yaw_deg: -720}", "within 1e-06 m"),
    ],
)
def test_untimed_waypoints_one_frame_apart_are_refused(tmp_path: Path, second: str, why: str) -> None:
    (issue,) = _issues(tmp_path, f"waypoints:\n  - {{x: 1, y: 2, z: 3}}\n  - {second}\n")
    assert issue.location.field == "waypoints[1]"
    assert why in issue.message
    assert "no length and no duration" in issue.message


def test_untimed_waypoints_a_micrometre_apart_or_turning_are_fine() -> None:
    assert len(parse_mission("waypoints: [{x: 1, y: 2, z: 3}, {x: 1.000002, y: 2, z: 3}]").waypoints) == 2
    assert (
        len(parse_mission("waypoints: [{x: 1, y: 2, z: 3}, {x: 1, y: 2, z: 3, yaw_deg: 1}]").waypoints) == 2
    )
