"""Small things a new user meets first, each as it should be: help without markup, a missing file's error,
the CSV's units, output permissions, figures from anywhere, the README's list of docs, flights/ ignored."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from gcs.cli.main import _parsers, build_parser

REPO = Path(__file__).resolve().parents[2]


def gcs(*args: str | Path, cwd: Path = REPO, umask: str | None = None) -> subprocess.CompletedProcess[str]:
    cmd = [sys.executable, "-m", "gcs.cli.main", *map(str, args)]
    if umask is not None:  # the umask of a shell that runs it
        cmd = ["sh", "-c", f'umask {umask} && exec "$@"', "sh", *cmd]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=120, cwd=cwd, check=False)


def test_no_help_text_shows_rest_markup() -> None:
    for p in _parsers(build_parser()):
        text = p.format_help()
        assert "``" not in text, (p.prog, text)
        assert ":func:`" not in text, p.prog
        assert ":class:`" not in text, p.prog
    assert len(_parsers(build_parser())) >= 12  # every subcommand was looked at


def test_a_missing_mission_file_is_named_without_a_position(tmp_path: Path) -> None:
    res = gcs("plan", "no-such-mission.yaml", cwd=tmp_path)
    assert res.returncode == 2
    assert "no-such-mission.yaml: file not found" in res.stderr
    assert ":0:0" not in res.stderr


@pytest.mark.parametrize(("umask", "mode"), [("022", 0o644), ("077", 0o600)])
def test_outputs_get_the_usual_permissions(tmp_path: Path, umask: str, mode: int) -> None:
    out = tmp_path / "s.csv"
    res = gcs("plan", REPO / "missions" / "square.yaml", "--csv", out, "--dt", "0.5", umask=umask)
    assert res.returncode == 0, res.stderr
    assert out.stat().st_mode & 0o777 == mode


def test_the_csv_header_names_each_unit(tmp_path: Path) -> None:
    out = tmp_path / "s.csv"
    assert gcs("plan", REPO / "missions" / "square.yaml", "--csv", out, "--dt", "0.5").returncode == 0
    header = out.read_text().splitlines()[0].split(",")
    unitless = [c for c in header if "_" not in c and c not in ("qw", "qx", "qy", "qz")]
    assert not unitless, unitless  # a quaternion has none
    assert header[:5] == ["t_s", "x_m", "y_m", "z_m", "yaw_rad"]


def test_figures_render_outside_the_repository(tmp_path: Path) -> None:
    res = gcs("figures", "--out", tmp_path / "figs", "--only", "fig2", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert (tmp_path / "figs" / "fig2.png").read_bytes()[:4] == b"\x89PNG"


def test_the_readme_links_every_doc() -> None:
    readme = (REPO / "README.md").read_text(encoding="utf-8")
    docs = sorted(p.name for p in (REPO / "docs").iterdir() if p.suffix in (".md", ".json"))
    missing = [d for d in docs if f"docs/{d}" not in readme]
    assert not missing, missing


def test_flight_logs_are_not_committed() -> None:
    res = subprocess.run(["git", "check-ignore", "-q", "flights/20261218T000000Z-square.mcap"], cwd=REPO,
                         check=False)  # fmt: skip
    if res.returncode == 128:
        pytest.skip("not a git checkout")
    assert res.returncode == 0, "flights/ is in .gitignore"


@pytest.mark.parametrize(
    "args",
    [("sim", "--instance", "255"), ("sim", "--instance", "250", "--count", "6"), ("sim", "--instance", "-1"),
     ("fly", "missions/square.yaml", "--instance", "300"), ("sim", "--count", "0")],
)  # fmt: skip
def test_an_instance_beyond_system_id_255_is_a_usage_error(args: tuple[str, ...]) -> None:
    res = gcs(*args)
    assert res.returncode == 2, res.stderr
    assert "Traceback" not in res.stderr
    assert ("0 to 254" in res.stderr) or ("--count must be 1 to" in res.stderr), res.stderr
