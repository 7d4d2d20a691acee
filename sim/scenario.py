"""Scenarios: how the simulated vehicle differs from the model the ground station flies with.

A scenario is a YAML mapping (every key optional, SI units; docs/sim.md "Scenarios")::

    vehicle: heavy-vehicle.yaml      # a vehicle file (relative: to this file's folder)
    wind:
      mean_ned_mps: [0.0, -3.0, 0.0] # steady air velocity, world NED (this one blows towards the west)
      turbulence_mps: 0.8            # Dryden, horizontal intensity σ (standard deviation)
      turbulence_model: dryden       # the only one
      turbulence_height_m: 5.0       # reference height of the low-altitude Dryden scales
      gusts_mps: 2.0                 # 1-cosine gust amplitude A
      gust_duration_s: 2.0           # T
      gust_interval_s: 8.0           # mean time between gust starts (Poisson)
    battery_sag: 0.10                # thrust for a command falls to 1 − 0.10 ...
    battery_sag_over_s: 30.0         # ... linearly over 30 s of armed time, then stays
    motor_time_constant_s: 0.04      # overrides the vehicle file's motor lag
    sensor_latency_s: 0.1            # position/velocity fixes reach the estimator this late
    hover_thrust_error: 0.15         # MPC_THR_HOVER served 15 % above the true hover thrust

:func:`load_scenario` reads a file, :func:`apply_overrides` lays command-line values over it (the same
checks), :func:`add_scenario_arguments` / :func:`scenario_from_args` are the options of ``python -m sim``
and ``gcs sim``. Problems raise :class:`ScenarioError` (a ``ValueError``) naming the file, line, column
and key, or the option. The random parts draw from Generators spawned from ``SeedSequence(seed)``
(:func:`scenario_rng`), apart from the sensors' ``default_rng(seed)``: a scenario never changes the
sensor noise.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import yaml

if TYPE_CHECKING:  # numpy, sim.dynamics and sim.wind (scipy) are imported where used: the options stay light
    import numpy as np

    from sim.dynamics import BatterySag
    from sim.wind import ScenarioWind

TURBULENCE_STREAM = 0
"""Index of the turbulence's Generator among the children of ``SeedSequence(seed)``."""
GUST_STREAM = 1
"""Index of the gusts' Generator."""
MAX_TURBULENCE_HEIGHT_M = 1000.0 * 0.3048  # the low-altitude Dryden form: h <= 1000 ft (sim.wind.FT_PER_M)


class ScenarioError(ValueError):
    """A scenario file or option that cannot be used; the message says where and why."""


# ----- the scenario -------------------------------------------------------------------------------------
@dataclass(frozen=True)
class WindScenario:
    """Steady wind, Dryden turbulence and 1-cosine gusts (``sim.wind``); all zero = calm air."""

    mean_ned_mps: tuple[float, float, float] = (0.0, 0.0, 0.0)
    turbulence_mps: float = 0.0
    turbulence_model: str = "dryden"
    turbulence_height_m: float = 5.0
    gusts_mps: float = 0.0
    gust_duration_s: float = 2.0
    gust_interval_s: float = 8.0

    def __post_init__(self) -> None:
        _check_fields(self, _WIND_RULES, "wind.")
        object.__setattr__(self, "mean_ned_mps", tuple(float(v) for v in self.mean_ned_mps))

    @property
    def calm(self) -> bool:
        return not any(self.mean_ned_mps) and self.turbulence_mps == 0.0 and self.gusts_mps == 0.0


