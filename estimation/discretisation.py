"""State layout, continuous model and its exact discretisation, cached per time step.

State x = [ψ_lf, r, δ_d, b] (+ [ψ_w, ψ̇_w] with the wave filter):

    ψ̇_lf = r
    ṙ    = (K·(δ + δ_d) − n1·r)/T + w_r       (Nomoto, d = K·δ_d)
    δ̇_d  = w_d                                 (disturbance in equivalent rudder, random walk)
    ḃ    = w_b                                 (rate-gyro bias, random walk)
    ψ̈_w  = −ω0²·ψ_w − 2λω0·ψ̇_w + K_w·w         (Fossen's linear wave yaw)

δ is the measured rudder angle, a known input held between readings (zero-order hold).
Measurements: heading = ψ_lf + ψ_w, rate gyro = r + ψ̇_w + b.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from filterpy.common import van_loan_discretization
from scipy.linalg import expm

from .model import EstimatorSettings, NomotoModel
from .readings import Measures

PSI, RATE, DIST, BIAS, WAVE, WAVE_RATE = range(6)

# Cache keys round dt to a nanosecond so that float jitter in timestamps still hits.
_DT_KEY_SCALE = 1e9
_CACHE_SIZE = 256
_DELAYED_CACHE_SIZE = 4096  # (measures, age in ms) rows: a few floats each; ages up to a few s


@dataclass(frozen=True, slots=True)
class DiscreteStep:
    """x_{k+1} = F·x_k + G·δ_k + w_k,  cov(w_k) = Q."""

    dt: float
    F: np.ndarray
    FT: np.ndarray  # F transposed, contiguous, for P ← F·P·Fᵀ
    G: np.ndarray   # (n,) input column for the rudder angle
    Q: np.ndarray


DelayedRow = tuple[np.ndarray, float, np.ndarray]  # (h, h·G, Q·hᵀ) of a reading older than the state


def state_size(settings: EstimatorSettings) -> int:
    return 6 if settings.wave_filter else 4


def measurement_indices(measures: Measures, settings: EstimatorSettings) -> tuple[int, ...]:
    """The states whose sum a measurement observes (H is a 0/1 row)."""
    if measures is Measures.HEADING:
        return (PSI, WAVE) if settings.wave_filter else (PSI,)
    if measures is Measures.RATE:
        return (RATE, BIAS, WAVE_RATE) if settings.wave_filter else (RATE, BIAS)
    raise ValueError(f"{measures!r} is an input, not a measurement of the state")


def measurement_row(measures: Measures, settings: EstimatorSettings) -> np.ndarray:
    """H as a (1, n) matrix, for the filterpy reference."""
    row = np.zeros((1, state_size(settings)))
    row[0, list(measurement_indices(measures, settings))] = 1.0
    return row


def continuous_model(
    model: NomotoModel, settings: EstimatorSettings
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A (n×n), B (n×1, rudder input) and the noise gain L (n×m, unit-intensity noises)."""
    n = state_size(settings)
    a = np.zeros((n, n))
    a[PSI, RATE] = 1.0
    a[RATE, RATE] = -model.n1 / model.T
    a[RATE, DIST] = model.K / model.T
    b = np.zeros((n, 1))
    b[RATE, 0] = model.K / model.T
    noise = [(RATE, settings.yaw_accel_noise), (DIST, settings.disturbance_noise),
             (BIAS, settings.gyro_bias_noise)]
    if settings.wave_filter:
        w0, lam = settings.wave_frequency, settings.wave_damping
        a[WAVE, WAVE_RATE] = 1.0
        a[WAVE_RATE, WAVE] = -w0 * w0
        a[WAVE_RATE, WAVE_RATE] = -2.0 * lam * w0
        noise.append((WAVE_RATE, settings.wave_gain**2))
    gain = np.zeros((n, len(noise)))
    for column, (state, psd) in enumerate(noise):
        gain[state, column] = math.sqrt(psd)
    return a, b, gain


def discretise(a: np.ndarray, b: np.ndarray, gain: np.ndarray, dt: float) -> DiscreteStep:
    """Exact ZOH discretisation: expm of the input-augmented A, and Van Loan for Q."""
    n = a.shape[0]
    augmented = np.zeros((n + 1, n + 1))
    augmented[:n, :n] = a
    augmented[:n, n:] = b
    phi = expm(augmented * dt)
    f = np.ascontiguousarray(phi[:n, :n])
    _, q = van_loan_discretization(a, gain, dt)
    q = 0.5 * (q + q.T)  # Van Loan's product is symmetric only to round-off
    return DiscreteStep(dt=dt, F=f, FT=np.ascontiguousarray(f.T), G=phi[:n, n].copy(), Q=q)


