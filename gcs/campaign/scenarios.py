"""A campaign's scenarios: the bundled vehicle's scenario keys (``sim.scenario``) with a name and an
optional base file, checked by ``sim.scenario``'s own parser, and written back as a scenario file.

An entry ``{name: gusty, scenario: ../scenarios/windy.yml, hover_thrust_error: 0.05}`` is the file's
scenario with the inline keys laid over it (a relative ``scenario`` or ``vehicle``: to the campaign file's
folder). Its parameters are the full scenario flattened to dotted keys (``wind.gusts_mps``), the columns of
the results table, and :func:`scenario_text` the file the bundled vehicle flies.
"""

from __future__ import annotations

import dataclasses
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from gcs.campaign.errors import CampaignError
from gcs.campaign.located import Key, ReadYaml

OWN_KEYS = ("name", "scenario")  # the campaign's keys in a scenario entry; the rest are the simulator's
NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,63}")
_INLINE = "<inline>"
_PROBLEM = re.compile(rf"^{re.escape(_INLINE)}(?::\d+:\d+)?: (?P<key>[A-Za-z0-9_.]+): (?P<rest>.*)$", re.S)
VECTOR_AXES = ("n", "e", "d")


@dataclass(frozen=True)
class ScenarioSpec:
    """One scenario of the matrix: its name and its parameters (dotted keys, every key of the scenario;
    ``vehicle`` an absolute path or None, ``motor_time_constant_s`` None: the vehicle file's)."""

    name: str
    params: dict[str, Any]


def parse_scenario_entry(doc: ReadYaml, index: int, entry: Any, base_dir: Path) -> ScenarioSpec:
    """The scenario entry ``scenarios[index]`` of ``doc``, checked; a mistake is a located error."""
    from sim.scenario import Scenario, ScenarioError, apply_overrides, load_scenario, parse_scenario

    at: Key = ("scenarios", index)
    if not isinstance(entry, dict):
        raise doc.error(at, f"expected a mapping with a name and scenario keys, got {entry!r}")
    name = entry.get("name")
    if not isinstance(name, str) or not NAME.fullmatch(name):
        what = f"expected a name of letters, digits, '_', '-', '.' (a file name), got {name!r}"
        raise doc.error((*at, "name") if "name" in entry else at, what)
    base = Scenario()
    if "scenario" in entry:
        file = entry["scenario"]
        if not isinstance(file, str) or not file:
            raise doc.error((*at, "scenario"), f"expected a scenario file name, got {file!r}")
        try:
            base = load_scenario(base_dir / file)
        except ScenarioError as exc:
            raise doc.error((*at, "scenario"), str(exc)) from None
    inline = {str(k): v for k, v in entry.items() if k not in OWN_KEYS}
    try:
        parsed = parse_scenario(yaml.safe_dump(inline), source=_INLINE, base_dir=base_dir)
    except ScenarioError as exc:
        raise _relocated(doc, at, str(exc)) from None
    overrides: dict[str, Any] = {}
    for key, value in inline.items():
        if key == "wind":
            overrides.update({f"wind.{sub}": v for sub, v in value.items()})
        else:
            overrides[key] = parsed.vehicle if key == "vehicle" else value
    try:
        merged = apply_overrides(base, overrides)
    except ScenarioError as exc:  # checked already, key by key
        raise doc.error(at, str(exc)) from None
    return ScenarioSpec(name, scenario_params(dataclasses.replace(merged, source="")))


def _relocated(doc: ReadYaml, at: Key, message: str) -> CampaignError:
    """``sim.scenario``'s message about the inline keys, located in the campaign file."""
    m = _PROBLEM.match(message)
    if m is None:
        return doc.error(at, message.removeprefix(f"{_INLINE}: "))
    key, rest = m.group("key"), m.group("rest")
    if rest.startswith("unknown key"):
        rest += f" (and {', '.join(OWN_KEYS)})"
    return doc.error((*at, *key.split(".")), rest)


def scenario_params(scenario: Any) -> dict[str, Any]:
    """A ``sim.scenario.Scenario`` as dotted keys: ``vehicle``, ``wind.*``, ``battery_sag``, ..."""
    out: dict[str, Any] = {}
    for f in dataclasses.fields(scenario):
        if f.name == "source":
            continue
        value = getattr(scenario, f.name)
        if f.name == "wind":
            for w in dataclasses.fields(value):
                v = getattr(value, w.name)
                out[f"wind.{w.name}"] = [float(x) for x in v] if isinstance(v, tuple) else _number(v)
        else:
            out[f.name] = _number(value)
    return out


def _number(value: Any) -> Any:
    """Numbers as floats (a column is one type), anything else as it is."""
    return float(value) if isinstance(value, int | float) and not isinstance(value, bool) else value


def scenario_text(spec: ScenarioSpec) -> str:
    """The scenario file of ``spec`` (what ``gcs sim --scenario`` reads); None values are left out."""
    data: dict[str, Any] = {}
    for key, value in spec.params.items():
        if value is None:
            continue
        head, _, tail = key.partition(".")
        if tail:
            data.setdefault(head, {})[tail] = value
        else:
            data[key] = value
    header = f"# Scenario {spec.name!r} of a gcs campaign (docs/campaigns.md), every key written out.\n"
    return header + yaml.safe_dump(data, sort_keys=False)


def param_columns(params: dict[str, Any]) -> dict[str, Any]:
    """The parameters as table columns: a vector as one column per axis (``wind.mean_ned_mps.n``)."""
    out: dict[str, Any] = {}
    for key, value in params.items():
        if isinstance(value, list):
            out.update({f"{key}.{axis}": v for axis, v in zip(VECTOR_AXES, value, strict=True)})
        else:
            out[key] = value
    return out