@dataclass(frozen=True)
class Scenario:
    """How the flown vehicle differs from its model (module docstring); ``Scenario()`` = no difference.

    ``vehicle``: path of a vehicle file (None: the bundled default, or ``SimConfig.vehicle_file``).
    ``motor_time_constant_s``: None keeps the vehicle file's. ``source``: where it was read from.
    """

    vehicle: str | None = None
    wind: WindScenario = field(default_factory=WindScenario)
    battery_sag: float = 0.0
    battery_sag_over_s: float = 60.0
    motor_time_constant_s: float | None = None
    sensor_latency_s: float = 0.0
    hover_thrust_error: float = 0.0
    source: str = field(default="", compare=False)

    def __post_init__(self) -> None:
        if not isinstance(self.wind, WindScenario):
            raise ScenarioError(f"wind: expected a WindScenario, got {type(self.wind).__name__}")
        _check_fields(self, _RULES, "")

    @property
    def battery(self) -> BatterySag | None:
        """The physics' battery model, None without sag."""
        from sim.dynamics import BatterySag

        return BatterySag(self.battery_sag, self.battery_sag_over_s) if self.battery_sag > 0 else None

    def make_wind(self, seed: int) -> ScenarioWind | None:
        """The air the vehicle flies in (None: calm), its random parts seeded from ``seed``."""
        from sim.wind import OneCosineGusts, ScenarioWind

        w = self.wind
        if w.calm:
            return None
        gusts = None
        if w.gusts_mps > 0:
            gusts = OneCosineGusts(
                w.gusts_mps, w.gust_duration_s, w.gust_interval_s, scenario_rng(seed, GUST_STREAM)
            )
        return ScenarioWind(
            w.mean_ned_mps,
            turbulence_mps=w.turbulence_mps,
            turbulence_height_m=w.turbulence_height_m,
            turbulence_rng=scenario_rng(seed, TURBULENCE_STREAM) if w.turbulence_mps > 0 else None,
            gusts=gusts,
        )

    def describe(self) -> str:
        """One line: what differs ("" if nothing does)."""
        w, parts = self.wind, []
        if self.vehicle is not None:
            parts.append(f"vehicle {Path(self.vehicle).name}")
        if any(w.mean_ned_mps):
            parts.append("wind NED ({:g}, {:g}, {:g}) m/s".format(*w.mean_ned_mps))
        if w.turbulence_mps > 0:
            parts.append(f"Dryden σ {w.turbulence_mps:g} m/s")
        if w.gusts_mps > 0:
            parts.append(f"gusts {w.gusts_mps:g} m/s every {w.gust_interval_s:g} s")
        if self.battery_sag > 0:
            parts.append(f"battery sag {self.battery_sag:.0%} over {self.battery_sag_over_s:g} s")
        if self.motor_time_constant_s is not None:
            parts.append(f"motor τ {self.motor_time_constant_s:g} s")
        if self.sensor_latency_s > 0:
            parts.append(f"sensor latency {self.sensor_latency_s:g} s")
        if self.hover_thrust_error != 0:
            parts.append(f"hover thrust served {self.hover_thrust_error:+.0%}")
        return ", ".join(parts)


def scenario_rng(seed: int, stream: int) -> np.random.Generator:
    """Child ``stream`` of ``SeedSequence(seed)`` (= ``SeedSequence(seed).spawn(n)[stream]``)."""
    import numpy as np

    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed, spawn_key=(stream,))))


# ----- rules: one table for the dataclasses, the files and the options ------------------------------------
@dataclass(frozen=True)
class _Rule:
    """What a key accepts: ``kind`` number | vector3 | path | choice, numeric bounds, the CLI option."""

    kind: Literal["number", "vector3", "path", "choice"]
    low: float = -math.inf
    low_open: bool = False
    high: float = math.inf
    high_open: bool = False
    option: str = ""
    choices: tuple[str, ...] = ()
    optional: bool = False  # None allowed (the dataclass default)

    def problem(self, value: Any) -> str | None:
        if value is None and self.optional:
            return None
        if self.kind == "path":
            return None if isinstance(value, str) and value else f"expected a file name, got {value!r}"
        if self.kind == "choice":
            ok = isinstance(value, str) and value in self.choices
            return None if ok else f"expected one of {', '.join(self.choices)}, got {value!r}"
        if self.kind == "vector3":
            if not isinstance(value, list | tuple) or len(value) != 3:
                return f"expected a list of three numbers [north, east, down], got {value!r}"
            return next((p for p in (self._number(v) for v in value) if p), None)
        return self._number(value) or self._bounds(float(value))

    @staticmethod
    def _number(value: Any) -> str | None:
        if isinstance(value, bool) or not isinstance(value, int | float):
            hint = " (YAML 1.1 reads '3e-6' as a string: write 3.0e-6)" if _numeric_string(value) else ""
            return f"expected a number, got {value!r}{hint}"
        return None if math.isfinite(value) else f"expected a finite number, got {value}"

    def _bounds(self, v: float) -> str | None:
        below = v <= self.low if self.low_open else v < self.low
        above = v >= self.high if self.high_open else v > self.high
        if not (below or above):
            return None
        lo = "" if self.low == -math.inf else f"{'>' if self.low_open else '>='} {self.low:g}"
        hi = "" if self.high == math.inf else f"{'<' if self.high_open else '<='} {self.high:g}"
        return f"must be {' and '.join(s for s in (lo, hi) if s)}, got {v:g}"


def _numeric_string(value: Any) -> bool:
    try:
        float(value)
    except (TypeError, ValueError):
        return False
    return isinstance(value, str)


def _nonneg(option: str = "", *, optional: bool = False) -> _Rule:
    return _Rule("number", low=0.0, option=option, optional=optional)


def _positive() -> _Rule:
    return _Rule("number", low=0.0, low_open=True)


