"""Supervision of one daemon: source health, heading-source failover, alarms.

Each tick the daemon hands over what arrived (`observe`), asks which heading source to steer by
(`select`), and after the control step reports what happened (`after_tick`), which returns the
alarm events raised or cleared. Logic lives in estimation.health and daemon.alarms; this module
only connects them to the config and the tick.
"""

from __future__ import annotations

import logging
import math
from collections import deque
from dataclasses import dataclass

from minorsky.daemon.alarms import AlarmEvent, AlarmId, AlarmInputs, AlarmLimits, AlarmMonitor, LowPass
from minorsky.daemon.closed_loop import TickResult
from minorsky.daemon.assemble import source_noise
from minorsky.daemon.card_lag import CardLagCompensation
from minorsky.daemon.config import Config, VesselProfile
from minorsky.daemon.gyro_check import GyroTurnCheck, turn_limit
from minorsky.drivers.base import RawReading
from minorsky.estimation import HeadingEstimate
from minorsky.estimation.angles import wrap_pi
from minorsky.estimation.health import SourceHealth, SourceSelector, SourceStatus, SourceSwitch
from minorsky.estimation.readings import Measures, Reading
from minorsky.estimation.results import UpdateResult

log = logging.getLogger(__name__)

RATE_SOURCE = "rate_gyro"
EVENT_HISTORY = 200

# Cross-checks between the instruments, independent of the estimate (which a stuck source pulls
# towards itself, so |r̂| or |ṙ̂| never shows the turn that would expose it): a heading that stays
# bit-identical while the rate gyro's integral turns by more than HEADING_MOVED (+ two resolution steps),
# or a rate gyro that stays bit-identical while the compass turns away from what that rate gives by
# more than the compass's noise allows, is frozen (after the source's frozen_time). Each run is
# measured from an anchor made on the first tick with an estimate, which keeps the gyro bias
# estimated then (the filter soon pulls its estimate towards whatever reconciles a stuck source
# with the other); the allowance grows with the run by BIAS_ALLOWANCE + 3 σ of that bias, so a
# bias not yet learned (just after start, or on a quick hull in a seaway) never reads as a turn.
HEADING_MOVED = math.radians(1.0)
RATE_CHECK_MIN = math.radians(2.0)
RATE_CHECK_NOISE = 6.0                        # × the compass's noise (std)
BIAS_ALLOWANCE = math.radians(0.01)           # rad/s, 36°/h


@dataclass(frozen=True, slots=True)
class _Anchor:
    """Where a cross-check measures a source's present unchanged run from."""

    run: float             # the run's start (the source's unchanged_since) it was made for
    time: float            # when it was made, s
    reference: float       # the other instrument then: the gyro's integral, or the steering compass's heading (rad)
    compass: str | None    # the steering compass (the rate gyro's check); None for a heading's
    bias: float            # the gyro bias estimated then, rad/s
    bias_std: float        # its std then, rad/s

    def allowance(self, base: float, now: float) -> float:
        return base + (BIAS_ALLOWANCE + 3.0 * self.bias_std) * (now - self.time)


class _Readmission:
    """A gated-out compass's comparison with the steering one `against`: the non-magnetic side's
    heading through the card's lag (when exactly one of the two is the magnetic compass), their
    difference through the re-admission low-pass, and since when it has agreed (None: not now)."""

    __slots__ = ("against", "card", "difference", "since")

    def __init__(self, against: str) -> None:
        self.against = against
        self.card = LowPass(circular=True)
        self.difference = LowPass(circular=True)
        self.since: float | None = None

    def step(self, now: float, name: str, steering: str, headings: dict[str, float], card_lag: float,
             tau: float) -> float:
        own, other = headings[name], headings[steering]
        if (name == "magnetic") != (steering == "magnetic"):
            if name == "magnetic":
                other = self.card.step(now, other, card_lag)
            else:
                own = self.card.step(now, own, card_lag)
        return self.difference.step(now, wrap_pi(own - other), tau)


