"""Frame conversions at the MAVLink boundary, checked against scipy's Rotation and physical meaning."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from gcs.flatness import quaternion_wxyz
from gcs.frames import (
    body_to_frd,
    rotation_to_ned_frd,
    vec_from_ned,
    vec_to_ned,
    yaw_rate_to_ned,
    yaw_to_ned,
)


def test_enu_vectors_map_to_ned_and_back() -> None:
    east_north_up = np.array([1.0, 2.0, 3.0])  # 1 m east, 2 m north, 3 m up
    np.testing.assert_array_equal(vec_to_ned(east_north_up, "enu"), [2.0, 1.0, -3.0])
    np.testing.assert_array_equal(vec_from_ned(vec_to_ned(east_north_up, "enu"), "enu"), east_north_up)
    np.testing.assert_array_equal(vec_to_ned(east_north_up, "ned"), east_north_up)


@pytest.mark.parametrize(("yaw_enu_deg", "heading_deg"), [(0, 90), (90, 0), (180, -90), (-90, 180)])
def test_yaw_enu_is_heading_from_north_clockwise(yaw_enu_deg: float, heading_deg: float) -> None:
    # ENU yaw 0 faces east = NED heading 90°; ENU yaw 90° faces north = heading 0.
    got = np.degrees(yaw_to_ned(np.radians(yaw_enu_deg), "enu"))
    assert (got - heading_deg + 180) % 360 - 180 == pytest.approx(0.0, abs=1e-12)
    assert yaw_rate_to_ned(0.3, "enu") == -0.3


def test_attitude_conversion_matches_scipy_and_physics(rng: np.random.Generator) -> None:
    for _ in range(50):
        r_enu_flu = Rotation.random(random_state=int(rng.integers(1 << 30))).as_matrix()
        r_ned_frd = rotation_to_ned_frd(r_enu_flu, "enu")
        assert np.allclose(r_ned_frd @ r_ned_frd.T, np.eye(3), atol=1e-12)
        assert np.linalg.det(r_ned_frd) == pytest.approx(1.0)
        # The body's forward axis is the same physical direction, expressed in each world frame.
        fwd_enu = r_enu_flu[:, 0]
        np.testing.assert_allclose(r_ned_frd[:, 0], vec_to_ned(fwd_enu, "enu"), atol=1e-12)
        # The body's up axis (FLU +z) is FRD -z.
        np.testing.assert_allclose(-r_ned_frd[:, 2], vec_to_ned(r_enu_flu[:, 2], "enu"), atol=1e-12)
        q = quaternion_wxyz(r_ned_frd[None])[0]
        x, y, z, w = Rotation.from_matrix(r_ned_frd).as_quat()
        ref = np.array([w, x, y, z]) * (1 if w >= 0 else -1)
        np.testing.assert_allclose(q, ref, atol=1e-12)


def test_level_hover_facing_east_is_heading_90() -> None:
    q = quaternion_wxyz(rotation_to_ned_frd(np.eye(3), "enu")[None])[0]
    yaw = Rotation.from_quat([q[1], q[2], q[3], q[0]]).as_euler("ZYX", degrees=True)
    np.testing.assert_allclose(yaw, [90.0, 0.0, 0.0], atol=1e-9)
    np.testing.assert_array_equal(body_to_frd([0.1, 0.2, 0.3], "enu"), [0.1, -0.2, -0.3])
