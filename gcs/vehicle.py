"""Vehicle parameters: the paper's quadrotor model (section 2.1) in SI units, and its YAML file.

A vehicle file is one flat YAML mapping of numbers (``inertia_kgm2`` is a list of three); the bundled
simulator reads the same file without importing gcs, so the format stays that simple. The shipped default
(``gcs/data/vehicles/default.yaml``) is the widely used 0.468 kg model. Files are validated like missions:
every problem is reported together, each with file, line, column and field, as a
:class:`~gcs.errors.MissionError`. See ``docs/flatness.md`` for the format.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np
import yaml

from gcs.errors import Location, MissionError, MissionIssue
from gcs.mission.loader import _Reader, compose_located, read_source
from gcs.planning.polynomial import FloatArray

DEFAULT_RESOURCE = "data/vehicles/default.yaml"
"""Path of the default vehicle file inside the ``gcs`` package."""

# Keys of a vehicle file: (must be > 0 rather than >= 0, required).
_NUMBER_KEYS: dict[str, tuple[bool, bool]] = {
    "mass_kg": (True, True),
    "arm_length_m": (True, True),
    "thrust_factor": (True, True),
    "drag_factor": (True, True),
    "rotor_inertia_kgm2": (False, True),
    "rotor_speed_min_radps": (False, True),
    "rotor_speed_max_radps": (True, True),
    "motor_time_constant_s": (False, True),
    "linear_drag_coeff": (False, True),
    "gravity_mps2": (True, False),
}
_KEYS = ("name", "mass_kg", "inertia_kgm2", *(k for k in _NUMBER_KEYS if k != "mass_kg"))
_REQUIRED = (*(k for k, (_, req) in _NUMBER_KEYS.items() if req), "inertia_kgm2")
STANDARD_GRAVITY_MPS2 = 9.81


@dataclass(frozen=True)
class Vehicle:
    """A plus-configuration quadrotor (paper eqs. 1-9, 16), SI units.

    mass_kg : m.
    inertia_kgm2 : (Ix, Iy, Iz), kg·m², principal moments about body x (forward), y, z; the body axes
        are principal axes.
    arm_length_m : l, rotor axis to centre of mass.
    thrust_factor : b, N·s²/rad²; a rotor at Ω rad/s pushes b·Ω² N along the thrust axis.
    drag_factor : d, N·m·s²/rad²; its reaction torque about the thrust axis is d·Ω² N·m.
    rotor_inertia_kgm2 : I_r, one rotor about its spin axis (gyroscopic term of eq. 9); 0 ignores it.
    rotor_speed_min_radps, rotor_speed_max_radps : Ω_min < Ω_max, rad/s; the motors' achievable speeds.
    motor_time_constant_s : first-order lag from commanded to actual rotor speed (0 = ideal motors).
    linear_drag_coeff : N·s/m, isotropic linear air drag: force −k·v in the world frame (air at rest);
        one scalar so the model is the same in ENU and NED.
    gravity_mps2 : g.
    name : what the vehicle is called in messages.

    Construction checks the values (finite, positive where needed, Ω_min < Ω_max, able to hover) and
    raises ``ValueError``; :func:`load_vehicle` reports the same problems located in the file.
    """

    mass_kg: float
    inertia_kgm2: tuple[float, float, float]
    arm_length_m: float
    thrust_factor: float
    drag_factor: float
    rotor_inertia_kgm2: float
    rotor_speed_min_radps: float
    rotor_speed_max_radps: float
    motor_time_constant_s: float
    linear_drag_coeff: float
    gravity_mps2: float = STANDARD_GRAVITY_MPS2
    name: str = "vehicle"

    def __post_init__(self) -> None:
        inertia = tuple(float(v) for v in self.inertia_kgm2)
        if len(inertia) != 3:
            raise ValueError(f"inertia_kgm2 needs 3 principal moments (Ix, Iy, Iz), got {len(inertia)}")
        object.__setattr__(self, "inertia_kgm2", inertia)
        for key in _NUMBER_KEYS:
            object.__setattr__(self, key, float(getattr(self, key)))
        problems = _value_problems(self) or _cross_problems(self)
        if problems:
            raise ValueError("; ".join(f"{field}: {message}" for field, message in problems))

    # -- derived ---------------------------------------------------------------------------------
    @property
    def weight_n(self) -> float:
        """m·g, N."""
        return self.mass_kg * self.gravity_mps2

    @property
    def hover_thrust_n(self) -> float:
        """Collective thrust that holds the vehicle still, N (= weight)."""
        return self.weight_n

    @property
    def max_thrust_n(self) -> float:
        """4·b·Ω_max², N."""
        return 4.0 * self.thrust_factor * self.rotor_speed_max_radps**2

    @property
    def min_thrust_n(self) -> float:
        """4·b·Ω_min², N: the least collective thrust the motors can make."""
        return 4.0 * self.thrust_factor * self.rotor_speed_min_radps**2

    @property
    def hover_rotor_speed_radps(self) -> float:
        """sqrt(m·g / 4b), rad/s: every rotor's speed in hover."""
        return math.sqrt(self.weight_n / (4.0 * self.thrust_factor))

    @property
    def thrust_to_weight(self) -> float:
        """max_thrust_n / weight_n."""
        return self.max_thrust_n / self.weight_n

    @property
    def inertia_matrix(self) -> FloatArray:
        """(3, 3) kg·m², diag(Ix, Iy, Iz) in the body frame."""
        return np.diag(np.asarray(self.inertia_kgm2, dtype=float))


