"""MAVLink 2 signing end to end: signed, gcs fly flies a vehicle requiring signing; unsigned, it cannot."""

from __future__ import annotations

import json
import os
import secrets
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def gcs(*args: str | Path, timeout: float = 240) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "gcs.cli.main", *map(str, args)], capture_output=True,
                          text=True, timeout=timeout, cwd=REPO, check=False)  # fmt: skip


def _key(tmp_path: Path, mode: int = 0o600) -> Path:
    path = tmp_path / "key.hex"
    path.write_text(secrets.token_hex(32))
    os.chmod(path, mode)
    return path


def test_signed_flight_of_a_vehicle_that_requires_signing(tmp_path: Path) -> None:
    mission = REPO / "missions" / "square.yaml"
    res = gcs("fly", mission, "--sim-speed", "max", "--instance", "25", "--signing-key", _key(tmp_path),
              "--require-signing", "--log", tmp_path / "f.mcap", "--json")  # fmt: skip
    assert res.returncode == 0, res.stderr + res.stdout
    summary = json.loads(res.stdout)
    assert summary["result"] == "completed"
    assert summary["rms_error_m"] <= 0.05


def test_unsigned_gcs_cannot_command_a_vehicle_that_requires_signing(tmp_path: Path) -> None:
    key = _key(tmp_path)
    sim = subprocess.Popen([sys.executable, "-m", "gcs.cli.main", "sim", "--instance", "26", "--speed", "2",
                            "--signing-key", str(key), "--require-signing"], cwd=REPO,
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
    try:
        mission = REPO / "missions" / "square.yaml"
        res = gcs(
            "fly",
            mission,
            "--connect",
            "udpin:127.0.0.1:14566",
            "--sim-speed",
            "2",
            "--log",
            tmp_path / "u.mcap",
            "--json",
            "--vehicle-fence",
            "off",
            timeout=120,
        )  # fmt: skip (else its unanswered PARAM_SET stops it)
    finally:
        sim.terminate()
        sim.wait(timeout=15)
    assert res.returncode != 0
    assert "arm" in res.stderr.lower()
    assert "Traceback" not in res.stderr


def test_a_key_file_others_can_read_is_refused(tmp_path: Path) -> None:
    res = gcs("fly", REPO / "missions" / "square.yaml", "--signing-key", _key(tmp_path, 0o644), timeout=60)
    assert res.returncode == 2
    assert "readable by others" in res.stderr
