"""The mission loader's fast path (gcs.mission.loader.fast_parse) against the node walk it stands in for.

The fast path either returns the very Mission the node walk returns (field for field, every float to the
bit, the sign of zero included) or gives up, and then ``parse_mission`` is the node walk: every problem is
worded and located as before. Checked on the example missions, generated long ones, hand-made edge cases
and seeded random corruptions.
"""

from __future__ import annotations

import dataclasses
import math
import random
import struct
import sys
from pathlib import Path
from typing import Any

import pytest
import yaml

from gcs.errors import MissionError
from gcs.mission import loader
from gcs.mission.loader import fast_parse, parse_mission, plain_number

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))
from benchmarks.scale import mission_yaml  # noqa: E402


def node_walk(text: str, source: str = "<string>") -> Any:
    """The loader without the fast path: the Mission, or the MissionError's issues."""
    try:
        return loader.parse_mission_node(loader.compose_located(text, source), source=source)
    except MissionError as exc:
        return exc.issues


def loaded(text: str, source: str = "<string>") -> Any:
    try:
        return parse_mission(text, source=source)
    except MissionError as exc:
        return exc.issues


def bits(value: Any) -> Any:
    """``value`` with every float as its bit pattern, recursively (dataclasses as (type, fields))."""
    if isinstance(value, float):
        return ("float", struct.pack("<d", value))
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return (type(value).__name__, tuple((f.name, bits(getattr(value, f.name)))
                                            for f in dataclasses.fields(value)))  # fmt: skip
    if isinstance(value, (tuple, list)):
        return tuple(bits(v) for v in value)
    return value


def assert_same(text: str, source: str = "<string>", *, fast: bool | None = None) -> None:
    """parse_mission agrees with the node walk; ``fast``: whether the fast path must (not) take ``text``."""
    expected = node_walk(text, source)
    assert bits(loaded(text, source)) == bits(expected)
    got = fast_parse(text, source)
    if got is not None:
        assert bits(got) == bits(expected)
    if fast is not None:
        assert (got is not None) is fast


def example_missions() -> list[Path]:
    paths = sorted([*REPO.glob("missions/**/*.yaml"), *REPO.glob("missions/**/*.yml")])
    return [p for p in paths if "waypoints:" in p.read_text(encoding="utf-8")]


@pytest.mark.parametrize("path", example_missions(), ids=lambda p: str(p.relative_to(REPO)))
def test_every_example_mission_reads_the_same(path: Path) -> None:
    text = loader.read_source(path)
    assert_same(text, str(path))


def test_the_fast_path_takes_the_example_missions_of_the_common_shape() -> None:
    taken = [p.name for p in example_missions() if fast_parse(loader.read_source(p), str(p)) is not None]
    assert "square.yaml" in taken  # a fence, stops, yaw carried over, times


@pytest.mark.parametrize("n", [2, 200, 2000])
def test_generated_missions_read_the_same(n: int) -> None:
    assert_same(mission_yaml(n), f"scale_{n}.yaml", fast=True)


HEAD = "name: m\nplanner: {limits: {velocity: 5.0}}\n"


def untimed(rows: list[str], head: str = HEAD) -> str:
    return head + "waypoints:\n" + "".join(f"  - {{{r}}}\n" for r in rows)