_WIND_RULES: dict[str, _Rule] = {
    "mean_ned_mps": _Rule("vector3", option="--wind"),
    "turbulence_mps": _nonneg("--turbulence"),
    "turbulence_model": _Rule("choice", choices=("dryden",)),
    "turbulence_height_m": _Rule("number", low=0.0, low_open=True, high=MAX_TURBULENCE_HEIGHT_M),
    "gusts_mps": _nonneg("--gusts"),
    "gust_duration_s": _positive(),
    "gust_interval_s": _positive(),
}
_RULES: dict[str, _Rule] = {
    "vehicle": _Rule("path", option="--vehicle", optional=True),
    "battery_sag": _Rule("number", low=0.0, high=1.0, high_open=True, option="--battery-sag"),
    "battery_sag_over_s": _nonneg(),
    "motor_time_constant_s": _nonneg("--motor-tau", optional=True),
    "sensor_latency_s": _nonneg("--sensor-latency"),
    "hover_thrust_error": _Rule("number", low=-1.0, low_open=True, option="--hover-thrust-error"),
}


def _check_fields(obj: Any, rules: Mapping[str, _Rule], prefix: str) -> None:
    for key, rule in rules.items():
        problem = rule.problem(getattr(obj, key))
        if problem:
            raise ScenarioError(f"{prefix}{key}: {problem}")


def _rule(dotted: str) -> _Rule | None:
    head, _, tail = dotted.partition(".")
    return _WIND_RULES.get(tail) if head == "wind" and tail else _RULES.get(dotted)


# ----- files ------------------------------------------------------------------------------------------------
Locator = Callable[[str], str]  # dotted key -> "file:line:column: key" (or the option's name)


def load_scenario(path: str | Path) -> Scenario:
    """Read a scenario file; a relative ``vehicle`` is resolved against the file's folder."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"{p}: cannot read the scenario: {exc}") from None
    return parse_scenario(text, source=str(p), base_dir=p.parent)


def parse_scenario(text: str, *, source: str = "<string>", base_dir: str | Path = ".") -> Scenario:
    """Parse a scenario's YAML text (``source`` names it in messages)."""
    try:
        marks = _key_marks(text, source)
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"{source}:{mark.line + 1}:{mark.column + 1}" if mark is not None else source
        raise ScenarioError(f"{where}: not valid YAML: {getattr(exc, 'problem', None) or exc}") from None
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ScenarioError(
            f"{source}: a scenario is one mapping of keys to values, got {type(data).__name__}"
        )

    def locate(dotted: str) -> str:
        line_col = marks.get(dotted)
        return f"{source}:{line_col[0]}:{line_col[1]}: {dotted}" if line_col else f"{source}: {dotted}"

    values = _flatten(data, locate)
    if "vehicle" in values:
        values["vehicle"] = _resolve_vehicle(values["vehicle"], Path(base_dir), locate)
    return _build(Scenario(source=source), values, locate)


def _key_marks(text: str, source: str) -> dict[str, tuple[int, int]]:
    """1-based (line, column) of every key, dotted ("wind.gusts_mps"); duplicate keys are refused."""
    out: dict[str, tuple[int, int]] = {}

    def walk(node: yaml.Node, prefix: str) -> None:
        if not isinstance(node, yaml.MappingNode):
            return
        for key, value in node.value:
            name = f"{prefix}{key.value}"
            mark = (key.start_mark.line + 1, key.start_mark.column + 1)
            if name in out:
                raise ScenarioError(f"{source}:{mark[0]}:{mark[1]}: {name}: given twice")
            out[name] = mark
            if prefix == "":
                walk(value, f"{name}.")

    root = yaml.compose(text, Loader=yaml.SafeLoader)
    if root is not None:
        walk(root, "")
    return out


def _flatten(data: Mapping[Any, Any], locate: Locator) -> dict[str, Any]:
    """{"wind": {"gusts_mps": 2}} → {"wind.gusts_mps": 2}; unknown keys refused."""
    out: dict[str, Any] = {}
    for key, value in data.items():
        if key == "wind":
            if not isinstance(value, dict):
                raise ScenarioError(f"{locate('wind')}: expected a mapping of wind keys, got {value!r}")
            for sub, v in value.items():
                _known(f"wind.{sub}", locate)
                out[f"wind.{sub}"] = v
        else:
            _known(str(key), locate)
            out[str(key)] = value
    return out


def _known(dotted: str, locate: Locator) -> None:
    if _rule(dotted) is None:
        wind = dotted.startswith("wind.")
        keys = [f"wind.{k}" for k in _WIND_RULES] if wind else [*_RULES, "wind"]
        raise ScenarioError(f"{locate(dotted)}: unknown key; expected one of {', '.join(keys)}")


def _resolve_vehicle(value: Any, base_dir: Path, locate: Locator) -> Any:
    """A relative vehicle path against ``base_dir``; the file must exist and be a valid vehicle."""
    if not isinstance(value, str) or not value:
        return value  # _build reports the type
    path = Path(value) if Path(value).is_absolute() else base_dir / value
    check_vehicle_file(str(path), locate("vehicle"))
    return str(path)


