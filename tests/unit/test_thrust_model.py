"""The thrust model: newtons to PX4's normalised thrust, from MPC_THR_HOVER or the vehicle file."""

from __future__ import annotations

import numpy as np
import pytest

from gcs.offboard import SetpointGenerator
from gcs.offboard.thrust import ThrustModel, ThrustModelError
from gcs.planning import Trajectory, Waypoints, plan_waypoints
from gcs.vehicle import default_vehicle

VEHICLE = default_vehicle()


def _hover_traj() -> Trajectory:
    wp = Waypoints(times=np.array([0.0, 2.0]), pos=np.array([[0.0, 0.0, 2.0], [0.0, 0.0, 2.0]]),
                   yaw=np.zeros(2), stops=np.zeros(2, dtype=bool))  # fmt: skip
    return plan_waypoints(wp, method="min_snap", yaw_method="min_jerk", frame="enu")


def test_the_vehicle_file_model_is_four_b_omega_max_squared() -> None:
    model = ThrustModel.from_vehicle(VEHICLE)
    b, w_max = VEHICLE.thrust_factor, VEHICLE.rotor_speed_max_radps
    assert model.max_thrust_n == pytest.approx(4 * b * w_max**2, rel=1e-12)
    assert model.hover_norm == pytest.approx(VEHICLE.mass_kg * VEHICLE.gravity_mps2 / (4 * b * w_max**2))


@pytest.mark.parametrize("hover", [0.3, 0.5, 0.72])
def test_hovering_commands_the_autopilots_hover_thrust(hover: float) -> None:
    # At rest the flatness thrust is the weight; through the MPC_THR_HOVER model it must come out as `hover`.
    gen = SetpointGenerator(_hover_traj(), VEHICLE, thrust_model=ThrustModel.from_hover(VEHICLE, hover))
    sp = gen.setpoint(1.0)
    assert sp.thrust_n == pytest.approx(VEHICLE.mass_kg * VEHICLE.gravity_mps2, rel=1e-9)
    assert sp.thrust_norm == pytest.approx(hover, rel=1e-9)


def test_thrust_is_clipped_to_the_normalised_range() -> None:
    model = ThrustModel.from_hover(VEHICLE, 0.5)
    assert model.normalise(-1.0) == 0.0
    assert model.normalise(10 * model.max_thrust_n) == 1.0


@pytest.mark.parametrize("hover", [0.0, 1.0, 1.5, -0.2, float("nan")])
def test_nonsense_hover_thrust_is_refused(hover: float) -> None:
    with pytest.raises(ThrustModelError, match="MPC_THR_HOVER"):
        ThrustModel.from_hover(VEHICLE, hover)