def _value_problems(v: Vehicle) -> list[tuple[str, str]]:
    out: list[tuple[str, str]] = []
    values = [(k, getattr(v, k), _NUMBER_KEYS[k][0]) for k in _NUMBER_KEYS]
    values += [(f"inertia_kgm2[{i}]", x, True) for i, x in enumerate(v.inertia_kgm2)]
    for key, value, positive in values:
        if not math.isfinite(value):
            out.append((key, f"expected a finite number, got {value}"))
        elif value < 0 or (positive and value == 0):
            out.append((key, f"expected a value {'> 0' if positive else '>= 0'}, got {value:g}"))
    return out


@dataclass(frozen=True)
class _Hover:
    """The values the cross-field checks need, before a :class:`Vehicle` can exist."""

    mass_kg: float
    inertia_kgm2: tuple[float, float, float]
    thrust_factor: float
    rotor_speed_min_radps: float
    rotor_speed_max_radps: float
    gravity_mps2: float


def _cross_problems(v: Vehicle | _Hover) -> list[tuple[str, str]]:
    """Problems between fields, each named by the field a user would change."""
    out: list[tuple[str, str]] = []
    ix, iy, iz = v.inertia_kgm2
    for a, b, c, rule in (
        (ix, iy, iz, "Ix + Iy >= Iz"),
        (iy, iz, ix, "Iy + Iz >= Ix"),
        (iz, ix, iy, "Iz + Ix >= Iy"),
    ):
        if a + b < c:
            out.append(
                (
                    "inertia_kgm2",
                    f"principal moments of a rigid body satisfy {rule}; got {a:g} + {b:g} < {c:g}",
                )
            )
    lo, hi = v.rotor_speed_min_radps, v.rotor_speed_max_radps
    if lo >= hi:
        out.append(
            ("rotor_speed_min_radps", f"expected a value < rotor_speed_max_radps ({hi:g}), got {lo:g}")
        )
        return out
    weight = v.mass_kg * v.gravity_mps2
    max_thrust = 4.0 * v.thrust_factor * hi**2
    min_thrust = 4.0 * v.thrust_factor * lo**2
    hover = math.sqrt(weight / (4.0 * v.thrust_factor))
    if max_thrust <= weight:
        out.append(
            (
                "rotor_speed_max_radps",
                f"the vehicle cannot hover: maximum thrust 4·b·Ω_max² = {max_thrust:.4g} N does not "
                f"exceed its weight m·g = {weight:.4g} N; hovering needs every rotor at "
                f"sqrt(m·g/4b) = {hover:.4g} rad/s (check mass_kg, thrust_factor, rotor_speed_max_radps)",
            )
        )
    elif min_thrust >= weight:
        out.append(
            (
                "rotor_speed_min_radps",
                f"the vehicle cannot hover: minimum thrust 4·b·Ω_min² = {min_thrust:.4g} N is at least "
                f"its weight m·g = {weight:.4g} N; hovering needs every rotor at "
                f"sqrt(m·g/4b) = {hover:.4g} rad/s",
            )
        )
    return out


