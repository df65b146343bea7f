"""Minorsky's rudder control laws (seed §5–§7).

Signs (DESIGN.md): α > 0 is the head to starboard of the course, δ > 0 starboard rudder.
Both laws oppose α: a head to starboard gets port rudder.

- Second class (default): rudder rate order dδ/dt = −(m·α + n·α' + p·α'') + feedforward_rate.
  Gains: m 1/s, n dimensionless, p s. A steady disturbance leaves no steady heading error.
  Optionally the feedback terms pass a first-order low-pass (`rate_filter`, s; the 'lqr' design
  uses 2/ω_wave, daemon/lqr.design_for), which keeps sensor and wave noise out of the rudder's
  travel; the feedforward is not filtered (a turn stays on the model). After an engage the
  filter fades in (`rate_filter_fade_in`, s: its time constant grows from 0): the engage
  transient (stopping the swing the ship had when AUTO took over) is signal, not noise, and the
  filter's lag there costs more than it saves. Where the waves are too close to the loop for that
  filter (a quick hull), α and α' may each pass their own first-order low-pass instead
  (`error_filters`, s; daemon/lqr.error_filters_for), fading in alike. With a sea-state schedule (daemon/sea_state.py)
  the gains follow the wave model's σ_w in the input, between gain sets checked at assembly.
- First class: rudder angle order δ = −(m·α + n·α' + p·α'') + feedforward_angle.
  Gains: m dimensionless, n s, p s². Leaves α₁ = D/m under a steady disturbance D.

The hot path is plain float arithmetic on slots dataclasses (a step is a few µs).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, replace

from minorsky.daemon.sea_state import SeaStateSchedule

__all__ = ["Gains", "ControlInput", "RudderOrder", "SecondClassController", "FirstClassController"]

log = logging.getLogger(__name__)


@dataclass(frozen=True, slots=True)
class Gains:
    """Coefficients of α, α', α'' (m, n, p); their units depend on the class (module doc)."""

    m: float
    n: float
    p: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.m) and math.isfinite(self.n) and math.isfinite(self.p)):
            raise ValueError(f"gains must be finite, got m={self.m!r} n={self.n!r} p={self.p!r}")

    def scaled(self, factor: float) -> Gains:
        return Gains(self.m * factor, self.n * factor, self.p * factor)


@dataclass(frozen=True, slots=True)
class ControlInput:
    """Heading error α (rad), α' (rad/s), α'' (rad/s²); measured rudder δ (rad) if known."""

    heading_error: float
    heading_error_rate: float
    heading_error_accel: float
    rudder_angle: float | None = None
    feedforward_rate: float = 0.0   # rad/s, added to the second-class rate order
    feedforward_angle: float = 0.0  # rad, added to the first-class angle order
    wave_yaw_std: float | None = None  # rad, the wave model's σ_w (the sea-state schedule's input)
    # The heading comes through a lag the error filters were not checked with (a magnetic card whose
    # compensation is out: no trusted rate gyro): the second class holds its error filters meanwhile.
    heading_lagged: bool = False


@dataclass(frozen=True, slots=True)
class RudderOrder:
    """What the law ordered and why.

    Second class: m_term, n_term, p_term and feedforward are rate contributions (rad/s);
    first class: angle contributions (rad). Their sum is the order before limiting.
    `rate` is the rudder-rate order (rad/s) for a rate gear, `angle` the angle order (rad)
    for an angle gear; `saturated` is true when a rate or angle limit cut the order.
    """

    rate: float
    angle: float
    m_term: float
    n_term: float
    p_term: float
    feedforward: float
    saturated: bool


def _check_limits(max_angle: float, max_rate: float, tracking_band: float | None) -> float:
    if not (max_angle > 0.0 and math.isfinite(max_angle)):
        raise ValueError(f"max_angle must be a finite number > 0 rad, got {max_angle!r}")
    if not (max_rate > 0.0 and math.isfinite(max_rate)):
        raise ValueError(f"max_rate must be a finite number > 0 rad/s, got {max_rate!r}")
    # Default band: what the gear covers in one second — wider than its servo lag at full rate,
    # narrow enough that the order never runs far ahead of a stalled or slow rudder.
    band = max_rate * 1.0 if tracking_band is None else tracking_band
    if not (band > 0.0 and math.isfinite(band)):
        raise ValueError(f"tracking_band must be a finite number > 0 rad, got {band!r}")
    return band