def check_vehicle_file(path: str, where: str) -> None:
    """Refuse a vehicle file that is missing or invalid (``where`` prefixes the message)."""
    from sim.params import load_params

    try:
        load_params(path)
    except FileNotFoundError:
        raise ScenarioError(f"{where}: no such vehicle file {path}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"{where}: cannot read {path}: {exc}") from None
    except ValueError as exc:
        raise ScenarioError(f"{where}: invalid vehicle file: {exc}") from None


def _build(base: Scenario, values: Mapping[str, Any], locate: Locator) -> Scenario:
    """``base`` with the dotted ``values`` laid over it, each checked against its rule first."""
    top: dict[str, Any] = {}
    wind: dict[str, Any] = {}
    for dotted, value in values.items():
        rule = _rule(dotted)
        assert rule is not None
        problem = rule.problem(value)
        if problem:
            raise ScenarioError(f"{locate(dotted)}: {problem}")
        head, _, tail = dotted.partition(".")
        if head == "wind":
            wind[tail] = tuple(value) if rule.kind == "vector3" else value
        else:
            top[dotted] = value
    if wind:
        top["wind"] = dataclasses.replace(base.wind, **wind)
    return dataclasses.replace(base, **top)


# ----- the command line ------------------------------------------------------------------------------------
def _vector3(text: str) -> list[float]:
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        values = []
    if len(values) != 3:
        raise argparse.ArgumentTypeError(f"expected N,E,D in m/s (three numbers), got {text!r}")
    return values


def add_scenario_arguments(parser: argparse.ArgumentParser) -> None:
    """The scenario options (``--vehicle`` stays the caller's own). Each overrides its file key."""
    g = parser.add_argument_group("scenario (a vehicle unlike its model; options override the file)")
    g.add_argument("--scenario", metavar="FILE", help="scenario YAML (docs/sim.md, Scenarios)")
    g.add_argument(
        "--wind", type=_vector3, metavar="N,E,D", help="steady air velocity, world NED, m/s (--wind=-3,0,0)"
    )
    g.add_argument("--turbulence", type=float, metavar="SIGMA", help="Dryden horizontal intensity, m/s")
    g.add_argument("--gusts", type=float, metavar="AMP", help="1-cosine gust amplitude, m/s")
    g.add_argument(
        "--battery-sag",
        type=float,
        metavar="FRACTION",
        help="fraction of the thrust lost over battery_sag_over_s (default 60 s) of armed time",
    )
    g.add_argument(
        "--motor-tau", type=float, metavar="S", help="motor time constant, s (overrides the vehicle)"
    )
    g.add_argument("--sensor-latency", type=float, metavar="S", help="position/velocity fix latency, s")
    g.add_argument(
        "--hover-thrust-error",
        type=float,
        metavar="FRACTION",
        help="MPC_THR_HOVER served as true × (1 + FRACTION)",
    )


_OPTION_KEYS = {
    "vehicle": "vehicle",
    "wind": "wind.mean_ned_mps",
    "turbulence": "wind.turbulence_mps",
    "gusts": "wind.gusts_mps",
    "battery_sag": "battery_sag",
    "motor_tau": "motor_time_constant_s",
    "sensor_latency": "sensor_latency_s",
    "hover_thrust_error": "hover_thrust_error",
}


def apply_overrides(base: Scenario, overrides: Mapping[str, Any]) -> Scenario:
    """``base`` with command-line values (keyed by dotted scenario key; None = not given) over it."""
    values = {k: v for k, v in overrides.items() if v is not None}
    for dotted in values:
        if _rule(dotted) is None:
            raise ScenarioError(f"{dotted}: not a scenario key")

    def locate(dotted: str) -> str:
        rule = _rule(dotted)
        return rule.option if rule is not None and rule.option else dotted

    if "vehicle" in values and isinstance(values["vehicle"], str):
        check_vehicle_file(values["vehicle"], "--vehicle")
    return _build(base, values, locate)


def scenario_from_args(args: argparse.Namespace) -> Scenario | None:
    """The scenario of ``--scenario`` with the other options over it; None when no option was given
    (the simulator then behaves exactly as without scenarios). ``args.vehicle`` is read if present."""
    given = {key: getattr(args, name, None) for name, key in _OPTION_KEYS.items()}
    if given["vehicle"] is not None:
        given["vehicle"] = str(given["vehicle"])
    path = getattr(args, "scenario", None)
    if path is None and all(v is None for v in given.values()):
        return None
    base = load_scenario(path) if path is not None else Scenario(source="command line")
    return apply_overrides(base, given)