# -- the file ----------------------------------------------------------------------------------------
def load_vehicle(path: str | Path) -> Vehicle:
    """Read and validate the vehicle file at ``path``.

    Raises :class:`~gcs.errors.MissionError` listing every problem found, each located.
    """
    return parse_vehicle(read_source(path), source=str(path))


def default_vehicle() -> Vehicle:
    """The packaged default vehicle (``gcs/data/vehicles/default.yaml``): the 0.468 kg model."""
    text = resources.files("gcs").joinpath(DEFAULT_RESOURCE).read_text(encoding="utf-8")
    return parse_vehicle(text, source=f"gcs/{DEFAULT_RESOURCE}")


def parse_vehicle(text: str, *, source: str = "<string>") -> Vehicle:
    """Validate vehicle YAML ``text``; ``source`` names it in messages."""
    root = compose_located(text, source)
    reader = _Reader(source)
    vehicle = _read(reader, root, source)
    if reader.issues or vehicle is None:
        raise MissionError(reader.issues or [_issue(source, 1, 1, "", "empty vehicle file")])
    return vehicle


def _issue(file: str, line: int, column: int, field: str, message: str) -> MissionIssue:
    return MissionIssue(Location(file, line, column, field), message)


def _read(reader: _Reader, root: yaml.Node | None, source: str) -> Vehicle | None:
    if root is None:
        reader.fail(None, "", f"the file is empty; expected a mapping with keys {', '.join(_REQUIRED)}")
        return None
    fields = reader.mapping(root, "", _KEYS, required=_REQUIRED)
    if fields is None:
        return None
    values: dict[str, float] = {}
    ok = True
    for key, (positive, _) in _NUMBER_KEYS.items():
        node = fields.get(key)
        if node is None:
            continue
        value = reader.number(node, key, lo=0.0, lo_open=positive)
        if value is None:
            ok = False
        else:
            values[key] = value
    inertia = _inertia(reader, fields["inertia_kgm2"]) if "inertia_kgm2" in fields else None
    name = reader.string(fields["name"], "name") if "name" in fields else _default_name(source)
    if not ok or inertia is None or name is None or reader.issues:
        return None
    gravity = values.get("gravity_mps2", STANDARD_GRAVITY_MPS2)
    problems = _cross_problems(
        _Hover(
            mass_kg=values["mass_kg"],
            inertia_kgm2=inertia,
            thrust_factor=values["thrust_factor"],
            rotor_speed_min_radps=values["rotor_speed_min_radps"],
            rotor_speed_max_radps=values["rotor_speed_max_radps"],
            gravity_mps2=gravity,
        )
    )
    for field, message in problems:
        reader.fail(fields.get(field, root), field, message)
    if problems:
        return None
    return Vehicle(
        mass_kg=values["mass_kg"],
        inertia_kgm2=inertia,
        arm_length_m=values["arm_length_m"],
        thrust_factor=values["thrust_factor"],
        drag_factor=values["drag_factor"],
        rotor_inertia_kgm2=values["rotor_inertia_kgm2"],
        rotor_speed_min_radps=values["rotor_speed_min_radps"],
        rotor_speed_max_radps=values["rotor_speed_max_radps"],
        motor_time_constant_s=values["motor_time_constant_s"],
        linear_drag_coeff=values["linear_drag_coeff"],
        gravity_mps2=gravity,
        name=name,
    )


def _inertia(reader: _Reader, node: yaml.Node) -> tuple[float, float, float] | None:
    expected = "a list of 3 principal moments [Ix, Iy, Iz] in kg·m²"
    if not isinstance(node, yaml.SequenceNode):
        reader.fail(node, "inertia_kgm2", f"expected {expected}")
        return None
    if len(node.value) != 3:
        reader.fail(node, "inertia_kgm2", f"expected {expected}, got {len(node.value)} values")
        return None
    out = [
        reader.number(item, f"inertia_kgm2[{i}]", lo=0.0, lo_open=True) for i, item in enumerate(node.value)
    ]
    if any(v is None for v in out):
        return None
    ix, iy, iz = (float(v) for v in out if v is not None)
    return ix, iy, iz


def _default_name(source: str) -> str:
    if source and not source.startswith("<"):
        return Path(source).stem
    return "vehicle"
