"""Scenario wind (sim.wind): Dryden turbulence and 1-cosine gusts against closed-form theory.

The references are computed here from the published formulas (MIL-F-8785C / MIL-HDBK-1797 low-altitude
Dryden form), not from the code: length scales in feet, the spectra integrated numerically, the
autocorrelations in closed form (and checked against the integrated spectra). The statistical tolerances
are a few standard deviations of the estimators for the sample size, computed from the theoretical
correlation (Bartlett's formula), printed with ``pytest -s``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import integrate, signal, stats

from sim.dynamics import Dynamics
from sim.params import default_params
from sim.scenario import Scenario, WindScenario, scenario_rng
from sim.wind import (
    CALM_AIRSPEED_FLOOR_MPS,
    OneCosineGusts,
    ScenarioWind,
    ShapingFilter,
    dryden_low_altitude,
    longitudinal_filter,
    transverse_filter,
)

FT = 0.3048  # m per foot


# -- the published model, written out here ------------------------------------------------------
def mil_scales_m(h_m: float) -> tuple[float, float, float]:
    """(L_u = L_v, L_w, σ_w/σ_u) of MIL-F-8785C's low-altitude model, computed in feet."""
    h_ft = h_m / FT
    l_uv_ft = h_ft / (0.177 + 0.000823 * h_ft) ** 1.2
    return l_uv_ft * FT, h_ft * FT, (0.177 + 0.000823 * h_ft) ** 0.4


def phi_u(omega: float, sigma: float, L: float, V: float) -> float:
    """|H_u(jω)|², one-sided in ω (rad/s)."""
    T = L / V
    return sigma**2 * 2 * L / (math.pi * V) / (1 + (T * omega) ** 2)


def phi_vw(omega: float, sigma: float, L: float, V: float) -> float:
    """|H_v(jω)|² (and H_w's), one-sided in ω."""
    T = L / V
    return sigma**2 * L / (math.pi * V) * (1 + 3 * (T * omega) ** 2) / (1 + (T * omega) ** 2) ** 2


def rho_u(tau: np.ndarray, T: float) -> np.ndarray:
    return np.exp(-np.abs(tau) / T)


def rho_vw(tau: np.ndarray, T: float) -> np.ndarray:
    a = np.abs(tau) / T
    return np.exp(-a) * (1 - a / 2)


def autocovariance(x: np.ndarray, lags: list[int]) -> np.ndarray:
    x = x - x.mean()
    n = len(x)
    return np.array([np.dot(x[: n - k], x[k:]) / n for k in lags])


def bartlett_sd(rho: np.ndarray, k: int, n: int) -> float:
    """Standard deviation of the sample autocovariance at lag k over σ², Gaussian process (Bartlett):
    Var(c_k)/σ⁴ ≈ (1/n)·Σ_j (ρ_j² + ρ_{j+k}·ρ_{j−k}); ``rho`` = ρ_0 … ρ_M with ρ_M ≈ 0."""
    full = np.concatenate([rho[:0:-1], rho])  # ρ_{−M} … ρ_M
    m = len(rho) - 1
    js = np.arange(-m, m + 1)

    def r(j: np.ndarray) -> np.ndarray:
        out = np.zeros(len(j))
        ok = np.abs(j) <= m
        out[ok] = full[j[ok] + m]
        return out

    return math.sqrt(float(np.sum(r(js) ** 2 + r(js + k) * r(js - k))) / n)


