"""Trajectory object: evaluation and an exact JSON round trip."""

from __future__ import annotations

import json

import numpy as np
import pytest

from gcs.mission import load_mission
from gcs.planning import Trajectory, plan_mission


@pytest.fixture
def traj(repo) -> Trajectory:
    return plan_mission(load_mission(repo / "missions" / "square.yaml"))


def test_json_round_trip_is_bit_exact(traj: Trajectory) -> None:
    back = Trajectory.from_json(traj.to_json())
    for a, b in zip(traj.axes(), back.axes(), strict=True):
        np.testing.assert_array_equal(a.coeffs, b.coeffs)
        np.testing.assert_array_equal(a.breaks, b.breaks)
    np.testing.assert_array_equal(traj.waypoint_times, back.waypoint_times)
    t = np.linspace(0, traj.duration, 777)
    for k in range(5):
        np.testing.assert_array_equal(traj.eval(t, k), back.eval(t, k))
    assert (back.frame, back.method, back.yaw_method) == (traj.frame, traj.method, traj.yaw_method)


def test_json_names_its_basis_frame_and_units(traj: Trajectory) -> None:
    data = json.loads(traj.to_json())
    assert data["format"] == "gcs.trajectory/1"
    assert "normalised local time" in data["basis"]
    assert data["frame"] == "enu"
    assert data["units"]["yaw"] == "rad"
    assert data["durations_s"] == pytest.approx([3.0, 3.0, 3.0, 3.0])


def test_from_dict_rejects_other_formats(traj: Trajectory) -> None:
    data = traj.to_dict()
    data["format"] = "something-else"
    with pytest.raises(ValueError, match="not a gcs trajectory"):
        Trajectory.from_dict(data)


def test_eval_stacks_position_and_yaw(traj: Trajectory) -> None:
    t = np.array([0.0, 1.5, 3.0])
    full = traj.eval(t, 1)
    np.testing.assert_array_equal(full[:, :3], traj.position(t, 1))
    np.testing.assert_array_equal(full[:, 3], traj.yaw_at(t, 1))
    assert traj.segment_count == 4
    assert traj.duration == 12.0
