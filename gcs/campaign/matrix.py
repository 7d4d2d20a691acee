"""A campaign's runs: missions × scenarios × seeds, each with a stable id of what it flies.

The id is a hash of the run's inputs — the mission file's bytes (and its vehicle file's), the scenario's
name and parameters (a vehicle file by its bytes), the seed, the flight options — so a results table
knows which runs it has whatever the folder is called, and an edited mission or scenario is flown again.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

from gcs.campaign.errors import ResultsError
from gcs.campaign.instances import DEFAULT_BASE
from gcs.campaign.model import Campaign, MissionRef
from gcs.campaign.runner import RunSpec
from gcs.campaign.scenarios import ScenarioSpec, scenario_text

ID_CHARS = 16


def _file_hash(path: str | Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _mission_hash(mission: MissionRef) -> str:
    from gcs.mission import load_mission

    h = _file_hash(mission.path)
    vehicle = load_mission(mission.path).vehicle_path
    return f"{h}+{_file_hash(vehicle)}" if vehicle else h


def run_id(mission_hash: str, scenario: ScenarioSpec, seed: int, flight: dict[str, Any]) -> str:
    """The stable id of one run (module docstring)."""
    params = dict(scenario.params)
    if params.get("vehicle"):
        params["vehicle"] = _file_hash(params["vehicle"])
    key = {"mission": mission_hash, "scenario": scenario.name, "params": params, "seed": seed,
           "flight": flight}  # fmt: skip
    return hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:ID_CHARS]


def write_scenarios(campaign: Campaign, folder: Path) -> dict[str, Path]:
    """Every scenario as a file in ``folder`` (what the reproducing ``gcs fly`` lines name)."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
        out: dict[str, Path] = {}
        for s in campaign.scenarios:
            path = folder / f"{s.name}.yml"
            path.write_text(scenario_text(s), encoding="utf-8")
            out[s.name] = path.resolve()
    except OSError as exc:
        raise ResultsError(f"{folder}: cannot write the scenario files: {exc.strerror or exc}") from None
    return out


def plan_runs(
    campaign: Campaign, *, scenario_files: dict[str, Path], log_dir: Path, keep_logs: bool = False,
    instance_base: int = DEFAULT_BASE,
) -> list[RunSpec]:  # fmt: skip
    """The runs, mission by mission, scenario by scenario, seed by seed."""
    flight = campaign.flight.as_dict()
    changes = campaign.flight.option_changes()
    flags = tuple(campaign.flight.fly_flags())
    runs = []
    for mission in campaign.missions:
        mh = _mission_hash(mission)
        for scenario in campaign.scenarios:
            for seed in campaign.seeds:
                runs.append(RunSpec(
                    run_id=run_id(mh, scenario, seed, flight), mission=mission.name,
                    mission_path=str(mission.path), scenario=scenario,
                    scenario_file=str(scenario_files[scenario.name]), seed=seed, flight=changes,
                    fly_flags=flags, log_dir=str(log_dir.resolve()), keep_logs=keep_logs,
                    instance_base=instance_base,
                ))  # fmt: skip
    return runs