# -- scales and realisation -----------------------------------------------------------------------------
@pytest.mark.parametrize("h_m", [2.0, 5.0, 30.0, 304.8])
def test_dryden_scales_are_mil_f_8785c_low_altitude(h_m: float) -> None:
    s = dryden_low_altitude(0.8, h_m, 4.0)
    l_uv, l_w, ratio = mil_scales_m(h_m)
    assert s.length_u_m == pytest.approx(l_uv, rel=1e-12)
    assert s.length_v_m == pytest.approx(l_uv, rel=1e-12)
    assert s.length_w_m == pytest.approx(l_w, rel=1e-12)
    assert (s.sigma_u_mps, s.sigma_v_mps) == (0.8, 0.8)
    assert s.sigma_w_mps == pytest.approx(0.8 * ratio, rel=1e-12)
    if h_m == 304.8:  # 1000 ft: the low-altitude form meets the isotropic one (L = 1000 ft, σ_w = σ_u)
        assert s.length_u_m == pytest.approx(304.8, rel=1e-3)
        assert s.sigma_w_mps == pytest.approx(0.8, rel=1e-3)
    print(f"h = {h_m} m: L_u = L_v = {s.length_u_m:.2f} m, L_w = {s.length_w_m} m, σ_w/σ_u = {ratio:.4f}")


def test_calm_air_uses_the_airspeed_floor_and_heights_are_checked() -> None:
    assert dryden_low_altitude(1.0, 5.0, 0.0).airspeed_mps == CALM_AIRSPEED_FLOOR_MPS == 1.0
    assert dryden_low_altitude(1.0, 5.0, 0.4).airspeed_mps == 1.0
    assert dryden_low_altitude(1.0, 5.0, 3.0).airspeed_mps == 3.0
    for bad in (0.0, -1.0, 400.0):
        with pytest.raises(ValueError, match="turbulence_height_m"):
            dryden_low_altitude(1.0, bad, 3.0)


@pytest.mark.parametrize(("kind", "phi"), [("u", phi_u), ("vw", phi_vw)])
def test_realisations_have_the_published_spectra(kind: str, phi: object) -> None:
    """C(jωI − A)⁻¹B equals the published H(jω) in magnitude; the one-sided spectrum integrates to σ²
    (numerically, over ω in (0, ∞)); the Lyapunov variance of the realisation is σ²."""
    sigma, L, V = 0.7, 12.0, 3.0
    A, B, C = (longitudinal_filter if kind == "u" else transverse_filter)(sigma, L, V)
    assert callable(phi)
    for omega in (0.0, 0.01, 0.1, 0.25, 1.0, 3.0, 30.0):
        H = (C @ np.linalg.solve(1j * omega * np.eye(A.shape[0]) - A, B))[0, 0]
        assert abs(H) ** 2 == pytest.approx(phi(omega, sigma, L, V), rel=1e-10)
    total, _ = integrate.quad(lambda w: phi(w, sigma, L, V), 0, np.inf)
    assert total == pytest.approx(sigma**2, rel=1e-8)
    assert ShapingFilter(A, B, C, 0.01).variance == pytest.approx(sigma**2, rel=1e-10)


@pytest.mark.parametrize(("kind", "phi", "rho"), [("u", phi_u, rho_u), ("vw", phi_vw, rho_vw)])
def test_closed_form_autocorrelations_are_the_spectra_transformed(
    kind: str, phi: object, rho: object
) -> None:
    """R(τ) = ∫₀^∞ Φ(ω)·cos(ωτ) dω, numerically, against σ²·e^(−τ/T) and σ²·e^(−τ/T)·(1 − τ/2T)."""
    sigma, L, V = 1.0, 10.0, 4.0
    T = L / V
    assert callable(phi)
    assert callable(rho)
    for tau in (0.5, 1.0, 2.5, 6.0):
        R, _ = integrate.quad(lambda w: phi(w, sigma, L, V), 0, np.inf, weight="cos", wvar=tau)
        assert float(rho(np.array([tau]), T)[0]) == pytest.approx(R, abs=1e-7)


