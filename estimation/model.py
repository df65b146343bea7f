"""The vessel model and the tuning of the heading estimator (SI units throughout)."""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class NomotoModel:
    """First-order Nomoto model used for prediction: T·ṙ + n1·r = K·δ + d, ψ̇ = r.

    K (1/s) > 0: starboard rudder turns the bow to starboard (DESIGN.md signs).
    T (s) > 0. n1 = +1 for a course-stable hull, −1 for a course-unstable one (Norrbin's
    linear term; the r³ term is left to the disturbance and process noise).
    """

    K: float
    T: float
    n1: float = 1.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.K) and self.K > 0.0):
            raise ValueError(f"NomotoModel.K must be a positive finite gain (1/s), got {self.K!r}")
        if not (math.isfinite(self.T) and self.T > 0.0):
            raise ValueError(f"NomotoModel.T must be a positive finite time constant (s), got {self.T!r}")
        if not math.isfinite(self.n1):
            raise ValueError(f"NomotoModel.n1 must be finite, got {self.n1!r}")


@dataclass(frozen=True, slots=True)
class EstimatorSettings:
    """Noise levels, gating and the wave filter of `HeadingEstimator`.

    Measurement noise is a standard deviation per reading (a Reading's own `std` wins).
    Process noises are power spectral densities of the continuous white noise driving a
    state's derivative (unit: the state's unit² per second); they are discretised exactly.

    These defaults make a plain filter for a library user. The daemon does not use them: it
    builds its settings from the config's `[estimator]` section (daemon/assemble.estimator),
    whose defaults differ on purpose — the disturbance walk scaled with the hull's T, the
    disturbance prior capped by the yaw acceleration it would give, σ_w learned with a margin of
    2 and floored at `wave_yaw_deg`, a retrodiction window from the configured latency.
    """

    # Measurement noise, used when Reading.std is None.
    heading_std: float = math.radians(0.2)       # rad; a gyrocompass is ~0.1°, a fluxgate ~0.5–1°
    rate_std: float = math.radians(0.05)         # rad/s; a MEMS rate gyro at 20 Hz
    rudder_std: float = math.radians(0.2)        # rad; enters rate_rate_var through K/T

    # Process noise (PSDs).
    yaw_accel_noise: float = 2e-7                # rad²/s³ on ṙ: unmodelled yaw moments, K/T/n3 errors
    disturbance_noise: float = 1e-4              # rad²/s: random walk of δ_d; also soaks up K, T errors
    gyro_bias_noise: float = 1e-11               # rad²/s³: random walk of the rate-gyro bias

    # Chi-square gates on the normalised innovation squared y²/S (1 dof). Above `gate` a reading is
    # rejected (100: a 10σ innovation — a spike, a swapped or jammed sensor). Between `soft_gate`
    # (10.83, p = 0.001) and `gate` it is used with its variance raised so that y²/S = soft_gate:
    # a bounded update, whose pull falls as 1/y past the soft gate. A seaway on a quick hull puts a
    # few per cent of the innovations past p = 0.001 (the narrow wave model against a broad sea);
    # rejecting them let the state coast through every large wave group (fast boat SS4 J 1.27 →
    # 0.36 deg², docs/steering-benchmark.md). A run of rejects that goes on past the soft gate still
    # counts towards `reacquire_after`. The daemon flies one gate (HeadingEstimator.one_gate) while
    # two compasses could refute each other: its dispute and fail-over rest on it.
    gate: float = 100.0
    soft_gate: float = 10.83
    # After this many consecutive rejects from one source, and no other source of the same
    # quantity accepted meanwhile, the covariance of what it observes is reset and the next
    # reading is taken ungated (re-acquisition after a real jump, e.g. a compass swap).
    reacquire_after: int = 10
    # Covariance matching of each source's R over about this many readings (0: off); R is only
    # raised, by at most max_noise_scale (see adaptation.py).
    noise_adaptation_readings: int = 200
    max_noise_scale: float = 1e4
    # A step in the gyro's bias (bias_drift.py): a heading source's innovation that ramps while
    # the ship holds a course (by the estimate or by the compass: the slower turns under
    # drift_steady_rate) — its mean over drift_time past max(drift_sigmas × that mean's own RMS over
    # 60 s, drift_floor rad) for half drift_time, growing, and no faster than twice the gyro's turn
    # less the compass's, the way the innovation runs — moves the bias by the gyro's turn less the
    # compass's, resets the covariances of the bias, ψ and the disturbance, and takes back the
    # source's noise scale to what it was before (`drift_found`; the daemon then replays from before
    # the ramp with the bias moved). drift_floor 0: off.
    drift_time: float = 5.0
    drift_sigmas: float = 3.0
    drift_floor: float = math.radians(0.5)
    drift_steady_rate: float = math.radians(0.25)
    # The heading sources watched (None: all).
    drift_sources: frozenset[str] | None = None
    # Of those, the ones read through a damped card, each with its lag τ (s): their turn (the slope of
    # their readings over 3 s: a magnetic compass is noisy) is compared with the gyro's through the
    # same first-order lag, and a verdict is given again 2 τ later (a compass's step read through the
    # card decays by then, a bias step's excess turn does not). Against the gyro's own turn a card's
    # lag reads as a disagreement: a weave or a turn looked like a bias step (a lone 5 s card, 12 m
    # boat SS2: 18 re-learns in 400 s without a fault), so such a card went unwatched and a 1°/s step
    # took the Mariner 100° off course in 2 min by its 2 s card.
    drift_card_lags: tuple[tuple[str, float], ...] = ()
    # Of those, the ones watched in turns too: a compass without a card's lag (a gyrocompass) turns
    # with the ship, so its innovation ramps in a turn only for the gyro — if its latency is known: a
    # lag, a card's or one nobody configured, ramps it in a turn (reviews: re-learned after turns; a 2 s
    # unconfigured delay re-learned back and forth). The daemon sets it only if asked.
    drift_in_turns: frozenset[str] = frozenset()
    # A single prediction longer than this (s) drops the state; the next heading re-initialises.
    max_prediction_gap: float = 60.0
    # Readings older than the state are retrodicted (latency); older than this (s) they are
    # not used and count as rejected.
    max_reading_age: float = 1.0

    # Fossen's linear wave model: ψ_w'' + 2λω0·ψ_w' + ω0²·ψ_w = K_w·w (w unit white noise).
    wave_filter: bool = True
    wave_frequency: float = 0.8                  # rad/s, ω0 (encounter frequency; 0.8 is a ~8 s period)
    wave_damping: float = 0.1                    # λ, relative damping of the wave model
    wave_yaw_std: float = math.radians(1.0)      # rad, stationary std of ψ_w; sets K_w = 2σ·√(λ·ω0³)
    # Track ω0 and σ_w online from the residuals (adaptation.WaveTracker); the two values above
    # are where it starts. Off by default: it fits the mean-square frequency, which on a broad
    # spectrum lies above the dominant one. Averaging time (s) and the ranges it may move in:
    wave_adaptation: bool = False
    # With wave_adaptation: False tracks σ_w only and keeps ω0 (the configured encounter
    # frequency); the σ_w estimate needs only the compass residual and is unbiased by the shape
    # of the spectrum, which is what biases the ω0 estimate.
    wave_frequency_adaptation: bool = True
    # σ_w in the model = this × the measured RMS wave yaw. The model is a narrow resonance
    # (λ = 0.1) and the sea's encounter spectrum is broad: at the measured variance the model
    # under-states the wave yaw off its peak, where it competes with the hull's own yaw, so the
    # filter books that part as course error. Inflating its process noise (a margin) covers the
    # flanks; 2 is the benchmark's measured optimum region (docs/steering-benchmark.md).
    wave_yaw_margin: float = 1.0
    wave_adaptation_time: float = 60.0
    wave_frequency_limits: tuple[float, float] = (0.3, 4.0)                      # rad/s
    wave_yaw_std_limits: tuple[float, float] = (math.radians(0.1), math.radians(20.0))  # rad

    # Initial uncertainty (the first HEADING reading sets ψ; everything else starts at 0).
    initial_heading_std: float = math.radians(10.0)       # rad
    initial_rate_std: float = math.radians(2.0)           # rad/s
    initial_disturbance_std: float = math.radians(10.0)   # rad (equivalent rudder)
    initial_gyro_bias_std: float = math.radians(1.0)      # rad/s
    initial_gyro_bias: float = 0.0                        # rad/s; a learned bias from the last run

    def __post_init__(self) -> None:
        positive = (
            "heading_std", "rate_std", "rudder_std", "wave_frequency", "wave_damping", "wave_yaw_std",
            "initial_heading_std", "initial_rate_std", "initial_disturbance_std", "initial_gyro_bias_std",
        )
        for name in positive:
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"EstimatorSettings.{name} must be positive and finite, got {value!r}")
        for name in ("gate", "soft_gate", "max_prediction_gap", "max_reading_age"):  # math.inf switches them off
            value = getattr(self, name)
            if not value > 0.0:
                raise ValueError(f"EstimatorSettings.{name} must be positive (inf: off), got {value!r}")
        for name in ("drift_time", "drift_sigmas", "drift_steady_rate"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"EstimatorSettings.{name} must be positive and finite, got {value!r}")
        if not (math.isfinite(self.drift_floor) and self.drift_floor >= 0.0):
            raise ValueError(f"EstimatorSettings.drift_floor must be >= 0 (0: off) and finite, got {self.drift_floor!r}")
        if len({source for source, _ in self.drift_card_lags}) != len(self.drift_card_lags):
            raise ValueError(f"EstimatorSettings.drift_card_lags lists a source twice: {self.drift_card_lags!r}")
        for source, lag in self.drift_card_lags:
            if not (math.isfinite(lag) and lag > 0.0):
                raise ValueError(f"EstimatorSettings.drift_card_lags: {source}'s lag must be a finite number > 0 s, "
                                 f"got {lag!r}")
        for name in ("yaw_accel_noise", "disturbance_noise", "gyro_bias_noise"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"EstimatorSettings.{name} must be >= 0 and finite, got {value!r}")
        if self.noise_adaptation_readings < 0 or not self.max_noise_scale >= 1.0:
            raise ValueError("EstimatorSettings.noise_adaptation_readings must be >= 0 and max_noise_scale >= 1, "
                             f"got {self.noise_adaptation_readings!r}, {self.max_noise_scale!r}")
        for name in ("wave_frequency_limits", "wave_yaw_std_limits"):
            low, high = getattr(self, name)
            if not 0.0 < low <= high < math.inf:
                raise ValueError(f"EstimatorSettings.{name} must be (low, high) with 0 < low <= high, "
                                 f"got {(low, high)!r}")
        if not (math.isfinite(self.wave_yaw_margin) and self.wave_yaw_margin > 0.0):
            raise ValueError(f"EstimatorSettings.wave_yaw_margin must be > 0, got {self.wave_yaw_margin!r}")
        if not (math.isfinite(self.wave_adaptation_time) and self.wave_adaptation_time > 0.0):
            raise ValueError(f"EstimatorSettings.wave_adaptation_time must be > 0, got {self.wave_adaptation_time!r}")
        if not self.soft_gate <= self.gate:
            raise ValueError(f"EstimatorSettings.soft_gate ({self.soft_gate!r}) must be at most gate ({self.gate!r})")
        if self.reacquire_after < 1:
            raise ValueError(f"EstimatorSettings.reacquire_after must be >= 1, got {self.reacquire_after!r}")

    @property
    def wave_gain(self) -> float:
        """K_w such that the stationary std of ψ_w is wave_yaw_std (var = K_w²/(4λω0³))."""
        return 2.0 * self.wave_yaw_std * math.sqrt(self.wave_damping * self.wave_frequency**3)
