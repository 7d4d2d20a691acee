"""The hover's thrust split into the vertical part (the hover thrust) and the tilt the autopilot holds
against a horizontal force (the disturbance observer's start), against an independent construction."""

from __future__ import annotations

import math
from types import SimpleNamespace

import pytest

from gcs.offboard.preflight import _thrust_components

G = 9.81


def _roll_pitch_q(roll: float, pitch: float) -> list[float]:
    """w, x, y, z of R = Rz(0)·Ry(pitch)·Rx(roll), FRD → NED (ZYX Euler)."""
    cr, sr, cp, sp = math.cos(roll / 2), math.sin(roll / 2), math.cos(pitch / 2), math.sin(pitch / 2)
    return [cr * cp, sr * cp, cr * sp, -sr * sp]


@pytest.mark.parametrize(("roll", "pitch"), [(0.0, 0.0), (0.1, 0.0), (0.0, -0.15), (0.08, 0.12)])
def test_a_still_hover_gives_the_hover_thrust_and_the_force_leaned_against(roll: float, pitch: float) -> None:
    hover = 0.4
    # Body z (down) in NED for R = Ry(pitch)·Rx(roll): (cos r sin p, −sin r, cos r cos p).
    z_b = (math.cos(roll) * math.sin(pitch), -math.sin(roll), math.cos(roll) * math.cos(pitch))
    thrust = hover / z_b[2]  # still: the vertical part of the thrust holds the weight
    msg = SimpleNamespace(q=_roll_pitch_q(roll, pitch), thrust=thrust)
    vertical, z_n, z_e = _thrust_components(msg)
    assert vertical == pytest.approx(hover, rel=1e-9)
    # the force leaned against, per mass: d = −(specific thrust) − g·e_z, horizontal part
    lean_n, lean_e = (G / hover) * z_n, (G / hover) * z_e
    assert lean_n == pytest.approx(G * z_b[0] / z_b[2], abs=1e-9)
    assert lean_e == pytest.approx(G * z_b[1] / z_b[2], abs=1e-9)
    if roll > 0 and pitch == 0:  # right side down: thrust pushes east, so the force it holds points west
        assert lean_e < 0
