"""Measurement-noise adaptation by covariance matching, one source at a time.

A filter whose model explains the data has E[y²] = H·P·Hᵀ + R. When the data carry motion the
model cannot follow (a broad wave spectrum on a short, fast hull, a wave filter tuned to the
wrong frequency, an unmodelled sensor lag), y² runs far above S, the gate starts rejecting
normal readings and the filter, starved, diverges. Matching R to the innovations (Mehra 1972;
the Sage–Husa estimator) treats what the model cannot explain as noise instead: the estimate
leans on the model, stays consistent and does not chase it. R is only ever raised above the
configured value (scale ≥ 1), and each y² is capped at the soft gate (the NIS above which the
estimator bounds a reading's pull) so that a spike cannot raise it.
"""

from __future__ import annotations

import math


class NoiseScale:
    """Exponential averages of y² and H·P·Hᵀ over about `readings` readings → R's scale."""

    __slots__ = ("_alpha", "_max_scale", "_gate", "_innovation_sq", "_predicted", "scale")

    def __init__(self, readings: int, max_scale: float, gate: float) -> None:
        self._alpha = 1.0 / readings
        self._max_scale = max_scale
        self._gate = gate
        self._innovation_sq: float | None = None
        self._predicted = 0.0
        self.scale = 1.0

    def observe(self, innovation: float, predicted: float, nominal_var: float, s: float) -> None:
        """One innovation y with S = predicted + scale·nominal_var (= s)."""
        y2 = min(innovation * innovation, self._gate * s)
        if self._innovation_sq is None:  # start from a consistent filter
            self._innovation_sq, self._predicted = s, predicted
            return
        a = self._alpha
        self._innovation_sq += a * (y2 - self._innovation_sq)
        self._predicted += a * (predicted - self._predicted)
        matched = (self._innovation_sq - self._predicted) / nominal_var
        self.scale = min(self._max_scale, max(1.0, matched))

    def restart(self, scale: float) -> None:
        """Set the scale and start the averages over from a filter consistent with it."""
        self.scale = min(self._max_scale, max(1.0, scale))
        self._innovation_sq = None


class WaveTracker:
    """Online estimate of the wave model's ω0 and σ_w from what the low-frequency model leaves.

    e_h = compass − ψ̂_lf ≈ ψ_w + noise and e_r = gyro − r̂ − b̂ ≈ ψ̇_w + noise. After a slow
    high-pass (their mean over ~`mean_time` s is the low-frequency model's own error), their
    variances give σ_w² ≈ var(e_h) − R_h and ω0² ≈ (var(e_r) − R_r)/(var(e_h) − R_h), the
    mean-square frequency of the wave yaw. With the model tuned to the wrong ω0 the residuals
    still carry the wave yaw (the model cannot absorb it), so the estimate moves towards the
    true frequency. ω0 is only estimated while the wave yaw stands clear of the compass noise.
With track_frequency False only σ_w is estimated (from the compass residual alone), as
yaw_margin × its RMS: the mean-square frequency lies above a broad spectrum's peak, the RMS
does not depend on the spectrum's shape.
    """

    __slots__ = ("_mean_time", "_var_time", "_heading", "_rate", "frequency", "yaw_std",
                 "_limits", "_std_limits", "_track_frequency", "_yaw_margin")

    def __init__(self, frequency: float, yaw_std: float, time_constant: float,
                 frequency_limits: tuple[float, float], std_limits: tuple[float, float],
                 track_frequency: bool = True, yaw_margin: float = 1.0) -> None:
        self._mean_time = 0.3 * time_constant
        self._var_time = time_constant
        self._heading = _Moments()
        self._rate = _Moments()
        self.frequency = frequency
        self.yaw_std = yaw_std
        self._limits = frequency_limits
        self._std_limits = std_limits
        # False: σ_w only, ω0 stays where it was configured (see EstimatorSettings).
        self._track_frequency = track_frequency
        # σ_w = yaw_margin × the measured RMS (EstimatorSettings.wave_yaw_margin says why).
        self._yaw_margin = yaw_margin

    def heading_residual(self, residual: float, time: float) -> None:
        self._heading.add(residual, time, self._mean_time, self._var_time)

    def rate_residual(self, residual: float, time: float) -> None:
        self._rate.add(residual, time, self._mean_time, self._var_time)

    def forget(self) -> None:
        """Drop the averages (keep ω0 and σ_w)."""
        self._heading = _Moments()
        self._rate = _Moments()

    def retune(self, heading_var: float, rate_var: float) -> bool:
        """Update ω0 and σ_w from the moments (R_h = heading_var, R_r = rate_var); True if changed."""
        if self._heading.count < 100 or (self._track_frequency and self._rate.count < 100):
            return False
        wave_var = self._heading.var - heading_var
        wave_rate_var = self._rate.var - rate_var
        low, high = self._std_limits
        std = min(high, max(low, self._yaw_margin * math.sqrt(max(wave_var, 0.0))))
        frequency = self.frequency
        if self._track_frequency and wave_var > 4.0 * heading_var and wave_rate_var > 0.0:
            frequency = min(self._limits[1], max(self._limits[0], math.sqrt(wave_rate_var / wave_var)))
        changed = (abs(frequency - self.frequency) > 0.05 * self.frequency
                   or abs(std - self.yaw_std) > 0.1 * self.yaw_std)
        if changed:
            self.frequency, self.yaw_std = frequency, std
        return changed


class _Moments:
    """Exponentially weighted (in time) mean, and variance about that mean, of one residual.

    Both are bias-corrected for their start from nothing (divided by the weight gathered so far,
    1 − e^(−t/τ) for regular readings, as in Adam's moment estimates): otherwise the variance
    reads low by that factor for its first τ seconds, and a mean that starts at the first
    residual (one wave sample) reads that sample as offset for its first τ_mean."""

    __slots__ = ("count", "_time", "_mean_sum", "_mean_weight", "_var_sum", "_var_weight")

    def __init__(self) -> None:
        self.count = 0
        self._time = 0.0
        self._mean_sum = self._mean_weight = 0.0
        self._var_sum = self._var_weight = 0.0

    @property
    def mean(self) -> float:
        return self._mean_sum / self._mean_weight if self._mean_weight > 0.0 else 0.0

    @property
    def var(self) -> float:
        return self._var_sum / self._var_weight if self._var_weight > 0.0 else 0.0

    def add(self, value: float, time: float, mean_time: float, var_time: float) -> None:
        # The first reading gets the weight of one nominal step (0.1 s), not none.
        dt = 0.1 if self.count == 0 else max(0.0, time - self._time)
        self._time = max(self._time, time) if self.count else time
        self.count += 1
        a = min(1.0, dt / mean_time)
        self._mean_sum += a * (value - self._mean_sum)
        self._mean_weight += a * (1.0 - self._mean_weight)
        deviation = value - self.mean
        if self.count > 50:  # a spike must not pass for wave yaw
            limit = 4.0 * math.sqrt(self.var)
            deviation = min(limit, max(-limit, deviation))
        a = min(1.0, dt / var_time)
        self._var_sum += a * (deviation * deviation - self._var_sum)
        self._var_weight += a * (1.0 - self._var_weight)
