"""One run of a campaign, on a worker: a lockstep bundled flight at the machine's speed, as a table row.

:func:`fly_run` is a function of its :class:`RunSpec` (mission, scenario, seed, flight options): it writes
the scenario file in a temporary folder, leases an instance of its own (:mod:`gcs.campaign.instances`),
flies :func:`gcs.fly` (``SimOptions(speed=math.inf, lockstep=True, ..., args=("--seed", N))``), and returns
a flat row: the run's inputs, every scalar of the flight summary, the scenario's parameters, the exit
code, the wall time and the error. Nothing it raises is the flight's: a failed run is a row with an
``error``. ``gcs.fly`` stops the bundled vehicle whatever happens. The flight log (and the vehicle's) is
kept only for a failed run, unless ``keep_logs``.
"""

from __future__ import annotations

import dataclasses
import math
import shlex
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from gcs.campaign.instances import DEFAULT_BASE, DEFAULT_SPAN, lease_instance
from gcs.campaign.scenarios import ScenarioSpec, param_columns, scenario_text
from gcs.exitcode import ExitCode

ATTEMPTS = 3  # a flight that never got going on its instance is flown again on another one
# Why a flight that sent no setpoint may be another's fault: a ground station or vehicle outside the
# campaign took the instance's ports between the check and the binds (gcs's udpin binds with SO_REUSEADDR:
# a second ground station on the port takes the vehicle's datagrams), and the vehicle went unheard.
RACE_CODES = (ExitCode.LINK, ExitCode.LINK_TIMEOUT, ExitCode.PREFLIGHT)


@dataclass(frozen=True)
class RunSpec:
    """Everything a run needs (picklable: it goes to the workers). ``mission``: as the campaign names
    it; ``mission_path``: where the workers read it; ``scenario_file``: the client's copy of the scenario
    (for the reproducing command); ``flight``: ``gcs fly`` option changes and ``fly_flags`` their flags."""

    run_id: str
    mission: str
    mission_path: str
    scenario: ScenarioSpec
    scenario_file: str
    seed: int
    flight: dict[str, Any]
    fly_flags: tuple[str, ...]
    log_dir: str
    keep_logs: bool = False
    instance_base: int = DEFAULT_BASE
    instance_span: int = DEFAULT_SPAN

    def command(self) -> str:
        """The ``gcs fly`` line that flies this run again (the same flight, in lockstep)."""
        args = ["gcs", "fly", self.mission_path, "--sim-speed", "max", "--scenario", self.scenario_file,
                "--sim-arg=--seed", f"--sim-arg={self.seed}", *self.fly_flags]  # fmt: skip
        return shlex.join(args)


@dataclass(frozen=True)
class _Outcome:
    summary: dict[str, Any] | None
    exit_code: int
    error: str | None


def fly_run(run: RunSpec, *, now: Callable[[], float] = time.perf_counter,
            lock_dir: Path | None = None) -> dict[str, Any]:  # fmt: skip
    """Fly ``run`` and return its row (module docstring)."""
    t0 = now()
    log = Path(run.log_dir) / f"{run.run_id}.mcap"
    vehicle_log = log.with_name(f"{run.run_id}-vehicle.mcap")
    instance, attempts = -1, 0
    skip: list[int] = []
    with tempfile.TemporaryDirectory(prefix="gcs-campaign-") as tmp:
        scenario = Path(tmp) / f"{run.scenario.name}.yml"
        scenario.write_text(scenario_text(run.scenario), encoding="utf-8")
        Path(run.log_dir).mkdir(parents=True, exist_ok=True)
        while attempts < ATTEMPTS:
            attempts += 1
            _remove(log, vehicle_log)
            with lease_instance(base=run.instance_base, span=run.instance_span, lock_dir=lock_dir,
                                skip=skip) as instance:  # fmt: skip
                outcome = _fly(run, instance, scenario, log)
            if not _unheard(outcome):
                break
            skip.append(instance)  # another instance, in case someone outside the campaign has this one
    if outcome.exit_code == ExitCode.OK and not run.keep_logs:
        _remove(log, vehicle_log)
    row: dict[str, Any] = {"run_id": run.run_id, "mission": run.mission, "scenario": run.scenario.name,
                           "seed": run.seed}  # fmt: skip
    row.update(_scalars(outcome.summary))
    row.update(param_columns(run.scenario.params))
    row.update({"exit_code": int(outcome.exit_code), "error": outcome.error, "wall_s": now() - t0,
                "instance": instance, "attempts": attempts, "log": _kept(log),
                "vehicle_log": _kept(vehicle_log), "command": run.command()})  # fmt: skip
    return row


def _fly(run: RunSpec, instance: int, scenario: Path, log: Path) -> _Outcome:
    from gcs.errors import GcsError
    from gcs.fly_api import FlightAborted, SimOptions, default_options, fly

    sim = SimOptions(instance=instance, speed=math.inf, lockstep=True, scenario=scenario,
                     args=("--seed", str(run.seed)))  # fmt: skip
    try:
        options = default_options(run.mission_path, sim=sim, **run.flight)
        summary = fly(run.mission_path, sim=sim, options=options, recorder=log)
        return _Outcome(dataclasses.asdict(summary), ExitCode.OK, None)
    except FlightAborted as exc:
        info = dataclasses.asdict(exc.summary) if exc.summary is not None else None
        return _Outcome(info, exc.exit_code, str(exc))
    except GcsError as exc:
        return _Outcome(None, exc.exit_code, f"{type(exc).__name__}: {exc}")
    except Exception as exc:  # a bug or the machine: the row says so, the campaign goes on
        return _Outcome(None, ExitCode.FAILED, f"{type(exc).__name__}: {exc}")


def _unheard(outcome: _Outcome) -> bool:
    """The flight failed before its first setpoint, in a way a stranger on its ports explains."""
    sent = (outcome.summary or {}).get("setpoints") or 0
    return outcome.exit_code in RACE_CODES and sent == 0


SUMMARY_SKIP = ("log",)  # the row's own log column: kept logs only


def _scalars(summary: dict[str, Any] | None) -> dict[str, Any]:
    """Every scalar field of the summary (numbers, strings, booleans, None), in its order."""
    if summary is None:
        return {}
    return {k: v for k, v in summary.items()
            if k not in SUMMARY_SKIP and (v is None or isinstance(v, bool | int | float | str))}  # fmt: skip


def _kept(path: Path) -> str | None:
    return str(path) if path.exists() else None


def _remove(*paths: Path) -> None:
    for p in paths:
        p.unlink(missing_ok=True)
