"""Gains for Minorsky's second class from the LQR optimum of Koyama's course-keeping cost.

Cost (Koyama): J = mean(α² + λ·δ²), λ = 0.1 with α, δ in degrees (the ratio is the same in rad).

Design model, in the error coordinates the control loop already uses (closed_loop.py):
    x = [α, α', ε],   ε = δ + δ̂_d − δ_ff   (rudder beyond what the disturbance and the turn need)
    α̇ = α',   α̈ = (K·ε − n1·α')/T,   ε̇ = u − δ̇_ff + ḋ,   u = δ̇ (the rudder RATE)
The wave states get zero weight (α is formed from the low-frequency ψ̂_lf). With a random-walk
disturbance, mean(λ·δ²) splits into λ·mean(δ_d²), which no controller can change (a steady wind
needs its weather helm), plus λ·mean(ε²), so the LQR on x with Q = diag(1, 0, λ) and a rate weight
ρ on u is the optimum; ρ = λ·τ² stands in for the gear's rate limit (Bryson: rudder moved within
the rate horizon τ costs like that rudder held).

Because the estimator derives α'' = (K·(δ + δ̂_d) − n1·r̂)/T − ṙ_ref, ε is exactly (T·α'' + n1·α')/K,
and u = δ̇_ff − k_α·α − k_r·α' − k_ε·ε is Minorsky's second class with
    m = k_α,   n = k_r + k_ε·n1/K,   p = k_ε·T/K
(`LqgDesign.minorsky_gains`): the optimum needs no other controller, only these gains.
Derived in the steering benchmark (docs/steering-benchmark.md), where it is the LQG bound.

Rudder wear (travel, °/min) is Σ|δ̇|, and the noise left in α̂' and ε̂ (gyro, rudder feedback,
residual wave yaw) reaches δ̇ undamped through a static law. The product puts a first-order
low-pass of 2/ω_wave on the rate order behind these gains (`design_for`). A joint optimum is also
available for analysis: a weight σ on the rudder ACCELERATION u̇ augments the model with u as a
state (x = [α, α', ε, u], input v = u̇, cost + ρ·u² + σ·v²), and its LQR law
v = −(k_α·α + k_r·α' + k_ε·ε + k_u·u) is exactly the second class (gains divided by k_u) behind a
low-pass of 1/k_u (`LqgDesign.rate_filter`). It re-optimises the gains for σ·u̇², which J does not
count, and made them sluggish in the bench, so the product does not use it (`design_for` says by
how much).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from minorsky.daemon.controller import Gains
from minorsky.daemon.metrics import KOYAMA_RUDDER_WEIGHT

WAVE_HORIZON = 10.0  # rad: the rate horizon in units of 1/ω_wave
HORIZON_SEPARATION = 15.0  # wave/loop separation at which a filtered design keeps 10/ω_wave; linear in it (rate_horizon_for)
# rad: the rate filter's time constant in units of 1/ω_wave (corner at ω_wave/2). Bench scan, 3 seeds,
# c = 0/1.5/2/3 on the Mariner, tanker and frigate in SS2–6: 2 keeps J within a few % of no filter
# and cuts travel 50–70 % (Mariner SS4 0.070/14.0 → 0.071/5.5 deg², °/min; 3 costs J +5–15 %).
RATE_FILTER_HORIZON = 2.0
MIN_WAVE_SEPARATION = 5.0   # ω_wave / loop bandwidth below which no filter is designed

# A quick hull, whose waves stand less than MIN_WAVE_SEPARATION times faster than its loop, gets no
# rate filter; its α and α' pass first-order low-passes instead (`error_filters_for`), with time
# constants in units of 1/ω_loop (the plain design's bandwidth, which does not move with the sea), and
# its gains are re-balanced for their lag (m, n, p ×). Why, and the bench fit they come from (the
# 12 m boat, 3 seeds, SS4 and SS6): docs/steering-benchmark.md, "Eighth session".
ERROR_FILTER_HORIZONS = (1.72, 0.50)
ERROR_FILTER_GAIN_FACTORS = (1.25, 0.94, 1.03)

__all__ = ["LqgDesign", "koyama_lqr", "design_model", "stationary_cost", "filtered_stationary_cost", "rate_horizon_for",
           "rate_filter_for", "error_filters_for", "design_for", "RATE_FILTER_HORIZON", "ERROR_FILTER_HORIZONS",
           "ERROR_FILTER_GAIN_FACTORS"]


@dataclass(frozen=True, slots=True)
class LqgDesign:
    """The LQR gains on [α, α', ε] and what they came from (SI)."""

    K: float
    T: float
    n1: float
    rudder_weight: float        # λ
    rate_weight: float          # ρ, on u² (rad²/s² against rad²)
    feedback: np.ndarray        # [k_α (1/s), k_r (–), k_ε (1/s)], and k_u (1/s) with σ > 0
    riccati: np.ndarray         # P of the continuous ARE
    poles: np.ndarray           # closed-loop poles of the design model
    acceleration_weight: float = 0.0   # σ, on u̇² (0: the plain second class)

    @property
    def rate_filter(self) -> float:
        """Time constant (s) of the low-pass on the rate order, 1/k_u; 0 without σ."""
        return 1.0 / float(self.feedback[3]) if self.feedback.size == 4 else 0.0

    @property
    def minorsky_gains(self) -> Gains:
        k_alpha, k_rate, k_eps = (float(v) for v in self.feedback[:3])
        scale = float(self.feedback[3]) if self.feedback.size == 4 else 1.0  # u = filtered(−F·x / k_u)
        return Gains(m=k_alpha / scale, n=(k_rate + k_eps * self.n1 / self.K) / scale,
                     p=k_eps * self.T / self.K / scale)

    @property
    def bandwidth(self) -> float:
        """|pole| of the slowest closed-loop mode (rad/s)."""
        return float(np.min(np.abs(self.poles)))


def design_model(K: float, T: float, n1: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A, B, G) of ẋ = A·x + B·u + G·w on x = [α, α', ε]; w drives ε (a random-walk disturbance)."""
    a = np.array([[0.0, 1.0, 0.0], [0.0, -n1 / T, K / T], [0.0, 0.0, 0.0]])
    b = np.array([[0.0], [0.0], [1.0]])
    g = np.array([[0.0], [0.0], [1.0]])
    return a, b, g


def _accelerated_model(K: float, T: float, n1: float) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) on x = [α, α', ε, u] with input u̇: the rate order becomes a state."""
    a3, b3, _ = design_model(K, T, n1)
    a = np.zeros((4, 4))
    a[:3, :3] = a3
    a[:3, 3:] = b3
    b = np.array([[0.0], [0.0], [0.0], [1.0]])
    return a, b


def koyama_lqr(K: float, T: float, n1: float, *, rate_weight: float,
               rudder_weight: float = KOYAMA_RUDDER_WEIGHT, acceleration_weight: float = 0.0) -> LqgDesign:
    """LQR minimising mean(α² + λ·ε² + ρ·u² + σ·u̇²) on the design model (σ = 0: no u̇ term)."""
    if not (K > 0.0 and T > 0.0 and rate_weight > 0.0 and rudder_weight >= 0.0 and acceleration_weight >= 0.0):
        raise ValueError(f"need K, T, ρ > 0 and λ, σ ≥ 0, got K={K!r} T={T!r} ρ={rate_weight!r} "
                         f"λ={rudder_weight!r} σ={acceleration_weight!r}")
    if acceleration_weight > 0.0:
        a, b = _accelerated_model(K, T, n1)
        q = np.diag([1.0, 0.0, rudder_weight, rate_weight])
        r = np.array([[acceleration_weight]])
    else:
        a, b, _ = design_model(K, T, n1)
        q = np.diag([1.0, 0.0, rudder_weight])
        r = np.array([[rate_weight]])
    riccati = scipy.linalg.solve_continuous_are(a, b, q, r)
    feedback = np.linalg.solve(r, b.T @ riccati).ravel()
    poles = np.linalg.eigvals(a - b @ feedback[None, :])
    return LqgDesign(K, T, n1, rudder_weight, rate_weight, feedback, riccati, poles, acceleration_weight)


def stationary_cost(K: float, T: float, n1: float, gains: Gains, *, rate_weight: float,
                    rudder_weight: float = KOYAMA_RUDDER_WEIGHT, noise_psd: float = 1.0) -> float:
    """mean(α² + λ·ε² + ρ·u²) of the second-class law on the design model under white w.

    The law u = −(m·α + n·α' + p·α'') with α'' = (K·ε − n1·α')/T is a state feedback on x;
    the stationary covariance X solves (A − B·F)·X + X·(A − B·F)ᵀ + G·W·Gᵀ = 0. Infinite when
    the closed loop is unstable.
    """
    a, b, g = design_model(K, T, n1)
    # Second class → state feedback on [α, α', ε].
    feedback = np.array([[gains.m, gains.n - gains.p * n1 / T, gains.p * K / T]])
    closed = a - b @ feedback
    if np.max(np.linalg.eigvals(closed).real) >= 0.0:
        return math.inf
    covariance = scipy.linalg.solve_continuous_lyapunov(closed, -noise_psd * (g @ g.T))
    weight = np.diag([1.0, 0.0, rudder_weight]) + rate_weight * (feedback.T @ feedback)
    return float(np.trace(weight @ covariance))


def filtered_stationary_cost(K: float, T: float, n1: float, gains: Gains, rate_filter: float, *,
                             rate_weight: float, acceleration_weight: float,
                             rudder_weight: float = KOYAMA_RUDDER_WEIGHT, noise_psd: float = 1.0) -> float:
    """mean(α² + λ·ε² + ρ·u² + σ·u̇²) of the second class behind the rate filter τ·u̇ = u_law − u.

    On x = [α, α', ε, u] the law is u̇ = −(F·x₃ + u)/τ with F the second class's state feedback
    (see `stationary_cost`); infinite when unstable. Equals the Riccati value of `koyama_lqr` with
    σ > 0 for its own gains and filter (the test of the mapping)."""
    if not rate_filter > 0.0:
        raise ValueError(f"rate_filter must be > 0 s, got {rate_filter!r}")
    a, b = _accelerated_model(K, T, n1)
    law = np.array([gains.m, gains.n - gains.p * n1 / T, gains.p * K / T, 1.0]) / rate_filter
    closed = a - b @ law[None, :]
    if np.max(np.linalg.eigvals(closed).real) >= 0.0:
        return math.inf
    g = np.array([[0.0], [0.0], [1.0], [0.0]])
    covariance = scipy.linalg.solve_continuous_lyapunov(closed, -noise_psd * (g @ g.T))
    weight = np.diag([1.0, 0.0, rudder_weight, rate_weight]) + acceleration_weight * np.outer(law, law)
    return float(np.trace(weight @ covariance))


def rate_horizon_for(max_angle: float, max_rate: float, wave_frequency: float | None = None,
                     separation: float | None = None) -> float:
    """Bryson-style rate horizon (s): the time the gear needs for half rudder, and no shorter than
    10/ω_wave (scaled by the separation below), which keeps the rate path below the wave filter's
    band (bench scan: J is within a few % of its minimum over τ = 2–80 s for the four hulls in sea
    states 4 and 6).

    With `separation` (ω_wave over the loop bandwidth of the 10/ω_wave design, passed when the rate
    filter takes the wave-frequency part out of the rate order, `design_for`) the wave term is
    scaled by separation/HORIZON_SEPARATION: where the waves stand far from the loop the rudder
    can be held longer, where they are close the loop needs the quicker rudder. Bench, 3 seeds:
    a scan of 6/10/16 rad over ω_wave in SS2–6 put the tanker (separation 26–45) at 16 or more in
    every sea and the frigate (7–10) at 6, the Mariner (10–16) flat between 6 and 10; fixed
    horizons 1.5–20 s then showed the tanker still improving at 20 s (SS2 J 0.0625 at 9 s, 0.0576 at
    20 s). Linear scaling (tanker ≈ 28 s, frigate 5–6 s, Mariner 9–10 s) met 15 of 32 cells against
    13 with √(separation/15) (tanker SS2 travel 2.22 → 1.64 °/min, tanker lags 10.5 → 7.9, frigate
    wind 2.86 → 2.77 deg²; frigate SS6 travel 9.4 → 13.3, above pypilot's 11.4); the exponent 1.5
    made the tanker's wind step worse (J 2.66 → 2.93). Linear in the separation, the wave term is
    (10/15)/ω_plain, ω_plain the 10/ω_wave design's bandwidth: the slower that design, the longer
    the horizon. Nothing caps it: on an extreme hull (T 2000 s, K 1e-4) it reaches ~1700 s, which
    only makes that loop a little slower (its bandwidth is set by the heading weight), and the
    stability check runs on whatever is designed."""
    horizon = 0.5 * max_angle / max_rate
    if wave_frequency is not None and wave_frequency > 0.0:
        wave = WAVE_HORIZON / wave_frequency
        if separation is not None:
            wave *= separation / HORIZON_SEPARATION
        horizon = max(horizon, wave)
    return horizon


def rate_filter_for(wave_frequency: float | None, loop_bandwidth: float,
                    horizon: float = RATE_FILTER_HORIZON) -> float:
    """Time constant (s) of the low-pass on the rate order: `horizon`/ω_wave (corner at ω_wave/2),
    which cuts the wave-frequency and sensor noise the static law passes into δ̇.

    0 (no filter) without a wave frequency, with horizon 0, or when the waves are less than
    MIN_WAVE_SEPARATION times faster than the loop (`loop_bandwidth`, the slowest pole of the
    plain design): a low-pass needs room between the two bands, else it only slows the loop
    (the fast boat, ω_wave/ω ≈ 2.6: J +30 % and more travel in the bench with one)."""
    if wave_frequency is None or not wave_frequency > 0.0 or horizon <= 0.0:
        return 0.0
    if wave_frequency / loop_bandwidth < MIN_WAVE_SEPARATION:
        return 0.0
    return horizon / wave_frequency


def error_filters_for(wave_frequency: float | None, loop_bandwidth: float,
                      horizons: tuple[float, float] = ERROR_FILTER_HORIZONS) -> tuple[float, float]:
    """Time constants (s) of the low-passes on α and α' for a quick hull: `horizons`/ω_loop where the
    waves stand less than MIN_WAVE_SEPARATION times faster than the loop (where `rate_filter_for`
    designs none), else (0, 0).

    Why: there the wave band overlaps the loop's, and the estimator's one-resonance wave model passes
    a broad sea's upper band (3–6 rad/s on the 12 m boat) into ψ̂_lf; the m·α̂ term turns it into most
    of the rudder's travel. A low-pass on the rate order would delay the whole law; these delay α
    (most) and α' (less), and leave α'' (the model's acceleration, from the rudder) as it is."""
    if wave_frequency is None or not wave_frequency > 0.0 or not loop_bandwidth > 0.0:
        return 0.0, 0.0
    if wave_frequency / loop_bandwidth >= MIN_WAVE_SEPARATION:
        return 0.0, 0.0
    return horizons[0] / loop_bandwidth, horizons[1] / loop_bandwidth


def design_for(K: float, T: float, n1: float, *, max_angle: float, max_rate: float,
               wave_frequency: float | None, wave_filter: bool = True, rudder_weight: float = KOYAMA_RUDDER_WEIGHT,
               filter_horizon: float = RATE_FILTER_HORIZON, horizon_factor: float = 1.0) -> tuple[LqgDesign, float]:
    """The plain LQR on the design model and the rate filter that goes with it: (design, τ_f s).

    `wave_frequency` sets the horizon; `wave_filter` False (the estimator has none) leaves the
    filter out. The filter follows the plain design (`rate_filter_for`); the gains are the plain LQR's for the
    rate horizon (`rate_horizon_for`, scaled by the wave/loop separation when filtered). Joint optimisation (a
    rudder-acceleration weight σ, `koyama_lqr(acceleration_weight=…)`) was measured and not
    adopted: it re-optimises the gains for σ·u̇², which is not in J, and made them sluggish (bench,
    3 seeds, engaged after 30 s: frigate SS4 J 0.079 at 7.5 °/min against 0.069 at 6.0 °/min
    here; Mariner SS4 0.073/6.8 against 0.071/5.5).

    `horizon_factor` scales a filtered design's horizon: longer for a heavier sea, shorter for calm
    water (daemon/sea_state.py); a design without the filter keeps its own."""
    if not (math.isfinite(horizon_factor) and horizon_factor > 0.0):
        raise ValueError(f"horizon_factor must be > 0, got {horizon_factor!r}")
    plain = koyama_lqr(K, T, n1, rate_weight=rudder_weight * rate_horizon_for(max_angle, max_rate, wave_frequency)**2,
                       rudder_weight=rudder_weight)
    # Without the estimator's wave filter there is no wave band to keep out of the rate order.
    rate_filter = rate_filter_for(wave_frequency if wave_filter else None, plain.bandwidth, filter_horizon)
    if rate_filter > 0.0:
        separation = wave_frequency / plain.bandwidth
        horizon = horizon_factor * rate_horizon_for(max_angle, max_rate, wave_frequency, separation=separation)
        scaled = koyama_lqr(K, T, n1, rate_weight=rudder_weight * horizon**2, rudder_weight=rudder_weight)
        # A shorter horizon makes the loop quicker: the waves must still stand clear of it, else no
        # filter and the 10/ω_wave design.
        if rate_filter_for(wave_frequency, scaled.bandwidth, filter_horizon) > 0.0:
            return scaled, rate_filter
        return plain, 0.0
    return plain, rate_filter
