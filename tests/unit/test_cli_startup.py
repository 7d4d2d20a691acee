"""``gcs --help`` and argument errors stay fast (docs/performance.md, "Command-line start-up"): building the
parser, and failing on a bad argument, import none of the heavy libraries; each subcommand imports them in
its ``run``. Checked by what is imported, in a fresh interpreter, not by timing.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
HEAVY = ("numpy", "scipy", "matplotlib", "osqp", "pymavlink", "mcap", "dask", "pyarrow", "distributed")


def _heavy_imported(code: str) -> dict[str, object]:
    """Run ``code`` in a fresh interpreter (the worktree's gcs) and say which of HEAVY it imported.

    ``code`` may set ``exit_code``; the result is ``{"heavy": [...], "exit_code": ...}``.
    """
    probe = (
        "import json, sys\n"
        "exit_code = None\n"
        f"{code}\n"
        f"heavy = sorted(m for m in {HEAVY!r} if m in sys.modules)\n"
        "sys.stdout.write(json.dumps({'heavy': heavy, 'exit_code': exit_code}))\n"
    )
    res = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120, cwd=REPO,
                         check=False)  # fmt: skip
    assert res.returncode == 0, res.stderr
    out: dict[str, object] = json.loads(res.stdout.strip().splitlines()[-1])
    return out


def test_building_the_parser_imports_no_heavy_library() -> None:
    code = "from gcs.cli.main import build_parser\nbuild_parser()"
    assert _heavy_imported(code)["heavy"] == []


@pytest.mark.parametrize(
    ("argv", "exit_code"),
    [
        (["--help"], 0),
        (["plan", "--bogus", "missions/square.yaml"], 2),
        (["fly", "--rate", "x", "missions/square.yaml"], 2),
        (["sim", "--speed", "fast"], 2),
        (["log", "info"], 2),
        (["relay", "--loss", "much"], 2),
    ],
)
def test_help_and_argument_errors_import_no_heavy_library(argv: list[str], exit_code: int) -> None:
    code = (
        "import contextlib, io\n"
        "from gcs.cli.main import main\n"
        "with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):\n"
        "    try:\n"
        f"        main({argv!r})\n"
        "    except SystemExit as exc:\n"
        "        exit_code = exc.code"
    )
    assert _heavy_imported(code) == {"heavy": [], "exit_code": exit_code}


def test_the_mission_package_imports_its_names_on_first_use() -> None:
    code = (
        "import gcs.mission\n"
        "from gcs.mission import METHODS\n"
        "assert 'gcs.mission.loader' not in sys.modules\n"
        "assert 'linear' in METHODS\n"
        "from gcs.mission import Mission, load_mission, parse_mission\n"
        "from gcs.mission.model import Mission as M\n"
        "assert Mission is M and callable(load_mission) and callable(parse_mission)\n"
        "assert set(gcs.mission.__all__) <= set(dir(gcs.mission))\n"
        "try:\n"
        "    gcs.mission.nothing_of_that_name\n"
        "except AttributeError:\n"
        "    exit_code = 0"
    )
    out = _heavy_imported(code)
    assert out["exit_code"] == 0
    assert "numpy" in out["heavy"]  # the loader and its numpy, once asked for


def test_the_scenario_height_bound_is_the_wind_models() -> None:
    from sim.scenario import MAX_TURBULENCE_HEIGHT_M
    from sim.wind import FT_PER_M

    assert MAX_TURBULENCE_HEIGHT_M == 1000.0 / FT_PER_M