def alarm_limits(config: Config) -> AlarmLimits:
    a = config.alarms
    return AlarmLimits(
        off_heading_limit=math.radians(a.off_heading_limit_deg),
        off_heading_delay=a.off_heading_delay_s,
        heading_monitor_limit=math.radians(a.heading_monitor_limit_deg),
        heading_monitor_delay=a.heading_monitor_delay_s,
        heading_monitor_lag=a.heading_monitor_lag_s,
        heading_monitor_filter=a.heading_monitor_filter_s,
        steering_response_time=a.steering_response_time_s,
        rudder_limit_margin=math.radians(a.rudder_limit_margin_deg),
        rudder_limit_delay=a.rudder_limit_delay_s,
        overrun_count=a.overrun_count,
        overrun_window=a.overrun_window_s,
        startup_time=a.startup_time_s,
    )


class Supervisor:
    def __init__(self, config: Config, profile: VesselProfile) -> None:
        d, a = config.daemon, config.alarms
        self.priorities = list(d.heading_sources)

        def health(name: str, measures: Measures, timeout: float) -> SourceHealth:
            return SourceHealth(name, measures, timeout=timeout, frozen_time=a.frozen_time_s,
                                max_consecutive_rejects=a.max_consecutive_rejects, recovery_time=a.recovery_time_s)

        self.health = {name: health(name, Measures.HEADING, d.heading_timeout_s) for name in self.priorities}
        self.health[RATE_SOURCE] = health(RATE_SOURCE, Measures.RATE, d.rate_timeout_s)
        self.selector = SourceSelector(self.priorities)
        self.alarms = AlarmMonitor(alarm_limits(config), self.priorities)
        self.max_angle = math.radians(profile.rudder.max_deg)
        self.max_rate = math.radians(profile.rudder.rate_deg_s)
        self.headings: dict[str, float] = {}   # latest true heading per source, for the heading monitor
        self.statuses: dict[str, SourceStatus] = {}
        self.selected: str | None = None
        self.switches: deque[SourceSwitch] = deque(maxlen=EVENT_HISTORY)
        self.events: deque[AlarmEvent] = deque(maxlen=EVENT_HISTORY)
        self.rudder_time: float | None = None
        # The cross-checks' state: the rate gyro's running integral (rad) and its latest reading,
        # and an anchor per source's present unchanged run.
        self.rate_check = max(RATE_CHECK_MIN, RATE_CHECK_NOISE * math.radians(config.estimator.heading_noise_deg))
        self._gyro_angle = 0.0
        self._gyro_last: tuple[float, float] | None = None
        self._anchors: dict[str, _Anchor] = {}
        # The gyro's turn against the steering compass's (daemon/gyro_check.py): a stuck or wrong gyro
        # in seconds, where the frozen check needs frozen_time_s and only sees a bit-identical value.
        self.gyro_check = GyroTurnCheck()
        declared = source_noise(config)
        self._heading_noise = {name: max(math.radians(config.estimator.heading_noise_deg), declared.get(name, 0.0))
                               for name in self.priorities}
        # The smallest change seen in each heading source's value: its real resolution (a compass
        # giving whole degrees repeats its value through a turn of up to 1°).
        self._configured_resolution = {name: health.resolution for name, health in self.health.items()}
        self._steps: dict[str, float] = {}
        self._last_values: dict[str, float] = {}
        # Per gated-out compass preferred to the steering one: its comparison with the steering one.
        self._readmission: dict[str, _Readmission] = {}
        # A compass preferred to the steering one returns after agreeing through a low-pass for a hold
        # time ([alarms] readmit_filter_s, readmit_hold_s): on a quick hull in a seaway a damped magnetic
        # card makes the raw difference swing by ±5°, and a gyrocompass 15° off agreed for a moment,
        # proved itself over the 2 s recovery time and took the helm back (3 times in 300 s, SS4).
        self.readmit_filter = a.readmit_filter_s
        self.readmit_hold = a.readmit_hold_s
        self.card_lag = config.lags.magnetic_card_s
        # The magnetic headings come with the card's lag taken out (daemon/card_lag.py; the runtime sets
        # it each tick): the other side of a pair is then compared as it reads.
        self.card_compensated = False
        self.card: CardLagCompensation | None = None   # the mapper's, set by the runtime
        self._startup_time = a.startup_time_s       # read once: a reload must not reopen the window
        self._first_heard: dict[str, float] = {}    # when each heading source first gave a heading

    def observe(self, raw: RawReading, reading: Reading | None) -> None:
        health = self.health.get(raw.source)
        if health is not None:
            health.observe(raw.time, raw.value, raw.valid)
            if raw.source == RATE_SOURCE and raw.valid and math.isfinite(raw.value):
                self._integrate_gyro(raw, health)
                self.gyro_check.gyro(raw.time, raw.value, health.timeout)
            elif raw.source != RATE_SOURCE and raw.valid and math.isfinite(raw.value):
                self._learn_step(raw.source, raw.value)
        if reading is not None:
            if reading.measures is Measures.HEADING:
                self.headings[reading.source] = reading.value
                if reading.source == self.selected:
                    self._check_gyro(reading)
            elif reading.measures is Measures.RUDDER_ANGLE:
                self.rudder_time = reading.time

    def _check_gyro(self, reading: Reading) -> None:
        """The steering compass's reading into the gyro's turn check; a magnetic card's as it read
        (the compensation just added to it taken off again: it is made of the gyro being checked)."""
        source, heading, card_lag = reading.source, reading.value, 0.0
        if source == "magnetic":
            card_lag = self.card_lag
            if self.card is not None:
                heading = wrap_pi(heading - self.card.correction)
        health = self.health[source]
        limit = turn_limit(self._heading_noise[source], health.resolution)
        # A compass whose value has not changed through the window may be the frozen one: not judged.
        unchanged = health.unchanged_since
        moving = unchanged is not None and reading.time - unchanged < self.gyro_check.window
        self.gyro_check.heading(reading.time, source, heading, limit, card_lag, moving)

    def _learn_step(self, source: str, value: float) -> None:
        last = self._last_values.get(source)
        self._last_values[source] = value
        if last is not None and value != last:
            step = abs(wrap_pi(value - last))
            if step > 0.0:
                self._steps[source] = min(step, self._steps.get(source, math.inf))
                if source in self.health:
                    # The configured resolution, or the smallest change seen if coarser; both
                    # frozen checks (the estimate's and the gyro's) read it from the health.
                    self.health[source].resolution = max(self._configured_resolution[source], self._steps[source])

    def _integrate_gyro(self, raw: RawReading, health: SourceHealth) -> None:
        last = self._gyro_last
        if last is not None and 0.0 < raw.time - last[0] <= health.timeout:
            self._gyro_angle += last[1] * (raw.time - last[0])  # the value holds until the next one
        self._gyro_last = (raw.time, raw.value)

    def _moving(self, name: str, now: float) -> bool:
        """The source is healthy and its value changed within its frozen_time: fit to testify."""
        health, status = self.health[name], self.statuses.get(name)
        since = health.unchanged_since
        return status is not None and status.healthy and since is not None and now - since < health.frozen_time

    def _anchor(self, name: str, since: float | None, now: float, reference: float | None,
                compass: str | None, estimate: HeadingEstimate) -> _Anchor | None:
        """The anchor of `name`'s present run, made now if it has none yet (then nothing is judged
        this tick); None if there is no run or nothing to measure it against."""
        anchor = self._anchors.get(name)
        if since is None or reference is None:
            self._anchors.pop(name, None)
            return None
        bias_std = math.sqrt(estimate.gyro_bias_var) if estimate.gyro_bias_var is not None else math.inf
        # Kept while it is this run's, against this compass, and the bias is not now known much
        # better than when it was made (a run from power-up is anchored on an unlearned bias,
        # whose allowance would soon cover any turn: re-anchored once the bias is learned).
        if (anchor is not None and anchor.run == since and anchor.compass == compass
                and bias_std >= 0.5 * anchor.bias_std):
            return anchor
        self._anchors[name] = _Anchor(since, now, reference, compass, estimate.gyro_bias, bias_std)
        return None

    def _moved(self, now: float, estimate: HeadingEstimate | None) -> dict[str, bool]:
        """Per source: the other instrument shows its quantity changed during its present unchanged run."""
        moved: dict[str, bool] = {}
        if estimate is None:
            return moved  # nothing to correct the gyro with yet: no anchor, no verdict
        gyro_testifies = self._moving(RATE_SOURCE, now)
        for name in self.priorities:
            health = self.health[name]
            # A run is measured against the gyro only while the gyro can testify.
            anchor = self._anchor(name, health.unchanged_since if gyro_testifies else None, now,
                                  self._gyro_angle, None, estimate)
            if anchor is not None:
                turned = self._gyro_angle - anchor.reference - anchor.bias * (now - anchor.time)
                # Two steps of a coarse compass: a value at one step's edge may stay through a turn of one step.
                moved[name] = abs(turned) > anchor.allowance(HEADING_MOVED + 2.0 * health.resolution, now)
        steering, last = self.selected, self._gyro_last
        heading = None if steering is None else self.headings.get(steering)
        anchor = self._anchor(RATE_SOURCE, self.health[RATE_SOURCE].unchanged_since, now, heading, steering, estimate)
        if anchor is not None and heading is not None and last is not None and self._moving(anchor.compass, now):
            turned = wrap_pi(heading - anchor.reference)
            expected = (last[1] - anchor.bias) * (now - anchor.time)
            moved[RATE_SOURCE] = abs(turned - expected) > anchor.allowance(self.rate_check, now)
        return moved

    def disputed(self, name: str | None) -> bool:
        """The estimator is rejecting the source's readings by more than half the heading monitor's
        limit: a jump, which the other compasses may confirm or refute. (A reject by less — noise,
        or a compass coarser than its configured noise — is left to the estimator, as before.)"""
        if name is None or name not in self.health:
            return False
        health = self.health[name]
        innovation = health.last_innovation
        return (health.rejecting and innovation is not None
                and abs(innovation) > 0.5 * self.alarms.limits.heading_monitor_limit)

    def _rejected_alike(self, reading: Reading, update: UpdateResult) -> bool:
        """A compass heard only while the steering one is disputed, rejected although it agrees
        with the steering compass (within half the heading monitor's limit): the two are rejected
        alike, so it is the estimate that is off (a lagging card after a long turn), not this
        witness, and the reject is not held against it. (A witness that disagrees is judged.)"""
        steering = self.selected
        if (update.accepted or reading.measures is not Measures.HEADING or steering is None
                or reading.source == steering or steering not in self.headings):
            return False
        agree = 0.5 * self.alarms.limits.heading_monitor_limit
        return abs(wrap_pi(reading.value - self.headings[steering])) < agree

    def _readmit_agreeing(self, now: float) -> None:
        """A source gated out while another steered is not fed to the estimator, so no verdict
        could clear it: once it agrees with the steering source again it may prove itself healthy
        over its recovery time. A witness (ranked below the steering source) is only heard again, and
        a moment's agreement within half the heading monitor's limit re-admits it, as before (that is
        how a witness gated out while the estimate followed a jump of the steering compass gets to
        refute it); so is a source within `startup_time` of its first report (the estimator has not
        settled then: the fast boat in SS4 gated a healthy gyrocompass out 4 s after power-on). A
        source preferred to the steering one takes the helm back once proven, so it must agree
        within the monitor's limit through a `readmit_filter` low-pass for `readmit_hold` s without a
        break, the non-magnetic side of a pair with one magnetic compass passed through the card's
        lag first (in a turn a 2 s card trails by 2 s × the rate of turn). Either source silent past
        its timeout stops the comparison (a held heading proves nothing)."""
        for name in self.priorities:
            if name in self.headings:
                self._first_heard.setdefault(name, now)
        steering = self.selected
        if steering is None or steering not in self.headings or self._silent(steering, now):
            # Nothing to compare with this tick; a comparison under way waits. With no steering
            # compass left, one that was agreeing with the last is the best there is: on probation.
            for name, comparison in list(self._readmission.items()):
                health = self.health[name]
                if (comparison.since is not None and health.gated_out and not self._silent(name, now)
                        and (steering is None or self._silent(steering, now))):
                    log.info("%s re-admitted on probation: %s is silent, and it was agreeing with it for %.0f s",
                             name, comparison.against, now - comparison.since)
                    health.accepted(now)
                    del self._readmission[name]
            return
        limit = self.alarms.limits.heading_monitor_limit
        for name in self.priorities:
            health = self.health[name]
            if name == steering or not health.gated_out or name not in self.headings or self._silent(name, now):
                self._readmission.pop(name, None)
                continue
            difference = wrap_pi(self.headings[name] - self.headings[steering])
            if (self.readmit_hold <= 0.0 or self.priorities.index(name) > self.priorities.index(steering)
                    or now - self._first_heard[name] <= self._startup_time):
                if abs(difference) < 0.5 * limit:
                    log.info("%s agrees with %s again: re-admitted on probation", name, steering)
                    health.accepted(now)
                self._readmission.pop(name, None)
                continue
            comparison = self._readmission.get(name)
            if comparison is None or comparison.against != steering:
                comparison = _Readmission(steering)
                self._readmission[name] = comparison
            filtered = comparison.step(now, name, steering, self.headings,
                                       0.0 if self.card_compensated else self.card_lag, self.readmit_filter)
            if abs(filtered) < limit:
                comparison.since = now if comparison.since is None else comparison.since
            else:
                comparison.since = None
            if comparison.since is not None and now - comparison.since >= self.readmit_hold:
                log.info("%s agrees with %s again (within %.1f° through a %g s low-pass for %.0f s): "
                         "re-admitted on probation", name, steering, math.degrees(abs(filtered)), self.readmit_filter,
                         now - comparison.since)
                health.accepted(now)
                self._readmission.pop(name, None)

    def _silent(self, name: str, now: float) -> bool:
        seen = self.health[name].last_seen
        return seen is None or now - seen > self.health[name].timeout

    def select(self, now: float, estimate: HeadingEstimate | None) -> str | None:
        """The heading source to steer by now (None: no valid heading)."""
        self._readmit_agreeing(now)
        turn_rate = None if estimate is None else abs(estimate.rate)
        turn_accel = None if estimate is None else abs(estimate.rate_rate)
        moved = self._moved(now, estimate)
        self.health[RATE_SOURCE].disagreeing(now, self.gyro_check.disagrees(now))
        self.statuses = {
            name: health.status(now, turn_accel if name == RATE_SOURCE else turn_rate, moved.get(name, False))
            for name, health in self.health.items()
        }
        self.selected = self.selector.select(now, {n: self.statuses[n] for n in self.priorities})
        if self.selector.switch is not None:
            self.switches.append(self.selector.switch)
        return self.selected

    def rate_valid(self) -> bool:
        status = self.statuses.get(RATE_SOURCE)
        return status is not None and status.healthy

    def after_tick(self, now: float, result: TickResult, engaged: bool, orders_gear: bool,
                   rudder_angle: float | None, tick_duration: float | None, tick_period: float) -> list[AlarmEvent]:
        for reading, update in result.updates:
            health = self.health.get(reading.source)
            if health is not None and not self._rejected_alike(reading, update):
                health.update_result(reading.time, update)
        control = result.control_input
        order = result.order if orders_gear else None
        inputs = AlarmInputs(
            engaged=engaged,
            turning=bool(result.reference is not None and result.reference.turning),
            heading_error=None if control is None else control.heading_error,
            turn_rate=None if result.estimate is None else result.estimate.rate,
            headings={name: self.headings[name] for name in self.priorities if name in self.headings},
            heading_statuses={name: self.statuses[name] for name in self.priorities if name in self.statuses},
            rate_statuses={RATE_SOURCE: self.statuses[RATE_SOURCE]} if RATE_SOURCE in self.statuses else None,
            rudder_order_rate=None if order is None else order.rate,
            rudder_order_angle=None if order is None else order.angle,
            rudder_angle=rudder_angle,
            rudder_time=self.rudder_time,
            max_angle=self.max_angle,
            max_rate=self.max_rate,
            tick_duration=tick_duration,
            tick_period=tick_period,
            last_tick_time=now,
        )
        events = self.alarms.evaluate(now, inputs)
        for event in events:
            self.record(event)
        return events

    def record(self, event: AlarmEvent) -> None:
        """Keep and log one alarm event (also from the loop watchdog's thread: deque appends are atomic)."""
        self.events.append(event)
        where = f" ({event.source})" if event.source else ""
        if event.raised:
            log.warning("ALARM %s%s: %s", event.alarm.value, where, event.reason)
        else:
            log.info("alarm cleared: %s%s: %s", event.alarm.value, where, event.reason)

    def active(self) -> list[str]:
        return sorted(alarm.value for alarm in self.alarms.active)

    def is_active(self, alarm: AlarmId) -> bool:
        return alarm in self.alarms.active