class DiscreteModel:
    """Discretised model for any dt, cached (a bounded FIFO) because dt values repeat.

    A retune of σ_w alone (`retuned`) discretises nothing: the wave states are uncoupled from
    the low-frequency ones and σ_w enters only through the wave noise's intensity K_w², so F, G
    and the low-frequency part of Q stay and the wave block of Q (and of Q·hᵀ) scales by
    (K_w'/K_w)². The retuned model shares the exact, once-computed steps (`_Discretised`) and
    rescales each on its first use, a few µs instead of an expm on the control tick."""

    def __init__(self, model: NomotoModel, settings: EstimatorSettings,
                 _shared: _Discretised | None = None) -> None:
        self._shared = _shared if _shared is not None else _Discretised(model, settings)
        self.a, self.b = self._shared.a, self._shared.b
        self._wave_scale = 1.0  # K_w² of these settings over the shared steps' K_w²
        self.gain = self._shared.gain
        if settings.wave_filter and _shared is not None:
            self._wave_scale = (settings.wave_gain / self._shared.wave_gain) ** 2
            self.gain = self._shared.gain.copy()
            self.gain[WAVE_RATE, -1] = settings.wave_gain
        self._cache: dict[int, DiscreteStep] = {}
        self._delayed: dict[tuple[Measures, int], DelayedRow] = {}

    def retuned(self, settings: EstimatorSettings) -> DiscreteModel:
        """The model for new settings that differ from these in σ_w only (else a fresh one)."""
        if replace(settings, wave_yaw_std=self._shared.settings.wave_yaw_std) == self._shared.settings:
            return DiscreteModel(self._shared.model, settings, _shared=self._shared)
        return DiscreteModel(self._shared.model, settings)

    def step(self, dt: float) -> DiscreteStep:
        key = int(round(dt * _DT_KEY_SCALE))
        step = self._cache.get(key)
        if step is None:
            if len(self._cache) >= _CACHE_SIZE:
                del self._cache[next(iter(self._cache))]
            step = self._scaled(self._shared.step(key))
            self._cache[key] = step
        return step

    def delayed_row(self, measures: Measures, age: float) -> DelayedRow:
        """h, h·G and h·Q·hᵀ for a reading `age` s older than the state: x(t − age) =
        F⁻¹·(x(t) − G·δ − w), so the reading predicts h·x(t) − (h·G)·δ with h = H·F⁻¹ =
        H·expm(−A·age), plus the noise −h·w of the interval. Its variance h·Q·hᵀ is added to R
        (conservative: the correlation of w with x(t) is ignored, which only de-weights the
        reading; subtracting it instead, exact only without updates inside the interval, made
        the bench's lag cells unstable). Without it a 1 s-old heading counted as exact news of
        the present wave and disturbance states: bench lag cells, 3 seeds, J −6 to −14 % and
        rudder travel −15 to −35 % for every law."""
        key = (measures, int(round(age * _DT_KEY_SCALE)))
        row = self._delayed.get(key)
        if row is None:
            if len(self._delayed) >= _DELAYED_CACHE_SIZE:
                del self._delayed[next(iter(self._delayed))]
            h, h_input, q_h = self._shared.delayed_row(key)
            if self._wave_scale != 1.0:
                q_h = q_h.copy()
                q_h[WAVE:] *= self._wave_scale
            row = (h, h_input, q_h)
            self._delayed[key] = row
        return row

    def _scaled(self, step: DiscreteStep) -> DiscreteStep:
        if self._wave_scale == 1.0:
            return step
        q = step.Q.copy()
        q[WAVE:, WAVE:] *= self._wave_scale  # the only block the wave noise reaches
        return DiscreteStep(dt=step.dt, F=step.F, FT=step.FT, G=step.G, Q=q)


class _Discretised:
    """The exact discretisations of one continuous model, keyed by dt in ns (bounded FIFOs)."""

    def __init__(self, model: NomotoModel, settings: EstimatorSettings) -> None:
        self.model, self.settings = model, settings
        self.a, self.b, self.gain = continuous_model(model, settings)
        self.wave_gain = settings.wave_gain if settings.wave_filter else 0.0
        self._steps: dict[int, DiscreteStep] = {}
        self._delayed: dict[tuple[Measures, int], DelayedRow] = {}

    def step(self, key: int) -> DiscreteStep:
        step = self._steps.get(key)
        if step is None:
            if len(self._steps) >= _CACHE_SIZE:
                del self._steps[next(iter(self._steps))]
            step = discretise(self.a, self.b, self.gain, key / _DT_KEY_SCALE)
            self._steps[key] = step
        return step

    def delayed_row(self, key: tuple[Measures, int]) -> DelayedRow:
        row = self._delayed.get(key)
        if row is None:
            if len(self._delayed) >= _DELAYED_CACHE_SIZE:
                del self._delayed[next(iter(self._delayed))]
            measures, age = key[0], key[1] / _DT_KEY_SCALE
            h = measurement_row(measures, self.settings)[0] @ expm(-self.a * age)
            # Straight from discretise, not through step(): ages jitter over many 1 ms values and
            # must not push the tick intervals (discretised at start-up) out of their cache.
            step = self._steps.get(key[1]) or discretise(self.a, self.b, self.gain, age)
            row = (h, float(h @ step.G), step.Q @ h)
            self._delayed[key] = row
        return row


def stationary_wave_covariance(settings: EstimatorSettings) -> tuple[float, float]:
    """Stationary variances of ψ_w and ψ̇_w (they are uncorrelated) for the wave model."""
    var = settings.wave_yaw_std**2
    return var, var * settings.wave_frequency**2
