"""Stationary course keeping of the product on the linear model *with* the sensors' noise.

The LQR design (daemon/lqr.py) and the LQG column see a random-walk disturbance and nothing
else; the simulated ship also has compass, gyro and rudder-sensor noise, a Gauss–Markov torque
and wave yaw the estimator has to take out. This module closes the loop on all of it — truth,
steady-state Kalman–Bucy estimator (the estimator's own model and noise settings), the
second-class gains and the rate filter — and solves the Lyapunov equation for the stationary
covariance, so J = E[α²] + λ·E[δ²] and the rudder travel can be predicted for any gain set
without a simulation. It answers "is the rate horizon right for steady course keeping?"
(bench/horizon_model.py prints J against the horizon per hull); transients (an engage, a wind
step, a turn) are not in it.

Closed loop, state z = [α, r, δ, d, x₁, x₂, η | α̂, r̂, d̂, ψ̂_w, ψ̂̇_w | u]:
    truth:      α̇ = r,  ṙ = (K·(δ + d) − n1·r)/T,  δ̇ = u,  ḋ = −d/τ_d + w_d,
                ẍ = ẋ₂ = −ω0²·x₁ − 2ζ·ω0·x₂ + η,  η̇ = −2ω0·η + w_w,  ψ_w = c·x₂   (σ_true, ζ_true)
                — a band-pass sea: no yaw at zero frequency, as in a real encounter spectrum
                (the estimator's own model, ψ̈_w + 2ζω0ψ̇_w + ω0²ψ_w = w, has a flat low-frequency
                tail, and a truth of that form puts slow "wave" yaw the ship must follow into the
                prediction: tanker SS6 rudder 3.7° RMS predicted against 0.72° simulated)
    sensors:    compass α + ψ_w + v_c,  gyro r + ψ̇_w + v_g,  rudder δ + v_δ   (white, PSD σ²/f)
    estimator:  the same structure with a random-walk d̂, the model's σ_w and ζ, gain L from
                the filter Riccati equation with the estimator's configured noise
    law:        τ_f·u̇ = −(k_α·α̂ + k_r·r̂ + k_ε·(δ + v_δ + d̂)) − u   (the second class as a state
                feedback on [α, α', ε], ε = δ + d̂; `lqr.stationary_cost` has the mapping)
Course and reference are constant (α is the error), the gear has no rate limit, the compass no
latency. Travel is E|u| = √(2/π)·σ_u (u Gaussian).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from minorsky.daemon.controller import Gains
from minorsky.daemon.metrics import KOYAMA_RUDDER_WEIGHT
from minorsky.estimation import EstimatorSettings

__all__ = ["NoisyShip", "PredictedKeeping", "predict_course_keeping", "closed_loop", "calm_water_cost",
           "compass_std_with"]

_DEG = math.degrees(1.0)


@dataclass(frozen=True, slots=True)
class NoisyShip:
    """What the prediction needs (SI: rad, s). Sensor noise is per reading at its rate."""

    K: float
    T: float
    n1: float
    wave_frequency: float            # ω0 (rad/s), the truth's and the estimator model's
    wave_yaw_true: float             # stationary std of the true ψ_w (rad)
    wave_yaw_model: float            # the estimator model's σ_w (rad)
    wave_damping_true: float = 0.1
    wave_damping_model: float = 0.1
    torque_std: float = math.radians(0.5)     # Gauss–Markov torque, equivalent rudder (rad)
    torque_time: float = 300.0                 # s
    compass_std: float = 0.0017                # rad per reading (incl. resolution, see `compass_std_with`)
    compass_hz: float = 10.0
    gyro_std: float = 0.0005                   # rad/s per reading
    gyro_hz: float = 20.0
    rudder_sensor_std: float = 0.0017          # rad per reading
    rudder_sensor_hz: float = 10.0
    est_compass_std: float = math.radians(0.2)  # the estimator's R (its config)
    est_gyro_std: float = math.radians(0.05)
    yaw_accel_psd: float = 2e-9                # rad²/s³, the estimator's
    disturbance_psd: float = 5e-6 * 107.3      # rad²/s, the estimator's random walk (config × T)


@dataclass(frozen=True, slots=True)
class PredictedKeeping:
    koyama_cost: float        # deg², E[α²] + λ·E[δ²]
    rms_heading_error: float  # deg
    rms_rudder: float         # deg
    travel: float             # °/min


def compass_std_with(noise_std: float, resolution: float) -> float:
    """A rounded reading's error: the noise plus the uniform rounding error (resolution²/12)."""
    return math.sqrt(noise_std * noise_std + resolution * resolution / 12.0)


