"""gcs.fly against the bundled vehicle: docs/api.md's flying examples, and the summary `gcs fly --json`
prints is the API's FlightSummary."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

import gcs
from tests.api_docs import Example, examples, run

REPO = Path(__file__).resolve().parents[2]
SQUARE = REPO / "missions" / "square.yaml"


@pytest.mark.parametrize("example", [e for e in examples() if e.flies], ids=lambda e: e.name)
def test_a_flying_example_runs(example: Example, tmp_path: Path) -> None:
    run(example, tmp_path)


def _kind(value: Any) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "bool"
    if isinstance(value, int | float):
        return "number"
    return type(value).__name__


def test_gcs_fly_json_is_the_summary_of_gcs_fly(tmp_path: Path) -> None:
    """Both abort at the first tracking sample (2 mm): the same flight, quickly, from both."""
    instance = gcs.free_instance(30)
    res = subprocess.run(
        [sys.executable, "-m", "gcs.cli.main", "fly", str(SQUARE), "--sim-speed", "2", "--instance",
         str(instance), "--max-error", "0.002", "--log", str(tmp_path / "cli.mcap"), "--json"],
        capture_output=True, text=True, timeout=240, cwd=REPO, check=False,
    )  # fmt: skip
    assert res.returncode == gcs.ExitCode.TRACKING, res.stderr + res.stdout
    cli = json.loads(res.stdout)

    sim = gcs.SimOptions(instance=gcs.free_instance(30), speed=2.0)
    options = gcs.default_options(SQUARE, sim=sim, max_error_m=0.002)
    with pytest.raises(gcs.FlightAborted) as err:
        gcs.fly(SQUARE, sim=sim, options=options, recorder=tmp_path / "api.mcap")
    assert err.value.exit_code == gcs.ExitCode.TRACKING
    summary = err.value.summary
    assert isinstance(summary, gcs.FlightSummary)
    api = dataclasses.asdict(summary)

    assert list(cli) == list(api) == [f.name for f in dataclasses.fields(gcs.FlightSummary)]
    assert {k: _kind(v) for k, v in cli.items()} == {k: _kind(v) for k, v in api.items()}
    for key in ("link", "vehicle_fence", "flight_params", "disturbance"):
        assert set(cli[key]) == set(api[key]), key
    assert cli["result"].startswith("aborted: tracking error")
    assert api["result"].startswith("aborted: tracking error")
    assert cli["vehicle_model"] == api["vehicle_model"]