@pytest.mark.parametrize(("kind", "rho"), [("u", rho_u), ("vw", rho_vw)])
@pytest.mark.parametrize("h", [0.001, 0.01, 0.1, 1.0])
def test_discretisation_is_exact(kind: str, rho: object, h: float) -> None:
    """The recursion x ← Φx + chol(Q_d)·n keeps the stationary covariance (P = ΦPΦᵀ + Q_d) and its
    autocovariance at lag k, C·Φᵏ·P·Cᵀ, is the continuous one at k·h (closed form), for any step h."""
    sigma, L, V = 0.6, 8.0, 2.0
    T = L / V
    A, B, C = (longitudinal_filter if kind == "u" else transverse_filter)(sigma, L, V)
    filt = ShapingFilter(A, B, C, h)
    P, Phi = filt.stationary_cov, filt.transition
    assert np.allclose(Phi @ P @ Phi.T + filt.noise_cov, P, rtol=0, atol=1e-13)
    assert callable(rho)
    for k in (0, 1, 3, 10, 40):
        got = float((C @ np.linalg.matrix_power(Phi, k) @ P @ C.T)[0, 0])
        assert got == pytest.approx(sigma**2 * float(rho(np.array([k * h]), T)[0]), abs=1e-12)


# -- statistics of the sampled process ---------------------------------------------------------------
@pytest.fixture(scope="module")
def long_run() -> tuple[ScenarioWind, np.ndarray]:
    """20,000 s of turbulence at h = 0.1 s (exact discretisation: the samples are the continuous
    process's), mean wind 10 m/s towards 53.13° (N 6, E 8), σ = 1 m/s, h = 5 m."""
    wind = ScenarioWind(
        (6.0, 8.0, 0.0), turbulence_mps=1.0, turbulence_rng=scenario_rng(7, 0), update_period_s=0.1
    )
    air = np.array([wind.advance(0.1) for _ in range(200_000)])
    return wind, air - [6.0, 8.0, 0.0]