def closed_loop(ship: NoisyShip, gains: Gains, rate_filter: float) -> tuple[np.ndarray, np.ndarray]:
    """(A, B·W·Bᵀ) of the closed loop in the module docstring (13 states)."""
    if not rate_filter > 0.0:
        raise ValueError(f"the prediction needs a rate filter > 0 s (white sensor noise reaches u), got {rate_filter!r}")
    s = ship
    k, t, n1, w0 = s.K, s.T, s.n1, s.wave_frequency
    # Estimator model on [α, r, d, ψ_w, ψ̇_w], rudder as input.
    am = np.zeros((5, 5))
    am[0, 1], am[1, 1], am[1, 2] = 1.0, -n1 / t, k / t
    am[3, 4], am[4, 3], am[4, 4] = 1.0, -w0 * w0, -2.0 * s.wave_damping_model * w0
    bm = np.array([0.0, k / t, 0.0, 0.0, 0.0])
    qm = np.diag([0.0, s.yaw_accel_psd, s.disturbance_psd, 0.0,
                  4.0 * s.wave_yaw_model**2 * s.wave_damping_model * w0**3])
    h = np.array([[1.0, 0.0, 0.0, 1.0, 0.0], [0.0, 1.0, 0.0, 0.0, 1.0]])
    rm = np.diag([s.est_compass_std**2 / s.compass_hz, s.est_gyro_std**2 / s.gyro_hz])
    p = scipy.linalg.solve_continuous_are(am.T, h.T, qm + 1e-18 * np.eye(5), rm)
    gain = p @ h.T @ np.linalg.inv(rm)
    # The true sea: x = [x₁, x₂, η] (indices 4–6), ψ_w = c·x₂ scaled to σ_true.
    sea = np.array([[0.0, 1.0, 0.0], [-w0 * w0, -2.0 * s.wave_damping_true * w0, 1.0], [0.0, 0.0, -2.0 * w0]])
    sea_var = scipy.linalg.solve_continuous_lyapunov(sea, -np.diag([0.0, 0.0, 1.0]))
    scale = s.wave_yaw_true / math.sqrt(sea_var[1, 1])
    n = 13
    a = np.zeros((n, n))
    a[0, 1], a[1, 1], a[1, 2], a[1, 3], a[2, 12] = 1.0, -n1 / t, k / t, k / t, 1.0
    a[3, 3] = -1.0 / s.torque_time
    a[4:7, 4:7] = sea
    seen = np.zeros((2, n))     # compass α + c·x₂, gyro r + c·ẋ₂
    seen[0, 0], seen[0, 5] = 1.0, scale
    seen[1, 1] = 1.0
    seen[1, 4:7] = scale * sea[1]
    est = slice(7, 12)
    a[est, est] = am - gain @ h
    a[est, :] += gain @ seen
    a[est, 2] += bm
    # Second class → state feedback on [α̂, r̂, ε̂], ε̂ = δ_measured + d̂.
    k_alpha, k_rate, k_eps = gains.m, gains.n - gains.p * n1 / t, gains.p * k / t
    law = np.zeros(n)
    law[7], law[8], law[9], law[2] = -k_alpha, -k_rate, -k_eps, -k_eps
    a[12, :] = law / rate_filter
    a[12, 12] -= 1.0 / rate_filter
    # Noises: w_d, w_w (unit), v_compass, v_gyro, v_rudder.
    b = np.zeros((n, 5))
    b[3, 0] = 1.0
    b[6, 1] = 1.0
    b[est, 2] = gain[:, 0]
    b[est, 3] = gain[:, 1]
    b[est, 4] = bm
    b[12, 4] = -k_eps / rate_filter
    w = np.array([2.0 * s.torque_std**2 / s.torque_time, 1.0 if scale > 0.0 else 0.0,
                  s.compass_std**2 / s.compass_hz, s.gyro_std**2 / s.gyro_hz,
                  s.rudder_sensor_std**2 / s.rudder_sensor_hz])
    return a, (b * w) @ b.T


def predict_course_keeping(ship: NoisyShip, gains: Gains, rate_filter: float,
                           rudder_weight: float = KOYAMA_RUDDER_WEIGHT) -> PredictedKeeping:
    """Stationary J, RMS α and δ, and travel of the second class (`gains`) behind `rate_filter`;
    infinite when the closed loop is unstable."""
    a, noise = closed_loop(ship, gains, rate_filter)
    if np.max(np.linalg.eigvals(a).real) >= 0.0:
        return PredictedKeeping(math.inf, math.inf, math.inf, math.inf)
    x = scipy.linalg.solve_continuous_lyapunov(a, -noise)
    return PredictedKeeping(
        koyama_cost=(x[0, 0] + rudder_weight * x[2, 2]) * _DEG**2,
        rms_heading_error=math.sqrt(x[0, 0]) * _DEG,
        rms_rudder=math.sqrt(x[2, 2]) * _DEG,
        travel=math.sqrt(2.0 / math.pi) * math.sqrt(x[12, 12]) * _DEG * 60.0,
    )


def calm_water_cost(K: float, T: float, n1: float, gains: Gains, rate_filter: float,
                    settings: EstimatorSettings, rudder_weight: float = KOYAMA_RUDDER_WEIGHT) -> float:
    """Predicted steady J (deg²) of `gains` in calm water as the daemon believes its sensors to be:
    no waves, the wave model at its floor (`settings.wave_yaw_std_limits[0]`), each sensor as noisy
    as the estimator is configured to take it, at typical rates (compass 10 Hz, gyro 20 Hz, rudder
    10 Hz), and the default Gauss–Markov torque. For comparing horizons on one hull."""
    ship = NoisyShip(
        K=K, T=T, n1=n1, wave_frequency=settings.wave_frequency, wave_yaw_true=0.0,
        wave_yaw_model=settings.wave_yaw_std_limits[0], wave_damping_model=settings.wave_damping,
        compass_std=settings.heading_std, gyro_std=settings.rate_std, rudder_sensor_std=settings.rudder_std,
        est_compass_std=settings.heading_std, est_gyro_std=settings.rate_std,
        yaw_accel_psd=settings.yaw_accel_noise, disturbance_psd=settings.disturbance_noise)
    return predict_course_keeping(ship, gains, rate_filter, rudder_weight).koyama_cost
