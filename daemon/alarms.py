"""Autopilot alarms (IMO MSC.64(67) Annex 3, IEC 62065 style): each has a limit and a delay.

`AlarmMonitor.evaluate(time, inputs)` is called every control tick (and may be called by a
supervisor for the watchdog); it returns only the changes, as events with a time and a plain
reason with numbers. An alarm is raised once its condition has held for its delay (dips of less
than `DIP_TOLERANCE` s do not restart that delay, so a condition hovering at its limit with noise
still raises) and cleared once the condition has been false for `clear_delay`. Where an input is missing (None) the alarm's
state is kept as it is: no data is neither a fault nor a recovery. Heading-source and rate-gyro
failures are kept per source (`active_events`); `active` has one event per alarm.
"""

from __future__ import annotations

import logging
import math
from collections import deque
from dataclasses import dataclass, fields
from enum import Enum

from minorsky.estimation.angles import wrap_pi
from minorsky.estimation.health import SourceStatus

log = logging.getLogger(__name__)

DIP_TOLERANCE = 1.0  # s: a condition false for less than this does not restart the raise delay


class AlarmId(str, Enum):
    OFF_HEADING = "off_heading"
    HEADING_MONITOR = "heading_monitor"
    HEADING_SOURCE_FAILURE = "heading_source_failure"
    RATE_GYRO_FAILURE = "rate_gyro_failure"
    STEERING_FAILURE = "steering_failure"
    RUDDER_LIMIT = "rudder_limit"
    LOOP_OVERRUN = "loop_overrun"
    WATCHDOG = "watchdog"
    NO_HEADING = "no_heading"      # no valid heading source at all
    RECORDER = "recorder"          # recording stopped (a full disk, a write error); steering goes on
    # Reported by backends from their own threads (AlarmMonitor.report):
    CAN_BUS = "can_bus"            # CAN errors, bus-off, the adapter gone, our address lost
    GEAR_LINK = "gear_link"        # the steering gear (or the flight controller) stopped answering
    OUTPUT = "output"              # a telemetry output failed; steering goes on


@dataclass(frozen=True, slots=True)
class AlarmEvent:
    time: float
    alarm: AlarmId
    raised: bool                   # False: cleared
    reason: str
    source: str | None = None      # the failed source, for the per-source alarms


@dataclass(frozen=True, slots=True)
class AlarmLimits:
    """Limits (SI: rad, rad/s, s) and delays of each alarm."""

    off_heading_limit: float = math.radians(5.0)
    off_heading_delay: float = 10.0
    heading_monitor_limit: float = math.radians(5.0)
    heading_monitor_delay: float = 10.0
    # Two compasses lag the ship differently (a magnetic card 1–3 s, a gyrocompass's output less):
    # in a turn at rate r they differ by r × the lag difference with nothing wrong, so the limit
    # grows by |r| × this (at 3°/s, 7.5°); on a steady course it is the limit itself.
    heading_monitor_lag: float = 2.5
    # The two sources' difference is low-passed over this (s) before it is compared: a magnetic
    # card's damping makes it differ from a gyrocompass by the wave yaw's fast part (on a 12 m boat
    # in SS4–6 ±3.5–5° at 1.7 rad/s, 24–44 % of the time past 5° with nothing wrong), which hid a
    # 10° offset (the difference kept dipping under the limit) and, joined up, would be a false
    # alarm. 2 s (a first-order time constant) passes a real offset ~1.4–2.2 s later and leaves 0.28
    # of that wave part at 1.7 rad/s.
    heading_monitor_filter: float = 2.0
    heading_source_delay: float = 1.0      # the source health has its own timeouts
    rate_gyro_delay: float = 1.0
    no_heading_delay: float = 0.0
    # Steering: over each steering_response_time window, a mean rate order of at least
    # steering_min_order_rate (rate gear) or an angle order at least steering_min_order_angle
    # beyond the rudder throughout (angle gear) must move the rudder the ordered way by at least
    # steering_min_rate_fraction of the ordered movement (and by steering_min_movement at all).
    # Windows with no significant order, or a reversal in them, say nothing: the alarm clears
    # once the rudder is seen following a significant order again (or on disengaging).
    steering_min_order_rate: float = math.radians(1.0)
    steering_min_order_angle: float = math.radians(5.0)
    steering_response_time: float = 5.0
    steering_min_rate_fraction: float = 0.25
    steering_min_movement: float = math.radians(0.5)   # above the rudder sensor's noise
    steering_feedback_timeout: float = 2.0             # no rudder angle for this long
    steering_delay: float = 1.0
    rudder_limit_margin: float = math.radians(1.0)
    rudder_limit_delay: float = 5.0
    overrun_count: int = 3                 # ticks longer than their period ...
    overrun_window: float = 10.0           # ... within this window
    watchdog_timeout: float = 1.0          # no control tick for this long
    startup_time: float = 10.0             # sources are being proven: no source alarms yet
    clear_delay: float = 2.0

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"AlarmLimits.{f.name} must be a finite number >= 0, got {value!r}")
        if self.overrun_count < 1 or self.steering_response_time <= 0.0:
            raise ValueError("AlarmLimits: overrun_count must be >= 1 and steering_response_time > 0")


