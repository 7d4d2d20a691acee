"""The disturbance observer against an independent point-mass simulation: a vehicle whose thrust, drag and
wind differ from the model, integrated here with its own (fine-step) integrator, fed to the filter as the
noisy, sampled position/velocity reports a vehicle sends."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pytest

from gcs.offboard.disturbance import DisturbanceConfig, DisturbanceFilter

G = 9.81
History = tuple[float, np.ndarray, np.ndarray, np.ndarray]
Reference = Callable[[float], tuple[np.ndarray, np.ndarray, np.ndarray]]  # p, v, a (NED) at t


@dataclass
class Truth:
    """v̇ = s·u + g·e_z − c·(v − w)/1 … with wind w: the drag acts on the airspeed; d = c·w."""

    thrust_scale: float = 1.0
    drag_per_mass: float = 0.0
    wind_ned_mps: tuple[float, float, float] = (0.0, 0.0, 0.0)
    extra_ned_mps2: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def accel(self, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        a = self.thrust_scale * u - self.drag_per_mass * (v - np.asarray(self.wind_ned_mps))
        return a + np.array([0.0, 0.0, G]) + np.asarray(self.extra_ned_mps2)


def hover(t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return np.array([0.0, 0.0, -3.0]), np.zeros(3), np.zeros(3)


def fly(
    truth: Truth,
    duration_s: float,
    *,
    seed: int = 0,
    drag_prior_per_s: float = 0.0,
    hover_lean: np.ndarray | None = None,
    reference: Reference = hover,
    config: DisturbanceConfig | None = None,
    saturate: bool = False,
) -> tuple[DisturbanceFilter, list[History]]:
    """A 1 kHz truth; commands at 100 Hz built as gcs builds them (the reference acceleration, a PD on the
    filter's estimate, the filter's correction taken out); reports at 50 Hz with 2 cm / 5 cm/s noise.
    Returns the filter and (t, true acceleration, the filter's model acceleration, its state) at each
    report."""
    rng = np.random.default_rng(seed)
    f = DisturbanceFilter(config, drag_prior_per_s=drag_prior_per_s)
    p, v = reference(0.0)[0].copy(), reference(0.0)[1].copy()
    f.update(0.0, p, v)
    f.engage(0.0, hover_lean)
    dt, t, k = 0.001, 0.0, 0
    u = np.array([0.0, 0.0, -G])
    gravity = np.array([0.0, 0.0, G])
    history = []
    while t < duration_s - 1e-9:
        if k % 10 == 0:
            c = f.correction()
            assert c is not None
            p_est, v_est = f.predict_to(t)
            p_ref, v_ref, a_ref = reference(t)
            a = a_ref + 4.0 * (p_ref - p_est) + 3.0 * (v_ref - v_est)
            u = (a - gravity - c.disturbance_ned_mps2 + c.drag_per_mass_per_s * v_ref) / c.thrust_scale
            f.command(t, u, v_ref, saturated=saturate)
        v_mid = v + 0.5 * dt * truth.accel(u, v)  # midpoint step of the truth
        p = p + dt * v_mid
        v = v + dt * truth.accel(u, v_mid)
        t = round(t + dt, 9)
        k += 1
        if k % 20 == 0:
            f.update(t, p + rng.normal(0, 0.02, 3), v + rng.normal(0, 0.05, 3))
            x = f.kf.x
            model = x[9] * u + x[6:9] - x[10] * reference(t)[1] + gravity
            history.append((t, truth.accel(u, v), model, x.copy()))
    return f, history


def circle(t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A 3 m circle at 0.7 rad/s (2.1 m/s), 3 m up."""
    w, r = 0.7, 3.0
    c, s = math.cos(w * t), math.sin(w * t)
    return (np.array([r * c - r, r * s, -3.0]), np.array([-r * w * s, r * w * c, 0.0]),
            np.array([-r * w * w * c, -r * w * w * s, 0.0]))  # fmt: skip


def _accel_error_rms(history: list[History], after_s: float) -> float:
    e = [np.linalg.norm(a - m) for t, a, m, _ in history if t >= after_s]
    return float(np.sqrt(np.mean(np.square(e))))


def _mean_state(history: list[History], after_s: float) -> np.ndarray:
    """The filter's state averaged over the reports from ``after_s`` on (its estimates jitter by a few
    tenths of a m/s² at a disturbance psd of 10: gusts are followed at that price)."""
    return np.mean([x for t, _, _, x in history if t >= after_s], axis=0)


def test_a_wrong_hover_thrust_is_found_as_the_thrust_scale_within_seconds() -> None:
    # 15 % less thrust than the model says (a mis-set MPC_THR_HOVER), hovering.
    true_scale = 1 / 1.15
    early, _ = fly(Truth(thrust_scale=true_scale), 1.0)  # the same seed: the first second of the flight below
    _, hist = fly(Truth(thrust_scale=true_scale), 6.0)
    # Where the vertical error went: into the scale, not a lasting d_z. In closed loop with noisy reports the
    # split carries a small bias (measured: ŝ 0.91 for 0.87 with d̂_z 0.24 m/s², the same 1.2 % of thrust
    # either way); what is flown, their sum, is what _accel_error_rms checks.
    assert early.thrust_scale == pytest.approx(true_scale, rel=0.06)  # from 1 ± 0.15 to within 6 % in 1 s
    mean = _mean_state(hist, 3.0)
    assert mean[9] == pytest.approx(true_scale, rel=0.06)
    assert abs(mean[8]) < 0.3
    assert _accel_error_rms(hist, 1.0) < 0.35


def test_steady_wind_is_found_as_the_disturbance() -> None:
    truth = Truth(drag_per_mass=0.5, wind_ned_mps=(0.0, 3.0, 0.0))  # 1.5 m/s² eastwards
    _, hist = fly(truth, 8.0, drag_prior_per_s=0.5)
    d = _mean_state(hist, 3.0)[6:9]
    assert d[1] == pytest.approx(1.5, abs=0.1)
    assert abs(d[0]) < 0.1
    assert _accel_error_rms(hist, 3.0) < 0.35


def test_the_hover_lean_starts_the_disturbance_where_the_autopilot_left_it() -> None:
    truth = Truth(drag_per_mass=0.5, wind_ned_mps=(0.0, 3.0, 0.0))
    _, cold = fly(truth, 1.0, drag_prior_per_s=0.5)
    _, warm = fly(truth, 1.0, drag_prior_per_s=0.5, hover_lean=np.array([0.0, 1.5, 0.0]))
    # The first half second: started from the lean, the model is right at once; from zero it is not.
    assert _accel_error_rms(warm, 0.0) < 0.5 * _accel_error_rms(cold, 0.0)


def test_drag_is_found_when_the_velocity_changes() -> None:
    _, hist = fly(Truth(drag_per_mass=0.8), 30.0, reference=circle)  # no file drag: the prior is 0
    mean = _mean_state(hist, 10.0)
    assert mean[10] == pytest.approx(0.8, abs=0.1)
    assert np.linalg.norm(mean[6:8]) < 0.15  # what the drag does is not left in d
    assert _accel_error_rms(hist, 10.0) < 0.35


def test_predict_to_carries_the_commands_forward() -> None:
    def accelerating(t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return np.array([0.5 * t * t, 0.0, -3.0]), np.array([t, 0.0, 0.0]), np.array([1.0, 0.0, 0.0])

    f, _ = fly(Truth(thrust_scale=0.9, drag_per_mass=0.3), 5.0, reference=accelerating)
    t0 = f.t or 0.0
    p0, v0 = f.predict_to(t0)
    p1, v1 = f.predict_to(t0 + 0.1)
    # with the last command the vehicle keeps accelerating at about the asked 1 m/s² north
    assert (v1[0] - v0[0]) / 0.1 == pytest.approx(1.0, abs=0.3)
    assert p1[0] - p0[0] == pytest.approx(v0[0] * 0.1 + 0.5 * 0.01, abs=0.01)


def test_saturated_commands_do_not_move_the_estimates() -> None:
    truth = Truth(thrust_scale=0.8, drag_per_mass=0.3, wind_ned_mps=(2.0, 0.0, 0.0))
    f, _ = fly(truth, 3.0, saturate=True)
    assert f.thrust_scale == 1.0
    assert np.allclose(f.disturbance_ned_mps2, 0.0)
    assert f.drag_per_mass_per_s == 0.0


def test_released_it_is_the_free_model_and_commands_are_ignored() -> None:
    truth = Truth(thrust_scale=0.9)
    f, _ = fly(truth, 3.0)
    scale = f.thrust_scale
    f.release(3.0)
    assert f.correction() is None
    f.command(3.01, np.array([0.0, 0.0, -20.0]), np.zeros(3))  # ignored: not engaged
    _, v = f.predict_to(3.2)
    p0, v0 = f.predict_to(3.0)
    assert np.allclose(v, v0, atol=1e-9)  # free model, d reset to 0: constant velocity
    f.update(3.02, p0, v0)
    assert f.thrust_scale == scale  # not observed while the autopilot flies


def test_a_later_command_replaces_those_it_overtakes() -> None:
    f = DisturbanceFilter()
    f.update(0.0, np.zeros(3), np.zeros(3))
    f.engage(0.0)
    f.command(0.10, np.array([0.0, 0.0, -G]), np.zeros(3))
    f.command(0.20, np.array([1.0, 0.0, -G]), np.zeros(3))
    # a shorter lead: applies from 0.15, and the one from 0.20 is gone
    f.command(0.15, np.array([2.0, 0.0, -G]), np.zeros(3))
    segs = f._segments(0.0, 0.3)
    assert [(round(a, 3), round(b, 3)) for a, b, _, _ in segs] == [(0.0, 0.1), (0.1, 0.15), (0.15, 0.3)]
    assert segs[0][2] is None
    assert segs[-1][2] == (2.0, 0.0, -G, 0.0, 0.0, 0.0)


def test_without_disturbance_the_estimates_stay_put() -> None:
    # The model exactly right: the observer must not invent anything (a good flight must not get worse).
    _, hist = fly(Truth(drag_per_mass=0.53), 20.0, drag_prior_per_s=0.53, reference=circle)
    mean = _mean_state(hist, 2.0)
    assert np.linalg.norm(mean[6:8]) < 0.05
    assert mean[9] == pytest.approx(1.0, rel=0.06)  # the split of the vertical as above
    assert abs(mean[8]) < 0.3
    assert mean[10] == pytest.approx(0.53, abs=0.05)
    assert _accel_error_rms(hist, 2.0) < 0.35