def check_error_filters(error_filters: tuple[float, float]) -> None:
    if len(error_filters) != 2 or not all(math.isfinite(t) and t >= 0.0 for t in error_filters):
        raise ValueError(f"error_filters must be two finite time constants >= 0 s (α, α'), got {error_filters!r}")


def _clamp(value: float, limit: float) -> float:
    return limit if value > limit else (-limit if value < -limit else value)


class _RudderLaw:
    """What both classes share: gains, limits, the integrated/previous angle order, the terms."""

    __slots__ = ("gains", "max_angle", "max_rate", "tracking_band", "_angle")

    def __init__(self, gains: Gains, max_angle: float, max_rate: float,
                 tracking_band: float | None = None) -> None:
        self.tracking_band = _check_limits(max_angle, max_rate, tracking_band)
        self.gains = gains
        self.max_angle = max_angle
        self.max_rate = max_rate
        self._angle = 0.0

    @property
    def angle_order(self) -> float:
        return self._angle

    def reset(self, rudder_angle: float = 0.0) -> None:
        """Start from the present rudder angle (bumpless engage)."""
        self._angle = _clamp(rudder_angle, self.max_angle)

    def _terms(self, inp: ControlInput, dt: float) -> tuple[float, float, float]:
        """Each term's contribution −m·α, −n·α', −p·α'' (visible in telemetry)."""
        if not dt > 0.0:
            raise ValueError(f"dt must be > 0 s, got {dt!r}")
        g = self.gains
        return -g.m * inp.heading_error, -g.n * inp.heading_error_rate, -g.p * inp.heading_error_accel