@dataclass(frozen=True, slots=True)
class AlarmInputs:
    """One tick's view for the alarms. `engaged`: the autopilot orders the gear; `turning`: a
    commanded course change is in progress; `headings` in priority order (or see AlarmMonitor)."""

    engaged: bool = False
    turning: bool = False
    heading_error: float | None = None      # α of ψ̂_lf against the set heading, rad
    turn_rate: float | None = None          # r̂, rad/s (the heading monitor's allowance for compass lags)
    headings: dict[str, float] | None = None  # latest true heading per independent source, rad
    heading_statuses: dict[str, SourceStatus] | None = None
    rate_statuses: dict[str, SourceStatus] | None = None
    rudder_order_rate: float | None = None  # rad/s, a rate gear
    rudder_order_angle: float | None = None  # rad, an angle gear
    rudder_angle: float | None = None       # measured, rad
    rudder_time: float | None = None        # when it was measured, s
    max_angle: float | None = None          # rad
    max_rate: float | None = None           # rad/s, the gear's rate (angle gear: expected movement)
    tick_duration: float | None = None      # s
    tick_period: float | None = None        # s
    last_tick_time: float | None = None     # s


@dataclass(frozen=True, slots=True)
class _Check:
    state: bool | None   # True: the fault holds; False: it does not; None: no data
    what: str = ""
    limit: str = ""


_UNKNOWN = _Check(None)


def _deg(angle: float) -> str:
    return f"{math.degrees(angle):.1f}°"


def _lim(angle: float) -> str:
    return f"{math.degrees(angle):g}°"


def _secs(seconds: float) -> str:
    return f"{seconds:.3g} s"


def _side(angle: float) -> str:
    return "starboard" if angle > 0.0 else "port"


@dataclass(slots=True)
class _Latch:
    bad_since: float | None = None
    good_since: float | None = None
    event: AlarmEvent | None = None   # the raise, while active


