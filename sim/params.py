"""Vehicle parameters (the gcs vehicle file format, read with plain ``yaml.safe_load``) and controller gains.

The vehicle file is one flat mapping in SI units, the same format gcs reads (``docs/flatness.md``); the
bundled default ``sim/data/default.yaml`` is a byte-identical copy of ``gcs/data/vehicles/default.yaml``
(a test checks it). ``sim`` may not import ``gcs``, so the checks are re-implemented here and raise
``ValueError`` naming the key.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import yaml

DEFAULT_VEHICLE_FILE = Path(__file__).resolve().parent / "data" / "default.yaml"
STANDARD_GRAVITY_MPS2 = 9.81

# key -> (must be strictly positive, required)
_NUMBERS: dict[str, tuple[bool, bool]] = {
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
_KEYS = ("name", "inertia_kgm2", *_NUMBERS)


@dataclass(frozen=True)
class VehicleParams:
    """A plus-configuration quadrotor (paper eqs. 1-9, 16), SI units; fields are the vehicle file's keys.

    Rotors: 1 front, 2 right, 3 rear, 4 left; 1 and 3 counter-clockwise seen from above (eq. 7).
    Construction validates (finite; mass, inertia, arm, b, d, Ω_max > 0; I_r, Ω_min, τ_m, k >= 0;
    triangle inequalities on the inertia; Ω_min < Ω_max; 4·b·Ω_min² < m·g < 4·b·Ω_max²) and raises
    ``ValueError`` naming the key.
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
        try:
            inertia = tuple(float(v) for v in self.inertia_kgm2)
        except (TypeError, ValueError):
            raise ValueError(
                f"inertia_kgm2: expected a list of three numbers, got {self.inertia_kgm2!r}"
            ) from None
        if len(inertia) != 3:
            raise ValueError(
                f"inertia_kgm2: expected three principal moments [Ix, Iy, Iz], got {len(inertia)}"
            )
        for i, v in enumerate(inertia):
            if not math.isfinite(v) or v <= 0.0:
                raise ValueError(f"inertia_kgm2[{i}]: must be a finite number > 0, got {v}")
        ix, iy, iz = inertia
        if ix + iy < iz or iy + iz < ix or iz + ix < iy:
            raise ValueError(
                f"inertia_kgm2: violates the triangle inequalities (Ix + Iy >= Iz, ...): {inertia}"
            )
        object.__setattr__(self, "inertia_kgm2", inertia)
        for key, (positive, _) in _NUMBERS.items():
            raw = getattr(self, key)
            if isinstance(raw, bool) or not isinstance(raw, int | float):
                raise ValueError(f"{key}: expected a number, got {raw!r}")
            v = float(raw)
            if not math.isfinite(v):
                raise ValueError(f"{key}: must be finite, got {v}")
            if positive and v <= 0.0:
                raise ValueError(f"{key}: must be > 0, got {v}")
            if not positive and v < 0.0:
                raise ValueError(f"{key}: must be >= 0, got {v}")
            object.__setattr__(self, key, v)
        if not isinstance(self.name, str):
            raise ValueError(f"name: expected a string, got {self.name!r}")
        if self.rotor_speed_min_radps >= self.rotor_speed_max_radps:
            raise ValueError(
                f"rotor_speed_min_radps: must be < rotor_speed_max_radps ({self.rotor_speed_max_radps}), "
                f"got {self.rotor_speed_min_radps}"
            )
        if self.max_thrust_n <= self.weight_n:
            raise ValueError(
                f"rotor_speed_max_radps: maximum thrust 4·b·Ω_max² = {self.max_thrust_n:.4g} N does not "
                f"exceed the weight {self.weight_n:.4g} N"
            )
        if self.min_thrust_n >= self.weight_n:
            raise ValueError(
                f"rotor_speed_min_radps: idle thrust 4·b·Ω_min² = {self.min_thrust_n:.4g} N is not below "
                f"the weight {self.weight_n:.4g} N"
            )

    @property
    def weight_n(self) -> float:
        """m·g, N."""
        return self.mass_kg * self.gravity_mps2

    @property
    def max_thrust_n(self) -> float:
        """4·b·Ω_max², N (what ``thrust_norm = 1`` means)."""
        return 4.0 * self.thrust_factor * self.rotor_speed_max_radps**2

    @property
    def min_thrust_n(self) -> float:
        """4·b·Ω_min², N."""
        return 4.0 * self.thrust_factor * self.rotor_speed_min_radps**2

    @property
    def hover_rotor_speed_radps(self) -> float:
        """sqrt(m·g / 4b), rad/s."""
        return math.sqrt(self.weight_n / (4.0 * self.thrust_factor))

    @property
    def hover_thrust_norm(self) -> float:
        """m·g / max_thrust_n: the normalised thrust that hovers."""
        return self.weight_n / self.max_thrust_n


