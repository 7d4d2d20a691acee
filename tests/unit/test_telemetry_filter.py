"""The ground station's telemetry filter: noise reduction, latency compensation, consistency."""

from __future__ import annotations

import numpy as np
import pytest

from gcs.offboard.estimator import TelemetryFilter


def _circle(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    w, r = 0.8, 3.0
    pos = np.stack([r * np.cos(w * t), r * np.sin(w * t), -2.0 + 0.2 * np.sin(2 * w * t)], axis=-1)
    vel = np.stack([-r * w * np.sin(w * t), r * w * np.cos(w * t), 0.4 * w * np.cos(2 * w * t)], axis=-1)
    return pos, vel


def test_filter_reduces_noise_and_its_covariance_is_honest(rng: np.random.Generator) -> None:
    t = np.arange(0.0, 20.0, 1 / 30)  # 30 Hz telemetry
    pos, vel = _circle(t)
    sig_p, sig_v = 0.05, 0.1
    f = TelemetryFilter(pos_sigma_m=sig_p, vel_sigma_mps=sig_v)
    errors, stds = [], []
    for k in range(t.size):
        f.update(t[k], pos[k] + rng.normal(0, sig_p, 3), vel[k] + rng.normal(0, sig_v, 3))
        if k > 60:
            est, _ = f.predict_to(t[k])
            errors.append(est - pos[k])
            stds.append(f.position_std_m)
    err = np.array(errors)
    rms = np.sqrt(np.mean(err**2))
    assert rms < 0.6 * sig_p  # better than the raw measurements
    # Normalised errors: the filter's stated uncertainty is of the right size (chi² per axis ≈ 1).
    nees = np.mean((err / np.array(stds)) ** 2)
    assert 0.3 < nees < 3.0


def test_prediction_removes_the_latency_of_late_telemetry() -> None:
    t = np.arange(0.0, 10.0, 1 / 50)
    pos, vel = _circle(t)
    f = TelemetryFilter(pos_sigma_m=0.001, vel_sigma_mps=0.001)
    latency = 0.08  # the measurement describes the vehicle 80 ms ago
    lag_err, pred_err = [], []
    for k in range(t.size - 4):
        f.update(t[k], pos[k], vel[k])
        if k > 50:
            now = t[k] + latency
            true_now, _ = _circle(np.array([now]))
            est, _ = f.predict_to(now)
            lag_err.append(np.linalg.norm(pos[k] - true_now[0]))
            pred_err.append(np.linalg.norm(est - true_now[0]))
    assert np.mean(pred_err) < 0.05 * np.mean(lag_err)


def test_out_of_order_measurements_are_ignored_and_empty_filter_refuses() -> None:
    f = TelemetryFilter()
    with pytest.raises(RuntimeError):
        f.predict_to(0.0)
    f.update(1.0, np.zeros(3), np.zeros(3))
    f.update(2.0, np.ones(3), np.zeros(3))
    before = f.kf.x.copy()
    f.update(1.5, 10 * np.ones(3), np.zeros(3))
    np.testing.assert_array_equal(f.kf.x, before)
    assert f.updates == 2