class _SteeringCheck:
    """Order against rudder response over a sliding window (see AlarmLimits)."""

    def __init__(self, limits: AlarmLimits) -> None:
        self.limits = limits
        # (time, order, rudder, ∫order dt since the first sample): the window's ordered
        # movement is a difference of two integrals, O(1) per tick.
        self._samples: deque[tuple[float, float, float, float]] = deque()
        self._kind: str | None = None
        self._significant = {1.0: -math.inf, -1.0: -math.inf}  # latest time of a rate order ≥ the limit, by sign

    def check(self, time: float, inp: AlarmInputs) -> _Check:
        lim = self.limits
        kind = "rate" if inp.rudder_order_rate is not None else "angle" if inp.rudder_order_angle is not None else None
        if not inp.engaged or kind is None or kind != self._kind:
            self._samples.clear()
            self._significant = {1.0: -math.inf, -1.0: -math.inf}
            self._kind = kind
        if not inp.engaged:
            return _Check(False, "autopilot disengaged")
        if inp.rudder_time is not None and time - inp.rudder_time > lim.steering_feedback_timeout:
            self._samples.clear()
            return _Check(True, f"no rudder angle for {_secs(time - inp.rudder_time)}",
                          f"limit {_secs(lim.steering_feedback_timeout)}")
        if kind is None or inp.rudder_angle is None:
            return _UNKNOWN
        order = inp.rudder_order_rate if kind == "rate" else inp.rudder_order_angle
        samples = self._samples
        cumulative = 0.0
        if samples:
            last_time, last_order, _, last_cumulative = samples[-1]
            cumulative = last_cumulative + last_order * (time - last_time)
        samples.append((time, order, inp.rudder_angle, cumulative))
        if kind == "rate" and abs(order) >= lim.steering_min_order_rate:
            self._significant[math.copysign(1.0, order)] = time
        window = lim.steering_response_time
        while len(samples) > 2 and samples[1][0] <= time - window:
            samples.popleft()  # keep one sample at or before the window's start
        start_time, start_order, rudder0, start_cumulative = samples[0]
        span = time - start_time
        if span < window:
            return _UNKNOWN
        if kind == "rate":
            ordered = cumulative - start_cumulative
            if self._significant[-math.copysign(1.0, ordered)] >= start_time:
                # The order reversed within the window: the rudder's lag would read as a fault.
                return _UNKNOWN
            target = rudder0 + ordered
            if inp.max_angle is not None:
                target = min(max(target, -inp.max_angle), inp.max_angle)  # the stops end the movement
            expected = target - rudder0
            if abs(expected) < lim.steering_min_order_rate * span:
                return _UNKNOWN  # nothing to judge the gear by
        else:
            sign = 1.0 if start_order > rudder0 else -1.0
            ahead = min(sign * (u - rudder0) for _, u, _, _ in samples)
            if ahead < lim.steering_min_order_angle:
                return _UNKNOWN
            if inp.max_rate is not None:
                ahead = min(ahead, inp.max_rate * span)
            expected = sign * ahead
        moved = inp.rudder_angle - rudder0
        along = math.copysign(1.0, expected) * moved
        ordered_text = f"an order of {_deg(abs(expected))} to {_side(expected)} in {_secs(span)}"
        if along < -lim.steering_min_movement:
            return _Check(True, f"rudder moved {_deg(abs(moved))} to {_side(moved)} against {ordered_text}",
                          "wrong direction")
        if along < lim.steering_min_movement:
            return _Check(True, f"rudder moved {_deg(abs(moved))} on {ordered_text}", "no movement")
        if along < lim.steering_min_rate_fraction * abs(expected):
            return _Check(True, f"rudder moved {_deg(along)} on {ordered_text}",
                          f"too slow: limit {lim.steering_min_rate_fraction:.0%} of the order")
        return _Check(False, f"rudder moved {_deg(along)} on {ordered_text}")


class LowPass:
    """First-order low-pass on an irregular time grid (exact for a held input); `circular` for an
    angle difference in (−π, π]. τ = 0 passes the input through; a repeated time holds the value."""

    __slots__ = ("circular", "value", "time")

    def __init__(self, circular: bool = False) -> None:
        self.circular = circular
        self.value: float | None = None
        self.time: float | None = None

    def step(self, time: float, value: float, tau: float) -> float:
        if self.value is None or self.time is None or tau <= 0.0:
            self.value = value
        elif time > self.time:
            weight = 1.0 - math.exp(-(time - self.time) / tau)
            change = wrap_pi(value - self.value) if self.circular else value - self.value
            self.value = self.value + weight * change
            if self.circular:
                self.value = wrap_pi(self.value)
        if self.time is None or time > self.time:
            self.time = time
        return self.value