class SecondClassController(_RudderLaw):
    """Rate-of-rudder control dδ/dt = −(m·α + n·α' + p·α'') + feedforward_rate.

    The rate order is clamped to ±max_rate and integrated into an angle order (for an
    angle-order gear). Anti-windup: at the rudder limit (the measured rudder angle when given,
    else the integrated order) a rate pushing further into the stop is zeroed, and the angle
    order is clamped to ±max_angle, so the order leaves the stop as soon as the rate reverses.
    With a measured rudder angle the integrated order is also kept within ±tracking_band of
    it, so a slow or stalled gear does not let the order drift away from the real rudder.
    """

    __slots__ = ("rate_filter", "rate_filter_fade_in", "error_filters", "error_filter_full_sea", "schedule",
                 "sea_level", "_filtered", "_since_reset", "_scheduled_for", "_filtered_error", "_sea_share",
                 "_held")

    def __init__(self, gains: Gains, max_angle: float, max_rate: float,
                 tracking_band: float | None = None, rate_filter: float = 0.0,
                 rate_filter_fade_in: float = 0.0, schedule: SeaStateSchedule | None = None,
                 error_filters: tuple[float, float] = (0.0, 0.0), error_filter_full_sea: float = 0.0) -> None:
        super().__init__(gains, max_angle, max_rate, tracking_band)
        check_error_filters(error_filters)
        if not (error_filter_full_sea >= 0.0 and math.isfinite(error_filter_full_sea)):
            raise ValueError(f"error_filter_full_sea must be a finite number >= 0 rad, got {error_filter_full_sea!r}")
        self.error_filters = (float(error_filters[0]), float(error_filters[1]))  # s, on α and α' (0: none)
        # σ_w (rad) at and above which the error filters are whole; below it they scale with σ_w
        # (a calm sea leaks little wave yaw into α̂); 0: always whole.
        self.error_filter_full_sea = error_filter_full_sea
        self._sea_share = 1.0
        self._held = False   # the error filters held (ControlInput.heading_lagged)
        self._filtered_error: tuple[float, float] | None = None
        if schedule is not None and schedule.gains[schedule.design_level] != gains:
            raise ValueError(f"a sea-state schedule starts from the controller's gains, got "
                             f"{schedule.gains[schedule.design_level]} and {gains}")
        self.schedule = schedule    # None: the gains stay as they are (set by hand, or no schedule)
        self.sea_level = 0 if schedule is None else schedule.design_level   # index into schedule.factors
        self._scheduled_for: float | None = None
        if not (rate_filter >= 0.0 and math.isfinite(rate_filter)):
            raise ValueError(f"rate_filter must be a finite number >= 0 s, got {rate_filter!r}")
        if not (rate_filter_fade_in >= 0.0 and math.isfinite(rate_filter_fade_in)):
            raise ValueError(f"rate_filter_fade_in must be a finite number >= 0 s, got {rate_filter_fade_in!r}")
        self.rate_filter = rate_filter
        self.rate_filter_fade_in = rate_filter_fade_in
        self._filtered = (0.0, 0.0, 0.0)
        self._since_reset = math.inf   # never reset: the filter is in (a controller stepped without an engage)

    def reset(self, rudder_angle: float = 0.0) -> None:
        super().reset(rudder_angle)
        self._filtered = (0.0, 0.0, 0.0)  # the filtered order starts from rest, like the rudder
        self._filtered_error = None        # the filtered α, α' start from the first estimate
        self._since_reset = 0.0

    @property
    def rate_filter_now(self) -> float:
        """The filter's time constant at this moment (s): `rate_filter`, or less while it fades in."""
        return self._faded(self.rate_filter)

    @property
    def error_filters_now(self) -> tuple[float, float]:
        """The α and α' filters' time constants at this moment (s): less while they fade in, and
        in a sea calmer than `error_filter_full_sea`; none while held (ControlInput.heading_lagged)."""
        share = 0.0 if self._held else self._sea_share
        return self._faded(self.error_filters[0] * share), self._faded(self.error_filters[1] * share)

    def _faded(self, tau: float) -> float:
        fade_in = self.rate_filter_fade_in
        if fade_in > 0.0 and self._since_reset < fade_in:
            return tau * self._since_reset / fade_in
        return tau

    def _filter_error(self, inp: ControlInput, dt: float) -> ControlInput:
        """α and α' behind their low-passes (exact step of τ·ẏ = x − y with τ as at the tick's end)."""
        alpha, rate = inp.heading_error, inp.heading_error_rate
        previous = self._filtered_error
        if previous is not None:
            tau_alpha, tau_rate = self.error_filters_now
            if tau_alpha > 0.0:
                alpha = alpha + math.exp(-dt / tau_alpha) * (previous[0] - alpha)
            if tau_rate > 0.0:
                rate = rate + math.exp(-dt / tau_rate) * (previous[1] - rate)
        self._filtered_error = (alpha, rate)
        return replace(inp, heading_error=alpha, heading_error_rate=rate)

    @property
    def horizon_factor(self) -> float:
        """The sea-state schedule's rate-horizon factor in use (1.0: the design's, or no schedule)."""
        return 1.0 if self.schedule is None else self.schedule.factors[self.sea_level]

    def _follow_the_sea(self, wave_yaw_std: float) -> None:
        schedule = self.schedule
        self._scheduled_for = wave_yaw_std   # σ_w changes only at the wave model's retunes
        level = schedule.level_for(wave_yaw_std, self.sea_level)
        if level != self.sea_level:
            log.info("sea-state schedule: σ_w %.2f° → rate horizon × %.2f (gains %s)", math.degrees(wave_yaw_std),
                     schedule.factors[level], schedule.gains[level])
            self.sea_level = level
            self.gains = schedule.gains[level]

    def step(self, inp: ControlInput, dt: float) -> RudderOrder:
        sigma = inp.wave_yaw_std
        if self.schedule is not None and sigma is not None and sigma != self._scheduled_for:
            self._follow_the_sea(sigma)
        if not dt > 0.0:
            raise ValueError(f"dt must be > 0 s, got {dt!r}")
        start = self._since_reset
        self._since_reset = start + dt   # the fade-in's clock (error filters and rate filter alike)
        if self.error_filters != (0.0, 0.0):
            full = self.error_filter_full_sea
            if full > 0.0 and sigma is not None:
                self._sea_share = min(1.0, sigma / full)
            self._held = inp.heading_lagged
            inp = self._filter_error(inp, dt)
        m_term, n_term, p_term = self._terms(inp, dt)
        if self.rate_filter > 0.0:
            # Exact step of τ·ẏ = x − y per term, so the telemetry terms still sum to the order.
            since = start + dt
            fade_in, tau = self.rate_filter_fade_in, self.rate_filter
            if start < fade_in:
                # τ = τ_f·t/T grows with the time t since the engage: x − y shrinks as t^(−T/τ_f),
                # so the first tick (from t = 0) passes the law's own terms; the rest of a tick
                # that ends the fade-in decays with τ_f.
                keep = (start / min(since, fade_in)) ** (fade_in / tau)
                if since > fade_in:
                    keep *= math.exp(-(since - fade_in) / tau)
            else:
                keep = math.exp(-dt / tau)
            fm, fn, fp = self._filtered
            m_term = m_term + keep * (fm - m_term)
            n_term = n_term + keep * (fn - n_term)
            p_term = p_term + keep * (fp - p_term)
            self._filtered = (m_term, n_term, p_term)
        feedforward = inp.feedforward_rate
        raw = m_term + n_term + p_term + feedforward
        if not math.isfinite(raw):
            raise ValueError(f"non-finite rudder rate order from {inp!r}")
        limit = self.max_rate
        rate = _clamp(raw, limit)
        saturated = rate != raw
        measured = inp.rudder_angle
        position = self._angle if measured is None else measured
        max_angle = self.max_angle
        if (rate > 0.0 and position >= max_angle) or (rate < 0.0 and position <= -max_angle):
            rate = 0.0  # no further into the stop
            saturated = True
        if saturated and self.rate_filter > 0.0 and raw != feedforward:
            # The filter models the rate the gear really turns at (the LQR's u): when a limit cut
            # the order, keep the cut value, so the order leaves the limit without a τ-long lag.
            scale = (rate - feedforward) / (raw - feedforward)
            fm, fn, fp = self._filtered
            self._filtered = (fm * scale, fn * scale, fp * scale)
        angle = self._angle + rate * dt
        if measured is not None:
            band = self.tracking_band
            if angle > measured + band:
                angle = measured + band
            elif angle < measured - band:
                angle = measured - band
        if angle > max_angle or angle < -max_angle:
            angle = _clamp(angle, max_angle)
            saturated = True
        self._angle = angle
        return RudderOrder(rate, angle, m_term, n_term, p_term, feedforward, saturated)