def params_from_mapping(data: Any, *, source: str = "<mapping>") -> VehicleParams:
    """Build :class:`VehicleParams` from a parsed vehicle file; ``ValueError`` names the offending key."""
    if not isinstance(data, dict):
        raise ValueError(
            f"{source}: a vehicle file is one mapping of keys to values, got {type(data).__name__}"
        )
    unknown = sorted(str(k) for k in data if k not in _KEYS)
    if unknown:
        raise ValueError(f"{source}: unknown key(s) {', '.join(unknown)}; expected {', '.join(_KEYS)}")
    missing = [k for k in ("inertia_kgm2", *(k for k, (_, req) in _NUMBERS.items() if req)) if k not in data]
    if missing:
        raise ValueError(f"{source}: missing key(s) {', '.join(missing)}")
    kwargs = dict(data)
    if "name" not in kwargs:
        kwargs["name"] = Path(source).stem if source != "<mapping>" else "vehicle"
    for key, value in kwargs.items():
        if isinstance(value, str) and key != "name":
            raise ValueError(
                f"{source}: {key}: expected a number, got the string {value!r} "
                "(YAML 1.1 reads '3e-6' as a string: write 3.0e-6)"
            )
    try:
        return VehicleParams(**kwargs)
    except ValueError as exc:
        raise ValueError(f"{source}: {exc}") from None


def parse_params(text: str, *, source: str = "<string>") -> VehicleParams:
    """Parse a vehicle file's text."""
    return params_from_mapping(yaml.safe_load(text), source=source)


def load_params(path: str | Path) -> VehicleParams:
    """Read a vehicle file (``docs/flatness.md`` format)."""
    p = Path(path)
    return parse_params(p.read_text(encoding="utf-8"), source=str(p))


def default_params() -> VehicleParams:
    """The bundled default vehicle (``sim/data/default.yaml``: 0.468 kg, Luukkonen 2011)."""
    return load_params(DEFAULT_VEHICLE_FILE)


@dataclass(frozen=True)
class ControllerGains:
    """Gains of the paper's controller (eqs. 10-15), with the defaults used by every test and benchmark.

    Position loop (eqs. 10, 13, 14, per axis, NED): a = a_ff + kp·(p_d − p) + kd·(v_d − v) + ki·∫(p_d − p),
    horizontal and vertical gains separate. The defaults ``kp = 8 s⁻², kd = 5 s⁻¹, ki = 4 s⁻³`` place the
    closed-loop poles of s³ + kd·s² + kp·s + ki at −1, −2, −2 rad/s (no slow integrator tail; the
    derivative acts on v_d − v, with v_d = 0 for a position-only target, so there is no zero).
    ``kv_*`` is the velocity-only gain (target with velocity but no position). The integrator is clamped
    so |ki·∫e| <= ``i_limit_mps2`` and integrates only while |e| < ``i_band_m``, the velocity error is
    below ``i_vel_band_mps`` (near steady state) and the mixer is not saturated (anti-windup: a 1 m
    step does not wind it up, a steady wind is still taken out).

    Attitude loop (eq. 15, generalised): α = kp_att·e_R + kd_att·(ω_d − ω), τ = I·α + ω × (I·ω + h_r),
    e_R the rotation-vector-like error 2·sign(w)·vec(q⁻¹ ⊗ q_d). ``kp_att = 225, kd_att = 30``: natural
    frequency 15 rad/s, ζ = 1 (below the 50 rad/s motor pole). Yaw is slower: 36 and 12.

    ``max_tilt_rad`` limits the desired tilt of the position loop; ``max_accel_mps2`` clips the feedback
    part (not the feed-forward) of the commanded acceleration per axis.
    """

    kp_xy: float = 8.0
    kd_xy: float = 5.0
    ki_xy: float = 4.0
    kp_z: float = 8.0
    kd_z: float = 5.0
    ki_z: float = 4.0
    kv_xy: float = 3.0
    kv_z: float = 4.0
    i_limit_mps2: float = 3.0
    i_band_m: float = 1.0
    i_vel_band_mps: float = 0.1
    max_accel_mps2: float = 12.0
    max_tilt_rad: float = 1.2
    kp_att_rp: float = 225.0
    kd_att_rp: float = 30.0
    kp_att_yaw: float = 36.0
    kd_att_yaw: float = 12.0

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or v < 0.0:
                raise ValueError(f"{f.name}: must be a finite number >= 0, got {v!r}")
            object.__setattr__(self, f.name, float(v))
        if not 0.0 < self.max_tilt_rad < math.pi / 2:
            raise ValueError(f"max_tilt_rad: must be in (0, π/2), got {self.max_tilt_rad}")
