"""The thrust model: newtons of collective thrust to PX4's normalised thrust (SET_ATTITUDE_TARGET.thrust).

PX4 maps a normalised thrust linearly to the motors (``THR_MDL_FAC`` = 0) and tells us, in ``MPC_THR_HOVER``,
the normalised thrust that holds the vehicle: with the mass ``m`` from the vehicle file, full thrust is
``m·g / MPC_THR_HOVER``. That is what a hover test measures on real hardware, and it is better than the
vehicle file's rotor constants, which describe the propellers but not the battery, the ESCs or the payload.
Without the parameter, the vehicle file's 4·b·Ω_max² is used.
"""

from __future__ import annotations

from dataclasses import dataclass

from gcs.errors import GcsError
from gcs.vehicle import Vehicle


class ThrustModelError(GcsError):
    """A parameter makes no physical sense for a thrust model."""


@dataclass(frozen=True)
class ThrustModel:
    max_thrust_n: float  # collective thrust at normalised 1.0
    hover_norm: float  # normalised thrust that holds the vehicle's weight
    source: str  # where the numbers came from (for the log)

    @classmethod
    def from_vehicle(cls, vehicle: Vehicle) -> ThrustModel:
        return cls(vehicle.max_thrust_n, vehicle.weight_n / vehicle.max_thrust_n, "vehicle file")

    @classmethod
    def from_hover(cls, vehicle: Vehicle, hover_norm: float) -> ThrustModel:
        """Full thrust from the vehicle's weight and the autopilot's hover thrust (``MPC_THR_HOVER``)."""
        if not 0.05 <= hover_norm < 1.0:
            raise ThrustModelError(
                f"MPC_THR_HOVER = {hover_norm:g}: expected a hover thrust between 0.05 and 1 (normalised)"
            )
        return cls(vehicle.weight_n / hover_norm, hover_norm, f"MPC_THR_HOVER = {hover_norm:.4g}")

    def normalise(self, thrust_n: float) -> float:
        """Newtons to 0..1, clipped."""
        return min(max(thrust_n / self.max_thrust_n, 0.0), 1.0)
