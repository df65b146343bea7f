"""The heading estimator: α, α' and α'' for Minorsky's controller from multi-rate sensors.

Model (equations in `discretisation`): states [ψ_lf, r, δ_d, b] plus [ψ_w, ψ̇_w] with the wave
filter. There is no ṙ state: ṙ is *computed* from the Nomoto model, ṙ̂ = (K·(δ + δ̂_d) − n1·r̂)/T,
with δ the latest measured rudder angle and δ_d a slowly varying disturbance (a random walk, in
equivalent rudder, comparable with the simulator's `disturbance_rudder`). So α'' follows a rudder
step at once and is never differentiated noise; an explicit ṙ state driven by random-walk noise
would cost a state and its estimate would be a filtered derivative of the gyro. rate_rate_var is
c·P·cᵀ + (K/T·σ_δ)² for that linear function (the white yaw-acceleration noise is not in it).
The wave states take the wave-frequency yaw out of ψ_lf and r, so normal yaw does not drive the
rudder: the compass sees ψ_lf + ψ_w, the rate gyro r + ψ̇_w + b (one bias: one rate gyro).

Updates are sequential and scalar, each at its reading's own time (Reading.time is when it was
valid): a reading older than the state (latency, or a fresher reading went first) is compared
with the retrodicted state, H·F(age)⁻¹, up to `max_reading_age`. Heading innovations are wrapped
into (−π, π]. NIS = y²/S above `gate` is rejected and counted in `rejected[source]`; above
`soft_gate` (and up to `gate`) the reading is used with its variance raised so that its NIS is
`soft_gate` — its pull on the state is bounded — and counted in `downweighted[source]`. With
`one_gate` set (the daemon sets it while two compasses could refute each other) the soft gate is
the gate for every source, as before the soft zone existed. After
`reacquire_after` consecutive rejects from one source, if no other source of the same quantity
was accepted meanwhile, the covariance of what it observes (ψ_lf and the wave states for a
compass, b for a rate gyro) is reset to its initial value and that reading is taken ungated
(`reacquired[source]`); with a healthy second source the odd one stays rejected, and so it does
while another source is rejected by less than WITNESS_RATIO of its innovation (a witness a few
degrees off by deviation still backs the estimate against a 30° jump). Each source's
R is raised by covariance matching when the model cannot explain its readings (`noise_scales`),
and ω0 and σ_w of the wave model, or σ_w alone (`wave_frequency_adaptation` False, the daemon's
default), can track the sea (`wave_adaptation`); see `adaptation`.

The numerical fast path is in `kernel` (hand-written numpy); `reference` swaps in filterpy's
KalmanFilter and the tests compare the two.
"""

from __future__ import annotations

import logging
import math
from collections import deque
from dataclasses import dataclass, replace

import numpy as np

from .adaptation import NoiseScale, WaveTracker
from .bias_drift import CONFIRM_SHARE, HeadingDrift, holding_a_course
from .angles import TWO_PI, wrap_2pi
from .discretisation import (
    BIAS, DIST, PSI, RATE, WAVE, WAVE_RATE, DelayedRow, DiscreteModel, DiscreteStep, measurement_indices,
    stationary_wave_covariance, state_size,
)
from .kernel import KalmanKernel
from .model import EstimatorSettings, NomotoModel
from .readings import Measures, Reading
from .results import HeadingEstimate, UpdateResult

logger = logging.getLogger(__name__)
WITNESS_RATIO = 1.0 / 3.0   # a witness rejected by less than this share of the jump's innovation blocks re-acquisition
RAMP_PER_CORRECTION = 2.0   # a drift's innovation ramps at no more than this × the gyro's excess turn
CARD_CONFIRM_LAGS = 2.0     # a card's verdict is given again this many of its τ later (HeadingDrift.arm)


_INPUT_RESULT = UpdateResult(accepted=True, innovation=None, nis=None)
_NOT_USED = UpdateResult(accepted=False, innovation=None, nis=None)


@dataclass(frozen=True, slots=True)
class BiasDrift:
    """A drift found (`HeadingEstimator.drift_found`): at `time`, from a compass's innovations that
    began to ramp about `since`; the gyro's bias was moved by `correction` (rad/s) and re-learned."""

    time: float
    since: float
    correction: float