class AlarmMonitor:
    """Evaluates every alarm each tick. `priorities`: the heading monitor's source order (else
    the order of `AlarmInputs.headings`)."""

    def __init__(self, limits: AlarmLimits | None = None, priorities: list[str] | None = None) -> None:
        self._limits = limits if limits is not None else AlarmLimits()
        self.priorities = list(priorities) if priorities is not None else None
        self._latches: dict[tuple[AlarmId, str | None], _Latch] = {}
        self._steering = _SteeringCheck(self._limits)
        self._overruns: deque[tuple[float, float]] = deque()  # (tick time, duration)
        self._last_overrun_tick: float | None = None
        self._start: float | None = None
        self._reported: dict[tuple[AlarmId, str | None], _Check] = {}
        # The heading monitor: a low-pass per pair of sources compared and one for |r̂|.
        self._pair_filters: dict[tuple[str, str], LowPass] = {}
        self._turn_rate_filter = LowPass()

    @property
    def limits(self) -> AlarmLimits:
        return self._limits

    @limits.setter
    def limits(self, limits: AlarmLimits) -> None:
        """New limits (a reload) apply from the next evaluate, to every check; latched states and
        the steering window carry on."""
        self._limits = limits
        self._steering.limits = limits  # the steering check reads its own copy

    def report(self, alarm: AlarmId, source: str | None, bad: bool, reason: str) -> None:
        """A condition a backend watches (CAN bus-off, a silent flight controller, the recorder):
        from any thread; raised or cleared by the next tick's `evaluate`, with no delay."""
        self._reported[(alarm, source)] = _Check(bad, reason)  # one dict store: atomic

    def is_raised(self, alarm: AlarmId, source: str | None) -> bool:
        """The alarm for this source is up (from any thread: one dict lookup)."""
        latch = self._latches.get((alarm, source))
        return latch is not None and latch.event is not None

    @property
    def active(self) -> dict[AlarmId, AlarmEvent]:
        """One raise event per active alarm (the earliest, where several sources are failed)."""
        result: dict[AlarmId, AlarmEvent] = {}
        for (alarm, _), latch in self._latches.items():
            if latch.event is not None and (alarm not in result or latch.event.time < result[alarm].time):
                result[alarm] = latch.event
        return result

    @property
    def active_events(self) -> dict[tuple[AlarmId, str | None], AlarmEvent]:
        return {key: latch.event for key, latch in self._latches.items() if latch.event is not None}

    def evaluate(self, time: float, inputs: AlarmInputs) -> list[AlarmEvent]:
        lim = self.limits
        if self._start is None:
            self._start = time
        starting = time - self._start < lim.startup_time  # SourceHealth needs its recovery time first
        checks: list[tuple[AlarmId, str | None, _Check, float]] = [
            (AlarmId.OFF_HEADING, None, self._off_heading(inputs), lim.off_heading_delay),
            (AlarmId.HEADING_MONITOR, None, self._heading_monitor(time, inputs), lim.heading_monitor_delay),
        ]
        for alarm, statuses, delay in ((AlarmId.HEADING_SOURCE_FAILURE, inputs.heading_statuses, lim.heading_source_delay),
                                       (AlarmId.RATE_GYRO_FAILURE, inputs.rate_statuses, lim.rate_gyro_delay)):
            for name, status in (statuses or {}).items():
                check = _Check(False, f"{name} healthy") if status.healthy \
                    else _UNKNOWN if starting else _Check(True, f"{name}: {status.reason}")
                checks.append((alarm, name, check, delay))
        checks += [
            (AlarmId.STEERING_FAILURE, None, self._steering.check(time, inputs), lim.steering_delay),
            (AlarmId.RUDDER_LIMIT, None, self._rudder_limit(inputs), lim.rudder_limit_delay),
            (AlarmId.LOOP_OVERRUN, None, self._loop_overrun(time, inputs), 0.0),
            (AlarmId.WATCHDOG, None, self._watchdog(time, inputs), 0.0),
            (AlarmId.NO_HEADING, None, _UNKNOWN if starting else self._no_heading(inputs), lim.no_heading_delay),
        ]
        checks += [(alarm, source, check, 0.0) for (alarm, source), check in list(self._reported.items())]
        events = []
        for alarm, source, check, delay in checks:
            event = self._step(time, alarm, source, check, delay)
            if event is not None:
                events.append(event)
                log.log(logging.WARNING if event.raised else logging.INFO, "alarm %s %s: %s", alarm.value,
                        "raised" if event.raised else "cleared", event.reason)
        return events

    def _step(self, time: float, alarm: AlarmId, source: str | None, check: _Check, delay: float) -> AlarmEvent | None:
        latch = self._latches.setdefault((alarm, source), _Latch())
        if check.state is None:
            if latch.event is None:
                latch.bad_since = None   # the delay starts again when data returns
            latch.good_since = None
            return None
        if check.state:
            latch.good_since = None
            if latch.bad_since is None:
                latch.bad_since = time
            held = time - latch.bad_since
            if latch.event is not None or held < delay:
                return None
            reason = check.what + (f" for {_secs(held)}" if delay > 0.0 else "")
            latch.event = AlarmEvent(time, alarm, True, reason + (f" ({check.limit})" if check.limit else ""), source)
            return latch.event
        if latch.good_since is None:
            latch.good_since = time
        if latch.event is None:
            # Not for the heading monitor: a lagging magnetic card against a gyrocompass in a short
            # steep sea differs in bursts with sub-second gaps, which a tolerance would join up.
            tolerance = 0.0 if alarm is AlarmId.HEADING_MONITOR else DIP_TOLERANCE
            if latch.bad_since is not None and time - latch.good_since >= tolerance:
                latch.bad_since = None  # good for long enough: the next fault starts its delay afresh
            return None
        latch.bad_since = None
        held = time - latch.good_since
        if held < self.limits.clear_delay:
            return None
        latch.event = None
        return AlarmEvent(time, alarm, False, check.what + (f" for {_secs(held)}" if held > 0.0 else ""), source)

    # ------------------------------------------------------------------ conditions

    def _off_heading(self, inp: AlarmInputs) -> _Check:
        limit = self.limits.off_heading_limit
        if not inp.engaged:
            return _Check(False, "autopilot disengaged")
        if inp.turning:
            return _Check(False, "course change in progress (off-heading suppressed)")
        if inp.heading_error is None:
            return _UNKNOWN
        alpha = inp.heading_error
        if abs(alpha) > limit:
            return _Check(True, f"off heading {_deg(abs(alpha))} to {_side(alpha)}", f"limit {_lim(limit)}")
        return _Check(False, f"heading error {_deg(abs(alpha))} within {_lim(limit)}")

    def _heading_monitor(self, time: float, inp: AlarmInputs) -> _Check:
        if not inp.headings:
            return _UNKNOWN
        statuses = inp.heading_statuses or {}
        order = self.priorities if self.priorities is not None else list(inp.headings)
        usable = [n for n in order if n in inp.headings and (n not in statuses or statuses[n].healthy)]
        if len(usable) < 2:
            return _UNKNOWN
        pair = (usable[0], usable[1])
        first, second = pair
        # Each pair keeps its own filter, so a moment's flap of the second source does not restart it.
        difference_filter = self._pair_filters.setdefault(pair, LowPass(circular=True))
        difference = abs(difference_filter.step(time, wrap_pi(inp.headings[first] - inp.headings[second]),
                                                self.limits.heading_monitor_filter))
        limit = self.limits.heading_monitor_limit
        text = f"{first} and {second} differ by {_deg(difference)}"
        if inp.turn_rate is not None and math.isfinite(inp.turn_rate):
            # |r̂| through the same filter: the allowance is for a turn, not for one wave's yaw rate.
            turn_rate = self._turn_rate_filter.step(time, abs(inp.turn_rate), self.limits.heading_monitor_filter)
            allowance = turn_rate * self.limits.heading_monitor_lag
            if difference > limit and difference <= limit + allowance:
                return _Check(False, f"{text}, within the lag allowance of a {_deg(turn_rate)}/s turn")
        return _Check(difference > limit, text, f"limit {_lim(limit)}")

    def _rudder_limit(self, inp: AlarmInputs) -> _Check:
        if not inp.engaged:
            return _Check(False, "autopilot disengaged")
        if inp.rudder_angle is None or inp.max_angle is None:
            return _UNKNOWN
        margin = self.limits.rudder_limit_margin
        delta = inp.rudder_angle
        text = f"rudder at {_deg(abs(delta))} {_side(delta)}"
        return _Check(abs(delta) >= inp.max_angle - margin, text,
                      f"limit {_lim(inp.max_angle)}, margin {_lim(margin)}")

    def _loop_overrun(self, time: float, inp: AlarmInputs) -> _Check:
        lim = self.limits
        if inp.tick_duration is None or inp.tick_period is None:
            return _UNKNOWN
        tick = inp.last_tick_time if inp.last_tick_time is not None else time
        if inp.tick_duration > inp.tick_period and tick != self._last_overrun_tick:
            self._overruns.append((tick, inp.tick_duration))
            self._last_overrun_tick = tick  # a supervisor's extra evaluate() must not count it twice
        while self._overruns and self._overruns[0][0] <= time - lim.overrun_window:
            self._overruns.popleft()
        count = len(self._overruns)
        longest = max((d for _, d in self._overruns), default=0.0)
        text = (f"{count} ticks over their {inp.tick_period * 1e3:.0f} ms period in {_secs(lim.overrun_window)}"
                f" (longest {longest * 1e3:.0f} ms; limit {lim.overrun_count})")
        return _Check(count >= lim.overrun_count, text)

    def _watchdog(self, time: float, inp: AlarmInputs) -> _Check:
        if inp.last_tick_time is None:
            return _UNKNOWN
        gap = time - inp.last_tick_time
        timeout = self.limits.watchdog_timeout
        return _Check(gap > timeout, f"last control tick {_secs(gap)} ago (limit {_secs(timeout)})")

    @staticmethod
    def _no_heading(inp: AlarmInputs) -> _Check:
        if inp.heading_statuses is None:
            return _UNKNOWN
        if any(status.healthy for status in inp.heading_statuses.values()):
            return _Check(False, "a valid heading source")
        failed = ", ".join(f"{name}: {status.reason}" for name, status in inp.heading_statuses.items())
        return _Check(True, f"no valid heading source ({failed or 'none configured'})")