def _uvw(turb_ned: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    c, s = 0.6, 0.8  # the mean wind's direction (6, 8)/10
    n, e = turb_ned[:, 0], turb_ned[:, 1]
    return c * n + s * e, -s * n + c * e, turb_ned[:, 2]


def test_dryden_variance_and_autocorrelation_match_theory(long_run: tuple[ScenarioWind, np.ndarray]) -> None:
    """Along-wind, cross-wind and vertical components of the NED turbulence: autocovariance at lags
    0 … 3T against the closed forms, each within 4.5 Bartlett standard deviations (of the order of
    1-3 % of σ² here: N = 200,000 samples, 5,500 along-wind correlation times)."""
    wind, turb = long_run
    h, V = 0.1, 10.0
    l_uv, l_w, ratio = mil_scales_m(5.0)
    axes = {
        "u (along)": (_uvw(turb)[0], 1.0, l_uv / V, rho_u),
        "v (across)": (_uvw(turb)[1], 1.0, l_uv / V, rho_vw),
        "w (down)": (_uvw(turb)[2], ratio, l_w / V, rho_vw),
    }
    n = len(turb)
    for name, (x, sigma, T, rho) in axes.items():
        m = int(40 * T / h)  # ρ is negligible beyond 40 T
        theory = rho(np.arange(m + 1) * h, T)
        lags = sorted({0, *(round(f * T / h) for f in (0.25, 0.5, 1.0, 2.0, 3.0))})
        got = autocovariance(x, lags) / sigma**2
        zs = []
        for lag, g in zip(lags, got, strict=True):
            sd = bartlett_sd(theory, lag, n)
            zs.append((g - theory[lag]) / sd)
            assert abs(g - theory[lag]) < 4.5 * sd, (name, lag * h, g, theory[lag], sd)
        print(f"{name}: σ {math.sqrt(got[0]) * sigma:.4f} (theory {sigma:.4f}) m/s, T = {T:.3f} s; "
              f"ACF at {[round(k * h, 2) for k in lags]} s: {np.round(got, 4).tolist()} "
              f"vs {np.round(theory[lags], 4).tolist()}, z = {np.round(zs, 2).tolist()}")  # fmt: skip
    assert wind.turbulence is not None
    assert wind.turbulence.scales.airspeed_mps == V


def test_dryden_spectrum_matches_theory() -> None:
    """Welch spectrum of the turbulence at its native 100 Hz update grid (1,500 s) against the one-sided
    theory per Hz, S(f) = 2π·Φ(2πf), band-averaged over 0.1-3 Hz. Bands hold 5-150 bins of ~70 averaged
    segments: a relative sd of at most 1/sqrt(5·70·0.5) ≈ 7 %; the bound is 20 %. Aliasing from the
    100 Hz sampling adds < 0.1 % below 3 Hz (the spectra fall as 1/f²)."""
    V = 3.0
    wind = ScenarioWind((0.0, -V, 0.0), turbulence_mps=0.8, turbulence_rng=scenario_rng(11, 0))
    assert wind.update_period_s == 0.01
    dt, steps = 0.001, 1_500_000
    samples = []
    for k in range(steps):
        air = wind.advance(dt)
        if k % 10 == 0:
            samples.append(air)
    x = np.array(samples) - [0.0, -V, 0.0]
    u, v, w = -x[:, 1], x[:, 0], x[:, 2]  # blowing towards the west: u = −east, v (to its right) = north
    l_uv, l_w, ratio = mil_scales_m(5.0)
    f, S = signal.welch(np.vstack([u, v, w]), fs=100.0, nperseg=4096)
    bands = [(0.1, 0.3), (0.3, 1.0), (1.0, 3.0)]
    for name, Sx, sigma, L, phi in (
        ("u", S[0], 0.8, l_uv, phi_u),
        ("v", S[1], 0.8, l_uv, phi_vw),
        ("w", S[2], 0.8 * ratio, l_w, phi_vw),
    ):
        ratios = []
        for lo, hi in bands:
            sel = (f >= lo) & (f < hi)
            theory = np.array([2 * math.pi * phi(2 * math.pi * fi, sigma, L, V) for fi in f[sel]])
            ratios.append(float(Sx[sel].mean() / theory.mean()))
        print(f"{name}: measured/theory PSD in {bands} Hz: {np.round(ratios, 3).tolist()}")
        assert all(abs(r - 1) < 0.2 for r in ratios), (name, ratios)


def test_turbulence_is_held_between_updates_and_drives_the_drag() -> None:
    """The air changes every 10th physics step (10 ms at 1 kHz); the dynamics use the held value."""
    wind = ScenarioWind((3.0, 0.0, 0.0), turbulence_mps=1.0, turbulence_rng=scenario_rng(3, 0))
    dyn = Dynamics(default_params(), dt=0.001, wind=wind)
    dyn.reset((0.0, 0.0, -10.0))
    seen = []
    for _ in range(100):
        dyn.step(None)
        seen.append(tuple(dyn.air))
    changes = [k for k in range(1, 100) if seen[k] != seen[k - 1]]
    assert changes == list(range(10, 100, 10))
    assert seen[-1] == wind.air_ned_mps


# -- gusts --------------------------------------------------------------------------------------------------
def test_one_cosine_gust_shape() -> None:
    """The gust velocity is Σ A/2·(1 − cos(2π(t − t0)/T)) along each gust's direction, horizontal, and
    an isolated gust peaks at exactly A at t0 + T/2."""
    A, T = 2.0, 2.0
    gusts = OneCosineGusts(A, T, 8.0, np.random.default_rng(4))
    ts = np.arange(0.0, 200.0, 0.01)
    got = np.array([gusts.sample(float(t)) for t in ts])
    want = np.zeros_like(got)
    for g in gusts.arrivals:
        s = ts - g.t_start_s
        on = (s >= 0) & (s <= T)
        mag = np.where(on, A / 2 * (1 - np.cos(2 * np.pi * s / T)), 0.0)
        want[:, 0] += mag * math.cos(g.direction_rad)
        want[:, 1] += mag * math.sin(g.direction_rad)
    assert len(gusts.arrivals) > 10
    assert np.max(np.abs(got - want)) < 1e-12
    assert np.all(got[:, 2] == 0.0)
    starts = [g.t_start_s for g in gusts.arrivals]
    lonely = [t for i, t in enumerate(starts) if all(abs(t - o) > T for j, o in enumerate(starts) if j != i)]
    assert lonely
    fresh = OneCosineGusts(A, T, 8.0, np.random.default_rng(4))  # the same draws, sampled at the peak
    assert np.hypot(*fresh.sample(lonely[0] + T / 2)[:2]) == pytest.approx(A, abs=1e-12)


def test_gust_arrivals_are_poisson_with_uniform_directions() -> None:
    """100,000 s (≈ 12,500 gusts): mean interval within 4 standard errors of 8 s; intervals exponential
    and directions uniform (Kolmogorov-Smirnov, p > 0.001); counts per 80 s window have variance/mean
    within 4 sd of 1 (sd ≈ sqrt(2/n_windows)); a gust is active 1 − e^(−T/T_i) of the time."""
    mean_s, T = 8.0, 2.0
    gusts = OneCosineGusts(1.0, T, mean_s, np.random.default_rng(21))
    ts = np.arange(0.0, 100_000.0, 0.5)
    active = np.array([np.hypot(*gusts.sample(float(t))[:2]) > 0 for t in ts])
    starts = np.array([g.t_start_s for g in gusts.arrivals])
    gaps = np.diff(np.concatenate([[0.0], starts]))
    n = len(gaps)
    se = mean_s / math.sqrt(n)
    print(f"{n} gusts, mean interval {gaps.mean():.3f} s (8 ± {se:.3f})")
    assert abs(gaps.mean() - mean_s) < 4 * se
    assert stats.kstest(gaps, "expon", args=(0, mean_s)).pvalue > 1e-3
    dirs = np.array([g.direction_rad for g in gusts.arrivals])
    assert stats.kstest(dirs, "uniform", args=(0, 2 * math.pi)).pvalue > 1e-3
    counts = np.histogram(starts, bins=np.arange(0.0, 100_000.0 + 1, 80.0))[0]
    dispersion = counts.var(ddof=1) / counts.mean()
    print(f"count dispersion {dispersion:.3f} (1 ± {math.sqrt(2 / len(counts)):.3f})")
    assert abs(dispersion - 1) < 4 * math.sqrt(2 / len(counts))
    p_active = 1 - math.exp(-T / mean_s)
    print(f"active {active.mean():.4f} of the time (theory {p_active:.4f})")
    assert active.mean() == pytest.approx(p_active, abs=0.01)  # sd ≈ 0.003 (≈ 50,000 gust-length blocks)


# -- seeding ------------------------------------------------------------------------------------------------
def _series(scenario: Scenario, seed: int, steps: int = 20_000) -> np.ndarray:
    wind = scenario.make_wind(seed)
    assert wind is not None
    return np.array([(*wind.advance(0.001), *wind.turbulence_ned_mps) for _ in range(steps)])


def test_wind_is_seeded_and_its_parts_draw_from_their_own_generators() -> None:
    gusty = Scenario(
        wind=WindScenario((2.0, 0.0, 0.0), turbulence_mps=0.5, gusts_mps=2.0, gust_interval_s=1.0)
    )
    calm_gusts = Scenario(wind=WindScenario((2.0, 0.0, 0.0), turbulence_mps=0.5))
    a, b, c = _series(gusty, 1), _series(gusty, 1), _series(gusty, 2)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)
    # adding gusts leaves the turbulence draw as it was; the gusts were there
    assert np.array_equal(a[:, 3:], _series(calm_gusts, 1)[:, 3:])
    assert not np.array_equal(a[:, :3], _series(calm_gusts, 1)[:, :3])
    assert Scenario().make_wind(0) is None