VALID = [
    # untimed, yaw carried over, stops, speeds, holds, booleans of YAML 1.1, every number form
    untimed(
        [
            "x: 0, y: 0, z: 1, yaw_deg: 30",
            "x: 1, y: 0, z: 1, stop: yes",
            "x: 2, y: 0, z: 1, speed: 3",
            "x: 3, y: 1, z: 1, hold_s: 2",
            "x: 3, y: 1, z: 1, yaw_deg: 90, hold_s: 2, stop: True",
        ]
    ),
    untimed(
        [
            "x: -0, y: -0.0, z: -00",
            "x: +1, y: .5, z: -.5",
            "x: 1e2, y: 1.5e-3, z: 010",
            "x: 08, y: 7, z: 1.",
            "x: 1E+2, y: 900719, z: 0.1e1",
        ]
    ),
    untimed(["x: 0, y: 0, z: 1", "x: 1, y: 0, z: 1"], head="frame: ned\n"),
    # blank and comment lines among the waypoints, a trailing key, no final newline, indentation 0 and 4
    HEAD + "waypoints:\n  - {x: 0, y: 0, z: 1}\n\n  # a comment\n# another\n  - {x: 1, y: 0, z: 1}\n"
    "frame: enu\n",
    HEAD + "waypoints:\n  - {x: 0, y: 0, z: 1}\n  - {x: 1, y: 0, z: 1}\nframe: ned",
    HEAD + "waypoints:\n- {x: 0, y: 0, z: 1}\n- {x: 1, y: 0,z: 1 }  \n",
    HEAD + "waypoints:\n    - { x: 0 ,  y: 0, z: 1}\n    - {x: 1, y: 0, z: 1}\nfence: {box: {x: [-5, 5]}}\n",
    # a corridor box for every segment, a fence holding every waypoint
    untimed(["x: 0, y: 0, z: 1", "x: 1, y: 0, z: 1"], head="planner: {corridor: {box: {z: [0, 2]}}}\n"),
    untimed(["x: 0, y: 0, z: 1", "x: 1, y: 0, z: 1"], head="fence: {cylinder: {radius: 3}, margin: 0.5}\n"),
    untimed(
        ["x: 0, y: 0, z: 1", "x: 1, y: 0, z: 1"],
        head="fence: {polygon: {vertices: [[-2, -2], [2, -2], [0, 3]]}}\n",
    ),
]


@pytest.mark.parametrize("text", VALID)
def test_valid_variants_read_the_same(text: str) -> None:
    assert_same(text, fast=True)


CRLF_HEAD = 'name: "a \\\r\n  b"\r\nplanner:\r\n  method: min_snap\r\n  limits: {velocity: 5.0}\r\n'


@pytest.mark.parametrize(
    "text",
    [*VALID, mission_yaml(50), CRLF_HEAD + "waypoints:\n  - {x: 0, y: 0, z: 1}\n  - {x: 1, y: 0, z: 1}\n"],
)
def test_crlf_line_ends_read_the_same(text: str) -> None:
    """Windows line ends (and an escaped line break in a quoted name): the same Mission, lines included."""
    crlf = text.replace("\r\n", "\n").replace("\n", "\r\n")
    assert_same(crlf, fast=True)
    assert bits(parse_mission(crlf)) == bits(parse_mission(text.replace("\r\n", "\n")))