@dataclass(frozen=True, slots=True)
class EstimatorCheckpoint:
    """The filter's state at `time` (copies), to go back to: `HeadingEstimator.restore`."""

    time: float
    state: np.ndarray
    covariance: np.ndarray
    rudder: float | None
    rudder_var: float
    generation: int   # HeadingEstimator.generation: a checkpoint from before a re-initialisation is not this state's
    reject_runs: dict[str, tuple[int, float]]
    last_accepted: dict[Measures, dict[str, float]]
    last_rejected: dict[Measures, dict[str, tuple[float, float]]]


class HeadingEstimator(KalmanKernel):
    """Kalman filter on a Nomoto model with rate-gyro bias and optional wave states."""

    def __init__(self, model: NomotoModel, settings: EstimatorSettings | None = None) -> None:
        self.model = model
        self.settings = settings if settings is not None else EstimatorSettings()
        self._discrete = DiscreteModel(model, self.settings)
        self._indices = {m: measurement_indices(m, self.settings) for m in (Measures.HEADING, Measures.RATE)}
        self._default_var = {Measures.HEADING: self.settings.heading_std**2,
                             Measures.RATE: self.settings.rate_std**2}
        self._x: np.ndarray | None = None
        self._P: np.ndarray | None = None
        self._pht: np.ndarray | None = None  # P·Hᵀ of the last innovation, reused by the correction
        self._time: float | None = None
        self._since_symmetrised = 0
        self._rudder: float | None = None
        self._rudder_var = self.settings.rudder_std**2
        self.rejected: dict[str, int] = {}
        self.generation = 0  # initialisations so far (a state dropped after a long gap starts a new one)
        self.downweighted: dict[str, int] = {}
        # Every reading past the soft gate rejected (no soft zone); set by the daemon, see above.
        self.one_gate = False
        self.reacquired: dict[str, int] = {}
        self._reject_run: dict[str, tuple[int, float]] = {}  # source → (consecutive rejects, since)
        self._last_accepted: dict[Measures, dict[str, float]] = {Measures.HEADING: {}, Measures.RATE: {}}
        # Per source, its latest rejected reading: (time, |innovation|) — a witness's, for re-acquisition.
        self._last_rejected: dict[Measures, dict[str, tuple[float, float]]] = {Measures.HEADING: {}, Measures.RATE: {}}
        # (source, bound rad): the new steering source, whose next reading past the gate but within
        # the bound is taken as the reference (`take_next`); None: none pending.
        self._take_next: tuple[str, float] | None = None
        self._noise: dict[str, NoiseScale] = {}
        self._drift: dict[str, HeadingDrift] = {}
        # (time, rad/s) over HeadingDrift.SLOPE_S and the oldest reading age: a back-dated heading's slope
        # is compared with the gyro over the same interval
        self._gyro_readings: deque[tuple[float, float, tuple[float, ...]]] = deque()
        # With each, the gyro's rate through each card's lag (EstimatorSettings.drift_card_lags), and
        # that lag's state: (its first reading's time, its latest's, the lagged rates); None: not begun.
        self._card_index: dict[str, int] = {source: i for i, (source, _) in enumerate(self.settings.drift_card_lags)}
        self._gyro_lag: tuple[float, float, tuple[float, ...]] | None = None
        self._shortest_card_lag = min((tau for _, tau in self.settings.drift_card_lags), default=math.inf)
        self._card_lag_gains: tuple[float, tuple[float, ...]] | None = None   # (dt, 1 − e^(−dt/τ) per card)
        self.bias_relearned: dict[str, int] = {}
        self.drift_found: BiasDrift | None = None  # the latest (the daemon takes the estimate back to its `since`)
        self._waves: WaveTracker | None = None
        if self.settings.wave_filter and self.settings.wave_adaptation:
            s = self.settings
            self._waves = WaveTracker(s.wave_frequency, s.wave_yaw_std, s.wave_adaptation_time,
                                      s.wave_frequency_limits, s.wave_yaw_std_limits,
                                      track_frequency=s.wave_frequency_adaptation, yaw_margin=s.wave_yaw_margin)
        self._nominal_var = dict(self._default_var)  # of the latest reading of each kind
        self._waves_from = 0.0   # residuals are fed from then on (a while after a (re)start)
        self._next_retune = 0.0

    # ------------------------------------------------------------------ public API

    @property
    def time(self) -> float | None:
        return self._time

    @property
    def state(self) -> np.ndarray | None:
        """A copy of x̂ (layout in `discretisation`); None until initialised."""
        return None if self._x is None else self._x.copy()

    @property
    def covariance(self) -> np.ndarray | None:
        return None if self._P is None else self._P.copy()

    def predict(self, time: float) -> None:
        """Advance to `time`; an equal or earlier time, or no state yet, is a no-op.

        A step longer than settings.max_prediction_gap (a clock jump, a long outage) drops the
        state instead: estimate() is None until the next HEADING reading re-initialises."""
        if self._time is None or time <= self._time:
            return
        dt = time - self._time
        if dt > self.settings.max_prediction_gap:
            logger.warning("heading estimator: %.1f s without an update (limit %.1f s), state dropped",
                           dt, self.settings.max_prediction_gap)
            self._x = self._P = self._pht = self._time = None
            self._reject_run.clear()
            self._take_next = None
            return
        self._propagate(self._discrete.step(dt))
        self._time = time

    def checkpoint(self) -> EstimatorCheckpoint | None:
        """The state as it is now (None before initialisation). Learned noise and sea are not in it."""
        if self._x is None or self._P is None or self._time is None:
            return None
        return EstimatorCheckpoint(self._time, self._x.copy(), self._P.copy(), self._rudder, self._rudder_var,
                                   self.generation, dict(self._reject_run),
                                   {m: dict(d) for m, d in self._last_accepted.items()},
                                   {m: dict(d) for m, d in self._last_rejected.items()})

    def doubt_bias(self) -> None:
        """The rate gyro is back after it was dropped: what its bias is now is not known (a gyro that
        was dropped for disagreeing may have been right but for a step in its bias). Its covariance
        goes back to the start-up value, so the compass teaches it before the gyro can pull ψ̂."""
        if self._P is not None:
            self._reset_covariance(BIAS, max(self._P.item(BIAS, BIAS), self.settings.initial_gyro_bias_std**2))

    def correct_bias(self, correction: float) -> None:
        """Move the gyro's bias estimate by `correction` (rad/s) and make its variance at least that
        correction's square, so the readings that follow can still move it (a drift found, replayed)."""
        if self._x is None or self._P is None:
            return
        self._x[BIAS] += correction
        self._P[BIAS, BIAS] = max(self._P.item(BIAS, BIAS), min(self.settings.initial_gyro_bias_std**2,
                                                               (0.5 * correction) ** 2))

    def restore(self, checkpoint: EstimatorCheckpoint) -> None:
        """Go back to a checkpoint's state; readings since must be given again (`update(..., learn=False)`)."""
        self._x, self._P = checkpoint.state.copy(), checkpoint.covariance.copy()
        self._time, self._pht = checkpoint.time, None
        self._rudder, self._rudder_var = checkpoint.rudder, checkpoint.rudder_var
        self._reject_run = dict(checkpoint.reject_runs)
        self._last_accepted = {m: dict(d) for m, d in checkpoint.last_accepted.items()}
        self._last_rejected = {m: dict(d) for m, d in checkpoint.last_rejected.items()}
        for drift in self._drift.values():  # the means since the checkpoint are not this state's; the RMS is the compass's
            drift.forget(spread=False)
        self._gyro_readings.clear()  # given again by the replay
        self._gyro_lag = None

    def update(self, reading: Reading, *, learn: bool = True) -> UpdateResult:
        """Predict to reading.time, then use the reading (see the module docstring).

        learn=False: a reading given again after `restore` — the noise and wave adaptation have
        already learned from it, and the counts (`rejected`, `downweighted`, `reacquired`) have it."""
        measures = reading.measures
        value = reading.value
        if not math.isfinite(value):
            self._count(self.rejected, reading.source, learn)
            return _NOT_USED
        if measures is Measures.RUDDER_ANGLE:
            self.predict(reading.time)  # the old δ held until now
            self._rudder = value
            self._rudder_var = self.settings.rudder_std**2 if reading.std is None else reading.std**2
            return _INPUT_RESULT
        self.predict(reading.time)  # may drop the state after a long gap
        if self._x is None:
            if measures is Measures.HEADING:
                self._initialise(reading)
                return _INPUT_RESULT
            return _NOT_USED
        source = reading.source
        row = None
        age = self._time - reading.time
        if age > 0.0:  # older than the state (latency, or another source went first): retrodict
            if age > self.settings.max_reading_age:
                self._count(self.rejected, source, learn)
                return _NOT_USED
            row = self._discrete.delayed_row(measures, age)
        var = self._default_var[measures] if reading.std is None else reading.std * reading.std
        run = self._reject_run.get(source)
        take = self._take_next
        if take is not None and measures is Measures.HEADING and source == take[0]:
            self._take_next = None
            noise = self._noise_scale(source)
            y, s = self._innovation(measures, value, var if noise is None else var * noise.scale, row)
            if y * y / s > (self.settings.soft_gate if self.one_gate else self.settings.gate) and abs(y) <= take[1]:
                return self._reacquire(measures, source, value, var, row, 0, learn)
        if run is not None and run[0] >= self.settings.reacquire_after:
            if not (self._other_source_accepted(measures, source, run[1])
                    or self._nearer_witness(measures, source, run[1])):
                return self._reacquire(measures, source, value, var, row, run[0], learn)
        noise = self._noise_scale(source)
        nominal = var
        if noise is not None:
            var = nominal * noise.scale
        y, s = self._innovation(measures, value, var, row)
        if noise is not None and learn:
            noise.observe(y, s - var, nominal, s)
        nis = y * y / s
        if measures is Measures.RATE and self.settings.drift_floor > 0.0:
            readings = self._gyro_readings
            readings.append((reading.time, value, self._lag_gyro(reading.time, value)))
            while reading.time - readings[0][0] > HeadingDrift.SLOPE_S + self.settings.max_reading_age:
                readings.popleft()
        if nis > (self.settings.soft_gate if self.one_gate else self.settings.gate):
            if measures is Measures.HEADING and learn and self.settings.drift_floor > 0.0:
                # A drift's innovations ramp on past the gate; the monitor clips them (a jump's too).
                self._watch_drift(source, reading.time, value, y)
            self._count(self.rejected, source, learn)
            self._reject_run[source] = (1, self._time) if run is None else (run[0] + 1, run[1])
            self._last_rejected[measures][source] = (self._time, abs(y))
            logger.debug("%s: %s rejected, innovation %.4g, NIS %.3g", source, measures.value, y, nis)
            return UpdateResult(accepted=False, innovation=y, nis=nis)
        downweighted = nis > self.settings.soft_gate
        if downweighted:
            # R raised so that S = y²/soft_gate: the pull, √soft_gate·σ at the soft gate, falls as 1/y
            # beyond it (a constant Huber pull measured worse on the fast boat: SS6 J 0.96 → 1.9).
            self._count(self.downweighted, source, learn)
            raised = y * y / self.settings.soft_gate
            var += raised - s
            s = raised
        if self._waves is not None and self._time >= self._waves_from and learn:
            # The whole residual, also of a down-weighted reading: the tracker must see the sea's tails.
            self._track_waves(measures, y, nominal)
        self._correct(measures, y, s, var)
        self._accepted(measures, source)
        if measures is Measures.HEADING and learn and self.settings.drift_floor > 0.0:
            self._watch_drift(source, reading.time, value, y)
        if downweighted and run is not None:
            # A run that began with a rejected reading goes on while the readings stay past the soft
            # gate: a sensor's jump whose R the noise adaptation has since raised is still a jump, and
            # is re-acquired as before. A seaway's runs begin inside the gate, so they start none.
            self._reject_run[source] = (run[0] + 1, run[1])
        return UpdateResult(accepted=True, innovation=y, nis=nis)

    @property
    def noise_scales(self) -> dict[str, float]:
        """Per source, the factor on R set by noise adaptation (1.0: the configured noise)."""
        return {source: noise.scale for source, noise in self._noise.items()}

    def estimate(self) -> HeadingEstimate | None:
        if self._x is None or self._P is None or self._time is None:
            return None
        x, p, m = self._x, self._P, self.model
        c_rate, c_dist = -m.n1 / m.T, m.K / m.T  # ∂ṙ/∂r, ∂ṙ/∂δ_d (and ∂ṙ/∂δ)
        rudder = 0.0 if self._rudder is None else self._rudder
        rudder_var = 0.0 if self._rudder is None else self._rudder_var
        rate_rate_var = (c_rate * c_rate * p.item(RATE, RATE) + 2.0 * c_rate * c_dist * p.item(RATE, DIST)
                         + c_dist * c_dist * (p.item(DIST, DIST) + rudder_var))
        waves = self.settings.wave_filter
        return HeadingEstimate(
            time=self._time,
            heading=wrap_2pi(x.item(PSI)),
            rate=x.item(RATE),
            rate_rate=c_dist * (rudder + x.item(DIST)) + c_rate * x.item(RATE),
            gyro_bias=x.item(BIAS),
            gyro_bias_var=p.item(BIAS, BIAS),
            wave_yaw=x.item(WAVE) if waves else None,
            heading_var=p.item(PSI, PSI),
            rate_var=p.item(RATE, RATE),
            rate_rate_var=rate_rate_var,
            disturbance_rudder=x.item(DIST),
            wave_rate=x.item(WAVE_RATE) if waves else None,
            wave_yaw_std=(self.settings.wave_yaw_std if self._waves is None else self._waves.yaw_std) if waves else None,
        )

    def discrete_step(self, dt: float) -> DiscreteStep:
        """F, G, Q for a step of dt (cached), e.g. to build a reference filter."""
        return self._discrete.step(dt)

    # ------------------------------------------------------------------ bookkeeping

    def _initialise(self, reading: Reading) -> None:
        s = self.settings
        n = state_size(s)
        x = np.zeros(n)
        x[PSI] = wrap_2pi(reading.value)
        x[BIAS] = s.initial_gyro_bias
        heading_var = s.initial_heading_std**2
        if reading.std is not None:
            heading_var = max(heading_var, reading.std**2)
        diagonal = [heading_var, s.initial_rate_std**2, s.initial_disturbance_std**2, s.initial_gyro_bias_std**2]
        if s.wave_filter:
            diagonal.extend(stationary_wave_covariance(s))
        self._x = x
        self.generation += 1
        self._drift.clear()  # a new state: its innovations start afresh
        self._gyro_readings.clear()
        self._gyro_lag = None
        self._P = np.diag(diagonal)
        self._time = reading.time
        self._accepted(Measures.HEADING, reading.source)
        self._restart_wave_tracking()
        logger.info("heading estimator initialised from %s at %.2f°", reading.source, math.degrees(x[PSI]))

    def _accepted(self, measures: Measures, source: str) -> None:
        self._last_accepted[measures][source] = self._time
        if source in self._reject_run:
            del self._reject_run[source]
        psi = self._x.item(PSI)
        if not 0.0 <= psi < TWO_PI:  # keep ψ bounded; the covariance does not change
            self._x[PSI] = wrap_2pi(psi)

    def _track_waves(self, measures: Measures, y: float, nominal_var: float) -> None:
        """Feed the residual the low-frequency model leaves (accepted readings only); retune the
        wave model every quarter of wave_adaptation_time."""
        time = self._time
        self._nominal_var[measures] = nominal_var
        if measures is Measures.HEADING:
            self._waves.heading_residual(y + self._x.item(WAVE), time)
        elif self.settings.wave_frequency_adaptation:  # σ_w alone needs only the compass
            self._waves.rate_residual(y + self._x.item(WAVE_RATE), time)
        if time < self._next_retune:
            return
        self._next_retune = time + 0.25 * self.settings.wave_adaptation_time
        if self._waves.retune(self._nominal_var[Measures.HEADING], self._nominal_var[Measures.RATE]):
            tuned = replace(self.settings, wave_frequency=self._waves.frequency, wave_yaw_std=self._waves.yaw_std)
            self._discrete = self._discrete.retuned(tuned)
            logger.info("wave model retuned: ω0 %.3f rad/s, σ_w %.2f°", tuned.wave_frequency,
                        math.degrees(tuned.wave_yaw_std))

    def _restart_wave_tracking(self) -> None:
        """After (re)initialisation the residuals are transients, not waves: wait, then start over."""
        if self._waves is not None:
            self._waves.forget()
            # The bias-corrected moments (adaptation._Moments) allow a first retune after ~12 s of
            # residuals: the first minute is when a wrong σ_w costs most (start-up transient).
            self._waves_from = self._time + 0.1 * self.settings.wave_adaptation_time
            self._next_retune = self._waves_from + 0.2 * self.settings.wave_adaptation_time

    @property
    def wave_model(self) -> tuple[float, float] | None:
        """(ω0 rad/s, σ_w rad) in use, as tracked; None without the wave filter."""
        if not self.settings.wave_filter:
            return None
        if self._waves is None:
            return self.settings.wave_frequency, self.settings.wave_yaw_std
        return self._waves.frequency, self._waves.yaw_std

    def _noise_scale(self, source: str) -> NoiseScale | None:
        noise = self._noise.get(source)
        if noise is None and self.settings.noise_adaptation_readings > 0:
            s = self.settings
            noise = self._noise[source] = NoiseScale(s.noise_adaptation_readings, s.max_noise_scale, s.soft_gate)
        return noise

    def _lag_gyro(self, time: float, rate: float) -> tuple[float, ...]:
        """The gyro's rate through each card's lag (exact step of τ·L̇ = r − L, r held since the last)."""
        lags = self.settings.drift_card_lags
        if not lags:
            return ()
        state = self._gyro_lag
        if state is None:
            lagged = tuple(rate for _ in lags)
            self._gyro_lag = (time, time, lagged)
            return lagged
        began, last, previous = state
        dt = max(0.0, time - last)
        if dt > self._shortest_card_lag:   # a gap: start again (and wait 2 τ, `_gyro_turn`)
            self._gyro_lag = None
            return self._lag_gyro(time, rate)
        gains = self._card_lag_gains
        if gains is None or gains[0] != dt:   # the gyro's interval is mostly the same: exp once
            gains = self._card_lag_gains = (dt, tuple(1.0 - math.exp(-dt / tau) for _, tau in lags))
        lagged = tuple(before + gain * (rate - before) for before, gain in zip(previous, gains[1]))
        self._gyro_lag = (began, max(time, last), lagged)
        return lagged

    def _gyro_turn(self, start: float, end: float, card: int | None = None,
                   weights: list[tuple[float, float]] | None = None) -> float | None:
        """The turn the gyro says from `start` to `end` (its mean reading less b̂; rad/s): over the
        compass's own interval, the wave yaw is in both alike. None without readings over half of it.
        `card`: index into EstimatorSettings.drift_card_lags — the gyro's rate through that card's lag,
        as the card turns (None until the lag has run 2 τ before `start`). `weights`: the compass's
        slope's weighting in time (HeadingDrift.turn_weights), the gyro's mean weighed alike."""
        if card is None:
            window = [(time, value) for time, value, _ in self._gyro_readings if start <= time <= end]
        else:
            state = self._gyro_lag
            if state is None or start - state[0] < 2.0 * self.settings.drift_card_lags[card][1]:
                return None
            window = [(time, lagged[card]) for time, _, lagged in self._gyro_readings if start <= time <= end]
        if len(window) < 2 or window[-1][0] - window[0][0] < 0.5 * (end - start):
            return None
        # The readings carry the gyro's bias through the lag, and a constant passes a lag unchanged: b̂ is
        # taken off as it is.
        if weights is None:
            return sum(value for _, value in window) / len(window) - self._x.item(BIAS)
        total = weighted = 0.0
        interval, last = 0, len(weights) - 1
        for (before, rate_before), (after, rate_after) in zip(window, window[1:]):
            middle = 0.5 * (before + after)   # each stretch between two readings, at its middle (trapezoid)
            while interval < last and middle > weights[interval][0]:
                interval += 1
            weight = weights[interval][1] * (after - before)
            total += weight
            weighted += weight * 0.5 * (rate_before + rate_after)
        return None if total <= 0.0 else weighted / total - self._x.item(BIAS)

    def _watch_drift(self, source: str, time: float, value: float, y: float) -> None:
        """A heading source's innovation ramping (on a steady course, or in a turn for a source in
        EstimatorSettings.drift_in_turns): re-learn the gyro's bias (see
        EstimatorSettings.drift_time, bias_drift.HeadingDrift) — if every other heading source read
        lately drifts the same way, and none was gated out meanwhile. Two compasses a few degrees apart
        pull ψ̂ between them: their means are of opposite signs, which is their dispute (the heading
        monitor's), not the gyro's."""
        st = self.settings
        if st.drift_sources is not None and source not in st.drift_sources:
            return
        drift = self._drift.get(source)
        if drift is None:
            drift = self._drift[source] = HeadingDrift(st.drift_time, st.drift_sigmas, st.drift_floor)
        drift.heading(time, value)  # the reading's own time: a back-dated one's slope is of its interval
        # A card's source, a magnetic compass, is noisy: its turn is the slope of its readings, the gyro's
        # weighed alike (from the end readings the noise moved the bias by 0.3–0.6°/s, or hid a step).
        card = self._card_index.get(source)
        compass_rate, window = drift.compass_rate(least_squares=card is not None), drift.compass_window()
        estimated_rate = self._x.item(RATE)
        gyro_turn = None if window is None else \
            self._gyro_turn(*window, card, None if card is None else drift.turn_weights())
        # The compass's turn less the wave yaw the gyro saw over the same interval (the gyro's turn less
        # r̂): its own carries the waves (frigate SS4: ±0.4°/s over 3 s), which, agreeing by chance with
        # a biased r̂, read as a turn and kept restarting the watch (+1°/s found after 21 s, 31° off).
        ship_rate = compass_rate if compass_rate is None or gyro_turn is None else \
            compass_rate - (gyro_turn - estimated_rate)
        if ship_rate is None or (source not in st.drift_in_turns
                                 and not holding_a_course(estimated_rate, ship_rate, st.drift_steady_rate)):
            drift.forget(spread=False)  # a turn: a card's lag (or one nobody configured), not a drift
            return
        noise = self._noise.get(source)
        drift.observe(self._time, y, 1.0 if noise is None else noise.scale)
        if not drift.drifting():
            return
        own = drift.mean(self._time)
        others = {name: other.mean(self._time) for name, other in self._drift.items() if name != source}
        if any(mean is not None and (mean * own <= 0.0 or abs(mean) < WITNESS_RATIO * abs(own))
               for mean in others.values()):
            return
        since = self._time - st.drift_time
        if any(other != source and t >= since for other, (t, _) in self._last_rejected[Measures.HEADING].items()):
            return  # another compass gated out meanwhile: the estimate is disputed, its mean unknown
        if window is None or drift.since is None or window[0] < drift.since:
            # Not before the compass's 3 s window lies wholly after ȳ went past: a compass's step just
            # before would be in its turn (5° in 3 s: a 1.7°/s "excess" of the gyro, of the step's sign).
            return
        # The bias is moved by what the gyro's turn exceeds the compass's by (both over SLOPE_S, the wave
        # yaw in both alike), and its uncertainty made as large as that and the innovation's ramp say —
        # not the start-up value.
        ramp, began = drift.ramp_rate(), drift.since - st.drift_time  # ȳ lags the ramp by its averaging time
        correction = 0.0 if gyro_turn is None else gyro_turn - compass_rate
        # The gyro's excess turn must explain the ramp: while the gyro is trusted ψ̂ runs off at no more
        # than it (measured 0.1–1.05 ×); else the estimate runs off for another reason (the 12 m boat 1 s
        # late in a wind step: 0.75°/s against 0.22°/s, ȳ 11°).
        explained = correction * own < 0.0 and ramp <= RAMP_PER_CORRECTION * abs(correction)
        if card is not None:
            # Given again CARD_CONFIRM_LAGS of the card's τ later (HeadingDrift.arm): what a compass's step
            # puts in the card's turn has decayed by then to e⁻² of itself, a bias step's excess has not.
            # Meanwhile no refusal: it would hold while the excursion lasts, and a fresh draw of the
            # compass's noise on every reading (±0.16°/s) let a 0.3°/s step go unfound.
            first = drift.first_verdict
            if first is not None and self._time - first[0] < CARD_CONFIRM_LAGS * st.drift_card_lags[card][1]:
                return
            confirmed = first is not None and correction * first[1] > 0.0 \
                and abs(correction) >= CONFIRM_SHARE * abs(first[1])
            if not confirmed and explained:
                drift.arm(self._time, correction)
                return
            explained = confirmed
        if not explained:
            drift.refuse()
            return
        self._x[BIAS] += correction
        bias_var = min(st.initial_gyro_bias_std**2,
                       max(self._P.item(BIAS, BIAS), (0.5 * correction) ** 2, (2.0 * ramp) ** 2))
        for name in (source, *(name for name, mean in others.items() if mean is not None)):
            monitor = self._drift[name]
            noise = self._noise.get(name)
            if noise is not None:  # what the drift raised the compass's R by is taken back
                noise.restart(min(noise.scale, monitor.noise_scale_before))
            monitor.forget(spread=False)
        self._reset_covariance(BIAS, bias_var)
        # And the heading the gyro carried off is handed back to the compass at once: left to the bias,
        # the offset gathered so far is explained by a bias past the step (0.3°/s overshot to 1.2°/s).
        self._reset_covariance(PSI, st.initial_heading_std**2)
        # So is the disturbance, which took up the rudder the law wound on against a turn that was the
        # gyro's: left, the estimate says the ship does not answer its rudder and the law winds on.
        self._reset_covariance(DIST, st.initial_disturbance_std**2)
        self.drift_found = BiasDrift(self._time, began, correction)
        count = self.bias_relearned[source] = self.bias_relearned.get(source, 0) + 1
        logger.warning("%s: innovations ramping (%.2f°/s) to a mean of %+.2f°: the gyro's bias is re-learned, "
                       "from %+.3f°/s by %+.3f°/s (%d so far)", source, math.degrees(ramp), math.degrees(own),
                       math.degrees(self._x.item(BIAS) - correction), math.degrees(correction), count)

    def _other_source_accepted(self, measures: Measures, source: str, since: float) -> bool:
        return any(t >= since for other, t in self._last_accepted[measures].items() if other != source)

    def take_next(self, source: str | None, within: float = math.inf) -> None:
        """The steering heading source has changed to `source` (a fail-over, a hand-back): its next
        reading is taken as the new reference (re-acquired) if it lies past the gate but no further
        than `within` (rad; the heading monitor's limit: one spike must not become the reference).
        Else a compass given the helm back 3° from the one that steered meanwhile (a residual
        deviation) is rejected against the estimate that followed the other, disputed, and gated out
        again. Only the latest call counts; None cancels (no steering source, or a change through none)."""
        self._take_next = None if source is None else (source, within)

    def _nearer_witness(self, measures: Measures, source: str, since: float) -> bool:
        """Another source of the quantity was rejected during this source's run, but by less than
        WITNESS_RATIO of this source's latest innovation: it backs the estimate against the jump (a
        witness 3° off by deviation, rejected with a ship's tight R, let a 30° jump of the steering
        gyrocompass be re-acquired instead of failed over). Readings rejected alike (a lagging card
        after a long turn) do not block it."""
        own = self._last_rejected[measures].get(source)
        if own is None:
            return False
        return any(t >= since and y < WITNESS_RATIO * own[1]
                   for other, (t, y) in self._last_rejected[measures].items() if other != source)

    @staticmethod
    def _count(counts: dict[str, int], source: str, learn: bool) -> None:
        if learn:  # a reading given again after `restore` was counted the first time
            counts[source] = counts.get(source, 0) + 1

    def _reacquire(self, measures: Measures, source: str, value: float, var: float,
                   row: DelayedRow | None, rejects: int, learn: bool = True) -> UpdateResult:
        """Reset the covariance of what this source observes, then take its reading ungated."""
        s = self.settings
        if measures is Measures.HEADING:
            self._reset_covariance(PSI, s.initial_heading_std**2)
            if s.wave_filter:
                self._x[WAVE] = self._x[WAVE_RATE] = 0.0
                wave_var, wave_rate_var = stationary_wave_covariance(s)
                self._reset_covariance(WAVE, wave_var)
                self._reset_covariance(WAVE_RATE, wave_rate_var)
                self._restart_wave_tracking()
        else:
            self._reset_covariance(BIAS, s.initial_gyro_bias_std**2)
        y, s_var = self._innovation(measures, value, var, row)
        self._correct(measures, y, s_var, var)
        self._accepted(measures, source)
        if not learn:
            return UpdateResult(accepted=True, innovation=y, nis=y * y / s_var, reacquired=True)
        count = self.reacquired.get(source, 0) + 1
        self.reacquired[source] = count
        # Warn on the first re-acquisition and then at powers of ten: a source that keeps
        # jumping must not flood the log (the count is in `reacquired` for alarms/telemetry).
        level = logging.WARNING if math.log10(count).is_integer() else logging.DEBUG
        if rejects == 0:
            logger.log(level, "%s: taken as the new steering source's %s (innovation %.4g; %d re-acquisitions so far)",
                       source, measures.value, y, count)
        else:
            logger.log(level, "%s: re-acquired %s after %d consecutive rejects (innovation %.4g; %d re-acquisitions so far)",
                       source, measures.value, rejects, y, count)
        return UpdateResult(accepted=True, innovation=y, nis=y * y / s_var, reacquired=True)

    def _reset_covariance(self, index: int, var: float) -> None:
        """Forget what the filter knew about one state: its own variance only, no correlation."""
        self._P[index, :] = 0.0
        self._P[:, index] = 0.0
        self._P[index, index] = var