class FirstClassController(_RudderLaw):
    """Angle-of-rudder control δ = −(m·α + n·α' + p·α'') + feedforward_angle.

    The angle is clamped to ±max_angle; the order then moves from the previous one at no
    more than max_rate (its rate is the order for a rate gear). As in the second class, with
    a measured rudder angle the previous order is kept within ±tracking_band of it.
    """

    __slots__ = ()

    def step(self, inp: ControlInput, dt: float) -> RudderOrder:
        m_term, n_term, p_term = self._terms(inp, dt)
        feedforward = inp.feedforward_angle
        raw = m_term + n_term + p_term + feedforward
        if not math.isfinite(raw):
            raise ValueError(f"non-finite rudder angle order from {inp!r}")
        target = _clamp(raw, self.max_angle)
        saturated = target != raw
        previous = self._angle
        measured = inp.rudder_angle
        if measured is not None:
            band = self.tracking_band
            if previous > measured + band:
                previous = measured + band
            elif previous < measured - band:
                previous = measured - band
        wanted = (target - previous) / dt
        rate = _clamp(wanted, self.max_rate)
        if rate != wanted:
            saturated = True
        angle = target if rate == wanted else previous + rate * dt
        self._angle = angle
        return RudderOrder(rate, angle, m_term, n_term, p_term, feedforward, saturated)