INVALID_OR_UNUSUAL = [
    untimed(["x: 0, y: 0, z: 1", "x: 1, y: 0, z: 1, x: 2"]),  # a duplicate key
    untimed(["x: 0, y: 0, z: 1", "x: 1, y: 0o7, z: 1"]),  # YAML 1.2 octal: valid, but not the fast path's
    untimed(["x: 0, y: 0, z: 1", "x: 1, y: 0"]),  # a missing coordinate
    untimed(["x: 0, y: 0, z: 1", "x: 1e7, y: 0, z: 1"]),  # out of range
    untimed(["x: 0, y: 0, z: 1", "x: 1e999, y: 0, z: 1"]),  # not finite
    untimed(["x: 0, y: 0, z: 1", "x: 9" + "9" * 5000 + ", y: 0, z: 1"]),  # a huge integer
    untimed(["x: 0, y: 0, z: 1", "x: true, y: 0, z: 1"]),  # a boolean for a number
    untimed(["x: 0, y: 0, z: 1", "x: 1, y: 0, z: 1, stop: 1"]),  # a number for a boolean
    untimed(["x: 0, y: 0, z: 1", "x: 1, y: 0, z: 1, hold_s: 2, stop: false"]),
    untimed(["x: 0, y: 0, z: 1", "x: 1, y: 0, z: 1, speed: 0"]),
    untimed(["x: 0, y: 0, z: 1", "x: 0, y: 0, z: 1"]),  # no length, no duration
    untimed(["x: 0, y: 0, z: 1", "x: 1, y: 0, z: 1, t: 2"]),  # some times
    untimed(["x: 0, y: 0, z: 1, t: 1", "x: 1, y: 0, z: 1, t: 2"]),  # not from 0
    untimed(["x: 0, y: 0, z: 1, t: 0", "x: 1, y: 0, z: 1, t: 0.0001"]),  # too close
    untimed(["x: 0, y: 0, z: 1, t: 0", "x: 1, y: 0, z: 1, t: 2, speed: 1"]),  # speed in a timed one
    untimed(["x: 0, y: 0, z: 1"]),  # one waypoint
    untimed(["x: 0, y: 0, z: 1", "x: 5, y: 0, z: 1"], head="fence: {box: {x: [-2, 2]}}\n"),
    untimed(["x: 0, y: 0, z: 1", "x: 5, y: 0, z: 3"], head="planner: {corridor: {box: {z: [0, 2]}}}\n"),
    untimed(["x: 0, y: 0, z: 1", "x: 1, y: 0, z: 1"], head="name: m\nplanner: {method: warp}\n"),
    untimed(["x: 0, y: 0, z: 1", "x: 1, y: 0, z: 1"], head="name: m\nbogus: 1\n"),
    untimed(["x: 0, y: 0, z: 1", "x: 1, y: 0, z: 1"], head="name: 'open\n"),  # a syntax error before
    HEAD + "waypoints:\n  - {x: 0, y: 0, z: 1}\n    - {x: 1, y: 0, z: 1}\n",  # indentation changes
    HEAD + "waypoints:\n  - {x: 0, y: 0, z: 1}\n  - {x: 1, y: 0, z: 1}\n  - x: 2\n    y: 0\n    z: 1\n",
    HEAD + "waypoints:\n  - {x: 0, y: 0, z: 1}\n  - {x: 1, y: 0, z: 1}\n    z: 4\n",
    HEAD + "waypoints:\n  - {x: 0, y: 0, z: 1}\n  - {x: 1, y: 0, z: 1}\n  bad\n",
    HEAD + "waypoints:\n  - {x: 0, y: 0, z: 1}\n  - {x: 1, y: 0, z: 1}\n\t\n",  # a tab
    HEAD + "waypoints:\n  - {x: 0, y: 0, z: 1}\n  # \x00\n  - {x: 1, y: 0, z: 1}\n",  # NUL in a comment
    HEAD + "waypoints:\r  - {x: 0, y: 0, z: 1}\r  - {x: 1, y: 0, z: 1}\r",  # CR: the node walk
    HEAD + "waypoints:\r\n  - {x: 0, y: 0, z: 1}\r  - {x: 1, y: 0, z: 1}\r\n",
    HEAD + "waypoints:\r\n  - {x: 0, y: 0, z: 1}\r\n  - {x: 1, y: 0, z: 1e7}\r\n",  # CRLF, invalid
    HEAD + "waypoints:\n  - {x: 0, y: 0, z: 1}\u2028  - {x: 1, y: 0, z: 1}\n",
    HEAD + "waypoints:\n  - {x: 0, y: 0, z: 1}\n  - {x: 1, y: 0, z: 1}\nwaypoints:\n  - {x: 0, y: 0, z: 1}\n",
    HEAD + "waypoints:\n  - {x: 0, y: 0, z: 1}\n  - {x: 1, y: 0, z: 1}\n---\nname: n\n",
    "{name: m,\nwaypoints:\n  - {x: 0, y: 0, z: 1}\n  - {x: 1, y: 0, z: 1}\n}\n",  # a flow top level
    'name: "m\nwaypoints:\n  - {x: 0, y: 0, z: 1}\n  - {x: 1, y: 0, z: 1}\n"\n',  # inside a string
    "name: |\n  m\nwaypoints:\n  - {x: 0, y: 0, z: 1}\n  - {x: 1, y: 0, z: 1}\n",
    "a: &a [1]\nwaypoints:\n  - {x: 0, y: 0, z: 1}\n  - {x: 1, y: 0, z: 1}\nb: *a\n",
    "- 1\nwaypoints:\n  - {x: 0, y: 0, z: 1}\n  - {x: 1, y: 0, z: 1}\n",
    "  name: m\nwaypoints:\n  - {x: 0, y: 0, z: 1}\n  - {x: 1, y: 0, z: 1}\n",
    "waypoints:\n  - {x: 0, y: 0, z: 1}\n  - {x: 1, y: 0, z: 1, corridor: {width: 1}}\n",
    "waypoints:\n  - {x: 0, y: 0, z: 1}\n  - {lat: 47.1, lon: 8.1, alt: 3}\n",
    "waypoints:  # the list\n  - {x: 0, y: 0, z: 1}\n  - {x: 1, y: 0, z: 1}\n",
    "waypoints: \n  - {x: 0, y: 0, z: 1} # first\n  - {x: 1, y: 0, z: 1}\n",
    "waypoints:\n  - {x: 0, y: 0, z: 1}\n  - {x: 1, y: 0, z: 1}\n" + "x" * 5 + ": [" + "[" * 40 + "\n",
]


