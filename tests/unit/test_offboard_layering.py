"""gcs.offboard composes the link's procedures and knows no MAVLink number (issue 13): no pymavlink import,
no command, result or mode written as a number or by its MAVLink name. The checker is tried on snippets
that break each rule, so a rule that stopped looking would fail here too."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

OFFBOARD = Path(__file__).resolve().parents[2] / "gcs" / "offboard"
# calls that take a MAV_CMD (the session's and the link's), and where: its positional index
COMMAND_CALLS = {"command": 0, "send_command": 0, "ack_for": 0, "CommandStep": 2}
# fields that carry a MAV_RESULT, a MAV_CMD or a mode number
NUMBER_FIELDS = {"result", "command", "custom_mode", "base_mode"}
MAVLINK_PREFIXES = ("MAV_CMD_", "MAV_RESULT_", "MAV_MODE_", "MAV_AUTOPILOT_", "MAV_PARAM_TYPE_")


def _is_number(node: ast.AST) -> bool:
    return isinstance(node, ast.Constant) and type(node.value) in (int, float)


def _called(node: ast.Call) -> str | None:
    f = node.func
    return f.attr if isinstance(f, ast.Attribute) else f.id if isinstance(f, ast.Name) else None


def _imports_pymavlink(node: ast.AST) -> bool:
    if isinstance(node, ast.Import):
        return any(a.name.split(".")[0] == "pymavlink" for a in node.names)
    return isinstance(node, ast.ImportFrom) and (node.module or "").split(".")[0] == "pymavlink"


def _bare_command(node: ast.Call) -> bool:
    """A call that takes a MAV_CMD given it as a number (positionally or as ``command=``)."""
    index = COMMAND_CALLS.get(_called(node) or "")
    if index is None:
        return False
    given = [node.args[index]] if len(node.args) > index else []
    given += [k.value for k in node.keywords if k.arg == "command"]
    return any(_is_number(g) for g in given)


def violations(source: str, where: str = "<snippet>") -> list[str]:
    """Where ``source`` imports pymavlink or writes a MAVLink command, result or mode itself."""
    out = []
    for node in ast.walk(ast.parse(source)):
        at = f"{where}:{getattr(node, 'lineno', '?')}"
        if _imports_pymavlink(node):
            out.append(f"{at}: imports pymavlink")
        elif isinstance(node, ast.Call) and _bare_command(node):
            out.append(f"{at}: {_called(node)}() with a bare command number")
        elif isinstance(node, ast.Compare):
            sides = [node.left, *node.comparators]
            if any(isinstance(s, ast.Attribute) and s.attr in NUMBER_FIELDS for s in sides) and any(
                _is_number(s) for s in sides
            ):
                out.append(f"{at}: a command, result or mode compared with a bare number")
        elif isinstance(node, ast.Attribute | ast.Name):
            name = node.attr if isinstance(node, ast.Attribute) else node.id
            if name.startswith(MAVLINK_PREFIXES):
                out.append(f"{at}: uses {name} (the link's to know)")
    return out


def test_gcs_offboard_imports_no_pymavlink_and_writes_no_mavlink_number() -> None:
    files = sorted(OFFBOARD.glob("*.py"))
    assert len(files) > 5  # the package is where the test thinks
    found = [v for f in files for v in violations(f.read_text(), f.name)]
    assert found == []


@pytest.mark.parametrize(
    "snippet",
    [
        "from pymavlink.dialects.v20 import common as mavlink",
        "import pymavlink.mavutil",
        "def f():\n    from pymavlink import mavutil",
        "session.command(22, 0, 0, 0, nan, nan, nan, 2.0, name='takeoff')",
        "s.send_command(176, 1, 6, 0)",
        "CommandStep(s, clock, 21, (), 'LAND', done)",
        "s.command(command=400, name='arm')",
        "if ack.result == 1:\n    pass",
        "ok = 0 != exc.result",
        "if v.custom_mode == 393216:\n    pass",
        "s.command(mavlink.MAV_CMD_NAV_LAND)",
        "x = MAV_RESULT_ACCEPTED",
    ],
)
def test_the_checker_finds_each_kind_of_mavlink_knowledge(snippet: str) -> None:
    assert violations(snippet)


def test_the_checker_lets_named_link_procedures_and_other_numbers_pass() -> None:
    ok = (
        "from gcs.link import procedures\n"
        "self.autopilot.take_off(2.0)\n"
        "step = ap.land_streaming()\n"
        "if self.mode == ap.hold_mode and err > 0.5:\n    pass\n"
        "x = msg.x * 2\n"
    )
    assert violations(ok) == []
