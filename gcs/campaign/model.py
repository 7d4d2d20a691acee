"""The campaign file: missions × scenarios × seeds, and the ``gcs fly`` options of every run.

```yaml
name: sweep
missions: [../square.yaml, ../warehouse.yaml]      # relative to the campaign file
seeds: [1, 2, 3]                                   # or {from: 1, count: 100}
scenarios:                                         # default: [{name: calm}]
  - {name: calm}
  - {name: heavy, vehicle: ../scenarios/heavy-vehicle.yml}
  - {name: gusty, scenario: ../scenarios/windy.yml, hover_thrust_error: 0.05}
flight: {mode: attitude, rate_hz: 50}              # optional
```

:func:`load_campaign` checks everything before anything flies (the missions are read, every scenario goes
through ``sim.scenario``'s parser); every mistake is a :class:`CampaignError` naming
``file:line:column: key``. ``max_runs`` refuses a matrix larger than that.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gcs.campaign.errors import CampaignError
from gcs.campaign.located import ReadYaml, read_yaml
from gcs.campaign.scenarios import NAME, ScenarioSpec, parse_scenario_entry

DEFAULT_MAX_RUNS = 10_000
TOP_KEYS = ("name", "missions", "seeds", "scenarios", "flight")
FLIGHT_KEYS = ("mode", "rate_hz", "max_error_m", "observer", "ready_timeout_s", "vehicle_fence")


@dataclass(frozen=True)
class FlightSettings:
    """The ``gcs fly`` options of every run (its defaults when not given): ``mode`` (``--mode``),
    ``rate_hz`` (``--rate``), ``max_error_m`` (``--max-error``; None: the corridor's width, else 1 m),
    ``observer`` (``--observer``), ``ready_timeout_s`` (``--ready-timeout``), ``vehicle_fence``
    (``--vehicle-fence``: upload | off)."""

    mode: str = "attitude"
    rate_hz: float = 100.0
    max_error_m: float | None = None
    observer: bool = True
    ready_timeout_s: float = 120.0
    vehicle_fence: str = "upload"

    def option_changes(self) -> dict[str, Any]:
        """What ``gcs fly`` with these flags changes from :func:`gcs.default_options`."""
        changes: dict[str, Any] = {"mode": self.mode, "rate_hz": self.rate_hz,
                                   "ready_timeout_s": self.ready_timeout_s,
                                   "estimate_disturbance": self.observer}  # fmt: skip
        if self.max_error_m is not None:
            changes["max_error_m"] = self.max_error_m
        if self.vehicle_fence == "off":
            changes["vehicle_fence"] = None
        return changes

    def fly_flags(self) -> list[str]:
        """The same as ``gcs fly`` flags."""
        flags = ["--mode", self.mode, "--rate", f"{self.rate_hz:g}"]
        if self.max_error_m is not None:
            flags += ["--max-error", f"{self.max_error_m:g}"]
        if not self.observer:
            flags += ["--observer", "off"]
        if self.ready_timeout_s != FlightSettings.ready_timeout_s:
            flags += ["--ready-timeout", f"{self.ready_timeout_s:g}"]
        if self.vehicle_fence == "off":
            flags += ["--vehicle-fence", "off"]
        return flags

    def as_dict(self) -> dict[str, Any]:
        return {k: getattr(self, k) for k in FLIGHT_KEYS}


@dataclass(frozen=True)
class MissionRef:
    """A mission of the campaign: as written in the file (``name``) and where it is."""

    name: str
    path: Path


@dataclass(frozen=True)
class Campaign:
    name: str
    source: Path
    missions: tuple[MissionRef, ...]
    seeds: tuple[int, ...]
    scenarios: tuple[ScenarioSpec, ...]
    flight: FlightSettings = field(default_factory=FlightSettings)

    @property
    def size(self) -> int:
        return len(self.missions) * len(self.scenarios) * len(self.seeds)


def load_campaign(path: str | Path, *, max_runs: int = DEFAULT_MAX_RUNS) -> Campaign:
    """Read and check a campaign file (module docstring)."""
    p = Path(path)
    doc = read_yaml(p)
    data = doc.data
    if not isinstance(data, dict):
        raise CampaignError(f"{p}: a campaign is a mapping (name, missions, seeds, scenarios, flight), "
                            f"got {type(data).__name__}")  # fmt: skip
    for key in data:
        if key not in TOP_KEYS:
            raise doc.error((str(key),), f"unknown key; expected one of {', '.join(TOP_KEYS)}")
    base_dir = p.parent
    name = data.get("name", p.stem)
    if not isinstance(name, str) or not NAME.fullmatch(name):
        raise doc.error(("name",), f"expected a name of letters, digits, '_', '-', '.', got {name!r}")
    missions = _missions(doc, data.get("missions"), base_dir)
    n_seeds = _seed_count(doc, data.get("seeds"))
    entries = data.get("scenarios", [{"name": "calm"}])
    if not isinstance(entries, list) or not entries:
        raise doc.error(
            ("scenarios",), f"expected a list of scenarios ({{name: ..., keys}}), got {entries!r}"
        )
    size = len(missions) * len(entries) * n_seeds
    if size > max_runs:
        what = f"{len(missions)} missions × {len(entries)} scenarios × {n_seeds} seeds = {size} runs"
        raise doc.error(("seeds",), f"{what}, more than the limit of {max_runs} (--max-runs raises it)")
    seeds = _seeds(doc, data.get("seeds"))
    scenarios = tuple(parse_scenario_entry(doc, i, e, base_dir) for i, e in enumerate(entries))
    seen: dict[str, int] = {}
    for i, s in enumerate(scenarios):
        if s.name in seen:
            raise doc.error(("scenarios", i, "name"), f"{s.name!r} is scenarios[{seen[s.name]}]'s name too")
        seen[s.name] = i
    flight = _flight(doc, data.get("flight", {}))
    return Campaign(name, p, missions, seeds, scenarios, flight)


def _missions(doc: ReadYaml, value: Any, base_dir: Path) -> tuple[MissionRef, ...]:
    from gcs.errors import MissionError
    from gcs.mission import load_mission

    if not isinstance(value, list) or not value:
        raise doc.error(("missions",), f"expected a list of mission files, got {value!r}")
    out: list[MissionRef] = []
    for i, item in enumerate(value):
        if not isinstance(item, str) or not item:
            raise doc.error(("missions", i), f"expected a mission file name, got {item!r}")
        if item in (m.name for m in out):
            raise doc.error(("missions", i), f"{item} is listed twice")
        path = base_dir / item
        if not path.is_file():
            raise doc.error(("missions", i), f"no such mission file {path}")
        try:
            load_mission(path)
        except MissionError as exc:
            more = f" (and {len(exc.issues) - 1} more)" if len(exc.issues) > 1 else ""
            raise doc.error(("missions", i), f"invalid mission: {exc.issues[0]}{more}") from None
        out.append(MissionRef(item, path.resolve()))
    return tuple(out)


def _int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _seed_count(doc: ReadYaml, value: Any) -> int:
    if isinstance(value, list):
        if not value:
            raise doc.error(("seeds",), "expected at least one seed")
        return len(value)
    if isinstance(value, dict):
        for key in value:
            if key not in ("from", "count"):
                raise doc.error(("seeds", str(key)), "unknown key; expected from, count")
        start, count = value.get("from", 0), value.get("count")
        if not isinstance(start, int) or isinstance(start, bool) or start < 0:
            raise doc.error(("seeds", "from"), f"expected a whole number >= 0, got {start!r}")
        if not isinstance(count, int) or isinstance(count, bool) or count < 1:
            raise doc.error(("seeds", "count") if "count" in value else ("seeds",),
                            f"expected a count of seeds (a whole number >= 1), got {count!r}")  # fmt: skip
        return int(count)
    raise doc.error(("seeds",), f"expected a list of seeds or {{from: N, count: M}}, got {value!r}")


def _seeds(doc: ReadYaml, value: Any) -> tuple[int, ...]:
    if isinstance(value, dict):
        start = value.get("from", 0)
        return tuple(range(start, start + value["count"]))
    seen: set[int] = set()
    for i, s in enumerate(value):
        if not _int(s) or s < 0:
            raise doc.error(("seeds", i), f"expected a whole number >= 0, got {s!r}")
        if s in seen:
            raise doc.error(("seeds", i), f"seed {s} is listed twice")
        seen.add(s)
    return tuple(value)


def _flight(doc: ReadYaml, value: Any) -> FlightSettings:
    if not isinstance(value, dict):
        raise doc.error(("flight",), f"expected a mapping of gcs fly options, got {value!r}")
    for key in value:
        if key not in FLIGHT_KEYS:
            raise doc.error(("flight", str(key)), f"unknown key; expected one of {', '.join(FLIGHT_KEYS)}")
    checks: dict[str, tuple[Any, str]] = {
        "mode": (lambda v: v in ("attitude", "position"), "attitude or position"),
        "rate_hz": (_positive, "a positive number"),
        "max_error_m": (_positive, "a positive number"),
        "observer": (lambda v: isinstance(v, bool), "true or false"),
        "ready_timeout_s": (_positive, "a positive number"),
        "vehicle_fence": (lambda v: v in ("upload", "off"), "upload or off"),
    }  # fmt: skip
    for key, v in value.items():
        ok, expected = checks[key]
        if not ok(v):
            raise doc.error(("flight", key), f"expected {expected}, got {v!r}")
    given: dict[str, Any] = {}
    for k, v in value.items():
        given[k] = float(v) if k in ("rate_hz", "max_error_m", "ready_timeout_s") else v
    return FlightSettings(**given)


def _positive(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) and v > 0