@pytest.mark.parametrize("text", INVALID_OR_UNUSUAL)
def test_invalid_or_unusual_input_is_read_by_the_node_walk(text: str) -> None:
    assert_same(text)


def test_an_invalid_waypoint_is_located_as_before() -> None:
    text = untimed(["x: 0, y: 0, z: 1", "x: 1, y: 0, z: 1", "x: 2, y: 0, z: 1e7"])
    assert fast_parse(text, "m.yaml") is None
    with pytest.raises(MissionError) as exc:
        parse_mission(text, source="m.yaml")
    assert str(exc.value) == str(MissionError(node_walk(text, "m.yaml")))
    issue = exc.value.issues[0]
    assert (issue.location.line, issue.location.column, issue.location.field) == (6, 21, "waypoints[2].z")


TOKENS = sorted(
    {
        f"{sign}{whole}{frac}{exp}"
        for sign in ("", "-", "+")
        for whole in ("", "0", "00", "07", "08", "1", "10", "0123", "9007199254740993", "9" * 30, "9" * 400)
        for frac in ("", ".", ".0", ".5", ".25", ".1000000000000000055511151231257827")
        for exp in ("", "e5", "e+5", "e-5", "E5", "e0", "e-400", "e400")
        if whole or frac not in ("", ".")
    }
)


def test_plain_numbers_read_as_the_node_walk_reads_them() -> None:
    """An independent computation: each token composed by PyYAML and read by the loader's ``number``."""
    reader = loader._Reader("<t>")
    for token in TOKENS:
        node = yaml.compose(f"v: {token}", Loader=yaml.SafeLoader).value[0][1]
        expected = reader.number(node, "v")
        value = plain_number(token)
        if expected is None:  # refused (not finite): the fast path refuses it too
            assert not math.isfinite(value), token
            reader.issues.clear()
        else:
            assert struct.pack("<d", value) == struct.pack("<d", expected), token


def test_seeded_corruptions_read_the_same() -> None:
    """Random edits of a valid mission (characters deleted, repeated, replaced by YAML's punctuation):
    parse_mission says what the node walk says, the same Mission or the same located problems."""
    alphabet = " -:{},.#&*!'\"\n\t01e+x_yzt"
    rng = random.Random(20261218)
    taken = 0
    bases = (VALID[0], mission_yaml(6), VALID[3], VALID[5])  # untimed; timed; comments among; indent 0
    for k in range(800):
        text = bases[k % len(bases)]
        for _ in range(rng.randint(1, 3)):
            i = rng.randrange(len(text))
            edit = rng.randrange(3)
            if edit == 0:
                text = text[:i] + text[i + 1 :]
            elif edit == 1:
                text = text[:i] + text[i] + text[i:]
            else:
                text = text[:i] + rng.choice(alphabet) + text[i + 1 :]
        assert_same(text)
        taken += fast_parse(text, "<string>") is not None
    assert 40 < taken < 760  # both paths exercised
