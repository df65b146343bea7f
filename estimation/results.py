"""What the estimator hands back: the outcome of one reading and the state estimate."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class UpdateResult:
    """What became of one reading. innovation/nis are None when nothing was compared
    (rudder input, the initialising heading, a rate before initialisation, a non-finite value)."""

    accepted: bool
    innovation: float | None  # z − H·x̂ (rad or rad/s; heading wrapped into (−π, π])
    nis: float | None         # y²/S, chi-square with 1 dof when the filter is consistent
    reacquired: bool = False  # taken ungated after reacquire_after consecutive rejects


@dataclass(frozen=True, slots=True)
class HeadingEstimate:
    """The estimate at `time`. Variances are the filter's, in SI units squared."""

    time: float
    heading: float            # low-frequency ψ̂ in [0, 2π)
    rate: float               # low-frequency r̂, rad/s
    rate_rate: float          # ṙ̂ = (K·(δ + δ̂_d) − n1·r̂)/T, rad/s²
    gyro_bias: float          # rad/s
    wave_yaw: float | None    # ψ̂_w, rad; None without the wave filter
    heading_var: float
    rate_var: float
    rate_rate_var: float
    disturbance_rudder: float = 0.0  # δ̂_d, rad of equivalent rudder (d = K·δ_d)
    wave_rate: float | None = None   # ψ̂̇_w, rad/s
    wave_yaw_std: float | None = None  # σ_w of the wave model in use (learned or configured), rad
    gyro_bias_var: float | None = None  # (rad/s)², the filter's variance of gyro_bias
