"""Alarms (daemon/alarms.py): each raised by the fault it names, cleared when it goes, and none
raised by a long fault-free stream. The stream is synthetic and seeded: a small heading error,
three sources fed through real SourceHealth objects, a rate gear with a servo lag that follows a
rudder-seeking order, and tick durations well under the period."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pytest

from minorsky.daemon.alarms import AlarmEvent, AlarmId, AlarmInputs, AlarmLimits, AlarmMonitor
from minorsky.estimation.angles import wrap_2pi
from minorsky.estimation.health import SourceHealth, SourceStatus
from minorsky.estimation.readings import Measures

DT = 0.05                      # 20 Hz control tick
MAX_ANGLE = math.radians(35.0)
GEAR_RATE = math.radians(2.5)  # rad/s
SERVO_LAG = 0.3                # s
DEG = math.radians(1.0)


def clip(value: float, limit: float) -> float:
    return min(max(value, -limit), limit)


@dataclass
class Stream:
    """A fault-free ship at 20 Hz, with faults switched on by name over [start, end)."""

    seed: int
    faults: dict[str, tuple[float, float]] = field(default_factory=dict)
    supervisor_every: int = 5   # while the loop is stalled, a supervisor evaluates every 5 ticks

    def __post_init__(self) -> None:
        streams = [np.random.default_rng(s) for s in np.random.SeedSequence(self.seed).spawn(5)]
        self.rng_heading, self.rng_sensors, self.rng_rudder, self.rng_tick, self.rng_target = streams
        self.amplitudes = (self.rng_heading.uniform(0.3, 0.6, 3) * DEG).tolist()
        self.omegas = self.rng_heading.uniform(0.05, 0.3, 3).tolist()
        self.phases = self.rng_heading.uniform(0.0, 2 * math.pi, 3).tolist()
        self.health = {
            "gyrocompass": SourceHealth("gyrocompass", Measures.HEADING),
            "magnetic": SourceHealth("magnetic", Measures.HEADING, timeout=2.0),
            "rate_gyro": SourceHealth("rate_gyro", Measures.RATE),
        }
        self.monitor = AlarmMonitor(AlarmLimits(), priorities=["gyrocompass", "magnetic"])
        self.rudder = self.rudder_rate = 0.0
        self.rudder_measured = 0.0
        self.target = 0.0
        self.latest: dict[str, float] = {}
        self.last_tick: float | None = None
        self.events: list[AlarmEvent] = []
        self.turn_heading = 0.0
        self.rudder_extremes = [0.0, 0.0]
        self.north_crossings = self.repeats = 0

    def on(self, name: str, time: float) -> bool:
        span = self.faults.get(name)
        return span is not None and span[0] <= time < span[1]

    def heading_error(self, t: float) -> tuple[float, float, float]:
        """α, α̇, α̈ of the low-frequency heading about a set heading of 000° (wraps 0/360)."""
        alpha = rate = rate_rate = 0.0
        for a, w, p in zip(self.amplitudes, self.omegas, self.phases):
            sin, cos = math.sin(w * t + p), math.cos(w * t + p)
            alpha, rate, rate_rate = alpha + a * sin, rate + a * w * cos, rate_rate - a * w * w * sin
        return alpha, rate, rate_rate

    def step(self, k: int) -> None:
        t = k * DT
        alpha, rate, rate_rate = self.heading_error(t)
        turning = self.on("turn", t)
        if turning:  # a commanded course change at 0.25°/s; α is against the moving reference
            self.turn_heading += 0.25 * DEG * DT
            rate += 0.25 * DEG
        psi = wrap_2pi(self.turn_heading + alpha)
        noise = self.rng_sensors.normal(size=3)
        if k % 2 == 0 and not self.on("gyro_silent", t) and not self.on("headings_silent", t):
            value = round(math.degrees(psi + 0.1 * DEG * noise[0]), 1) * DEG  # 0.1° resolution
            if self.on("gyro_frozen", t):
                value = self.latest.get("gyrocompass", value)
            self.reading("gyrocompass", t, wrap_2pi(value), not self.on("gyro_invalid", t))
        if k % 4 == 0 and not self.on("headings_silent", t):
            offset = 7.0 * DEG if self.on("magnetic_offset", t) else 1.0 * DEG  # a residual deviation
            self.reading("magnetic", t, wrap_2pi(psi + offset + 0.5 * DEG * noise[1]), True)
        if not self.on("rate_silent", t):
            self.reading("rate_gyro", t, rate + 0.03 * DEG * noise[2], True)

        # The order seeks a rudder target that changes every 12 s, as course keeping would.
        if k % 240 == 0:
            self.target = self.rng_target.uniform(-15.0, 15.0) * DEG
        if self.on("hard_over", t):
            self.target = 40.0 * DEG
        order = clip(0.5 * (self.target - self.rudder_measured), GEAR_RATE)
        self.gear(t, order)

        tick_duration = 0.002 + self.rng_tick.exponential(0.0005)
        if self.on("overrun", t):
            tick_duration = 0.070
        if self.on("stall", t):  # the loop is stuck: only a supervisor looks at the last tick
            if k % self.supervisor_every == 0:
                self.events += self.monitor.evaluate(t, AlarmInputs(last_tick_time=self.last_tick))
            return
        self.last_tick = t
        heading_statuses = {name: self.health[name].status(t, abs(rate)) for name in ("gyrocompass", "magnetic")}
        offset = 8.0 * DEG if self.on("off_heading", t) else 0.0
        inputs = AlarmInputs(
            engaged=True, turning=turning,
            heading_error=alpha + offset + 0.1 * DEG * self.rng_sensors.normal(),
            headings={name: self.latest[name] for name in ("gyrocompass", "magnetic") if name in self.latest},
            heading_statuses=heading_statuses,
            rate_statuses={"rate_gyro": self.health["rate_gyro"].status(t, abs(rate_rate))},
            rudder_order_rate=order, rudder_angle=self.rudder_measured, rudder_time=t,
            max_angle=MAX_ANGLE, tick_duration=tick_duration, tick_period=DT, last_tick_time=t,
        )
        self.events += self.monitor.evaluate(t, inputs)

    def reading(self, name: str, t: float, value: float, valid: bool) -> None:
        previous = self.latest.get(name)
        if name == "gyrocompass" and previous is not None:
            self.repeats += value == previous
            self.north_crossings += abs(value - previous) > math.pi
        self.latest[name] = value
        self.health[name].observe(t, value, valid)
        self.health[name].accepted(t)

    def gear(self, t: float, order: float) -> None:
        """A rate gear: its rudder rate follows the order with a servo lag, limited and stopped."""
        if self.on("gear_reversed", t):
            order = -order          # wired the wrong way round (the seed's condition 3)
        elif self.on("gear_stuck", t):
            order = 0.0
        elif self.on("gear_slow", t):
            order *= 0.15
        self.rudder_rate += (order - self.rudder_rate) * DT / SERVO_LAG
        self.rudder_rate = clip(self.rudder_rate, GEAR_RATE)
        self.rudder = clip(self.rudder + self.rudder_rate * DT, MAX_ANGLE)
        self.rudder_extremes = [min(self.rudder_extremes[0], self.rudder), max(self.rudder_extremes[1], self.rudder)]
        if round(t / DT) % 2 == 0:  # a 10 Hz rudder sensor, 0.1° noise
            self.rudder_measured = self.rudder + 0.1 * DEG * self.rng_rudder.normal()

    def run(self, duration: float) -> list[AlarmEvent]:
        for k in range(round(duration / DT)):
            self.step(k)
        return self.events


def raised(events: list[AlarmEvent]) -> list[tuple[AlarmId, str | None]]:
    return sorted({(e.alarm, e.source) for e in events if e.raised})


def first(events: list[AlarmEvent], alarm: AlarmId, is_raised: bool) -> AlarmEvent:
    return next(e for e in events if e.alarm is alarm and e.raised is is_raised)


@pytest.mark.parametrize("seed", [11, 12])
def test_no_alarm_in_a_long_fault_free_stream(seed):
    stream = Stream(seed)
    events = stream.run(900.0)
    assert events == []
    assert stream.monitor.active == {}
    # The stream exercised what the alarms look at: the rudder went far both ways, the
    # heading crossed north, the gyrocompass repeated values (0.1° resolution) without alarm.
    assert stream.rudder_extremes[0] < -10 * DEG and stream.rudder_extremes[1] > 10 * DEG
    assert stream.north_crossings > 10
    assert stream.repeats > 100


START, END = 60.0, 120.0


@pytest.mark.parametrize("fault, alarm, source, delay, clears_within", [
    ("off_heading", AlarmId.OFF_HEADING, None, 10.0, 3.0),
    # 10 s delay + the 2 s difference filter's 2.2 s to carry a 1° → 7° step past the 5° limit.
    ("magnetic_offset", AlarmId.HEADING_MONITOR, None, 12.2, 5.0),
    ("gyro_silent", AlarmId.HEADING_SOURCE_FAILURE, "gyrocompass", 2.0, 8.0),
    ("gyro_invalid", AlarmId.HEADING_SOURCE_FAILURE, "gyrocompass", 1.0, 8.0),
    ("rate_silent", AlarmId.RATE_GYRO_FAILURE, "rate_gyro", 2.0, 8.0),
    ("overrun", AlarmId.LOOP_OVERRUN, None, 0.1, 12.0),
    ("stall", AlarmId.WATCHDOG, None, 1.05, 2.5),
])
def test_each_alarm_is_raised_by_its_fault_and_cleared_after(fault, alarm, source, delay, clears_within):
    events = Stream(21, {fault: (START, END)}).run(END + 30.0)
    assert raised(events) == [(alarm, source)]
    up, down = first(events, alarm, True), first(events, alarm, False)
    assert START + delay * 0.9 <= up.time <= START + delay + 1.5
    assert END <= down.time <= END + clears_within
    assert any(ch.isdigit() for ch in up.reason)


def test_off_heading_reason_and_suppressed_while_turning():
    events = Stream(22, {"off_heading": (START, END)}).run(END)
    up = first(events, AlarmId.OFF_HEADING, True)
    assert "off heading 8." in up.reason and "limit 5°" in up.reason and "for 10 s" in up.reason
    # A commanded turn suppresses it, and clears it if the turn starts while it is raised.
    assert Stream(22, {"off_heading": (START, END), "turn": (START - 1.0, END)}).run(END + 30.0) == []
    events = Stream(22, {"off_heading": (START, END + 30.0), "turn": (START + 20.0, END + 30.0)}).run(END)
    assert [e.raised for e in events] == [True, False]
    assert "course change" in events[1].reason


def test_heading_monitor_across_north():
    limits = AlarmLimits(heading_monitor_delay=0.0, clear_delay=0.0, heading_monitor_filter=0.0)
    monitor = AlarmMonitor(limits)
    statuses = {"gyrocompass": SourceStatus(True), "magnetic": SourceStatus(True)}
    close = AlarmInputs(headings={"gyrocompass": math.radians(359.0), "magnetic": math.radians(1.0)},
                        heading_statuses=statuses)
    apart = AlarmInputs(headings={"gyrocompass": math.radians(357.0), "magnetic": math.radians(3.0)},
                        heading_statuses=statuses)
    assert [e.alarm for e in monitor.evaluate(0.0, close)] == []
    (event,) = monitor.evaluate(1.0, apart)
    assert event.alarm is AlarmId.HEADING_MONITOR and "6.0°" in event.reason
    assert [e.raised for e in monitor.evaluate(2.0, close)] == [False]
    # A failed source is left out of the comparison: the next one is compared instead.
    three = {"gyrocompass": math.radians(357.0), "magnetic": math.radians(3.0), "gnss": math.radians(357.5)}
    failed = dict(statuses, magnetic=SourceStatus(False, "timeout", 1.0), gnss=SourceStatus(True))
    monitor = AlarmMonitor(limits, priorities=["gyrocompass", "magnetic", "gnss"])
    assert not [e for e in monitor.evaluate(0.0, AlarmInputs(headings=three, heading_statuses=failed))
                if e.alarm is AlarmId.HEADING_MONITOR]


@pytest.mark.parametrize("fault, words", [
    ("gear_reversed", "wrong direction"),
    ("gear_stuck", "no movement"),
    ("gear_slow", "too slow"),
])
def test_steering_failure_kinds(fault, words):
    events = Stream(23, {fault: (START, END)}).run(END + 30.0)
    # A reversed gear runs the rudder into its stop as well.
    also = [(AlarmId.RUDDER_LIMIT, None)] if fault == "gear_reversed" else []
    assert raised(events) == sorted([(AlarmId.STEERING_FAILURE, None)] + also)
    up = first(events, AlarmId.STEERING_FAILURE, True)
    assert words in up.reason
    # The order starts at 60 s (a new rudder target); the window may begin a little earlier.
    assert START + 3.0 <= up.time <= START + 10.0
    assert first(events, AlarmId.STEERING_FAILURE, False).time > END


def test_frozen_gyrocompass_during_a_turn_but_not_when_steady():
    events = Stream(24, {"gyro_frozen": (START, END), "turn": (START, END)}).run(END + 30.0)
    assert raised(events) == [(AlarmId.HEADING_SOURCE_FAILURE, "gyrocompass")]
    up = first(events, AlarmId.HEADING_SOURCE_FAILURE, True)
    # frozen_time (10 s) of evidence that the value should move, from when the turn shows, + 1 s delay
    assert "frozen value" in up.reason and START + 10.0 <= up.time <= START + 16.0
    assert first(events, AlarmId.HEADING_SOURCE_FAILURE, False).time > END
    # Frozen on a steady ship (no evidence it should change): no alarm.
    assert Stream(24, {"gyro_frozen": (START, START + 30.0)}).run(END) == []


def test_no_heading_and_each_source_failure():
    events = Stream(25, {"headings_silent": (START, END)}).run(END + 30.0)
    assert raised(events) == [(AlarmId.HEADING_SOURCE_FAILURE, "gyrocompass"),
                              (AlarmId.HEADING_SOURCE_FAILURE, "magnetic"), (AlarmId.NO_HEADING, None)]
    no_heading = first(events, AlarmId.NO_HEADING, True)
    assert "gyrocompass: timeout" in no_heading.reason and "magnetic: timeout" in no_heading.reason
    assert no_heading.time <= START + 2.5
    assert first(events, AlarmId.NO_HEADING, False).time > END


def test_rudder_limit_when_held_hard_over():
    events = Stream(26, {"hard_over": (START, END)}).run(END + 30.0)
    assert raised(events) == [(AlarmId.RUDDER_LIMIT, None)]
    up = first(events, AlarmId.RUDDER_LIMIT, True)
    assert "starboard" in up.reason and "limit 35°" in up.reason
    assert START + 5.0 <= up.time <= START + 30.0


def test_overrun_needs_n_in_the_window():
    limits = AlarmLimits(overrun_count=3, overrun_window=10.0, clear_delay=0.0)
    monitor = AlarmMonitor(limits)
    over = AlarmInputs(tick_duration=0.06, tick_period=0.05)
    under = AlarmInputs(tick_duration=0.01, tick_period=0.05)
    times = [0.0, 4.0, 11.0, 15.0]   # never three in any 10 s
    assert all(monitor.evaluate(t, over) == [] for t in times)
    assert monitor.evaluate(16.0, over)[0].raised
    assert monitor.evaluate(20.0, under) == []
    assert not monitor.evaluate(21.5, under)[0].raised


def test_missing_data_holds_the_state():
    monitor = AlarmMonitor(AlarmLimits(off_heading_delay=1.0, clear_delay=1.0))
    off = AlarmInputs(engaged=True, heading_error=0.2)
    assert monitor.evaluate(0.0, off) == [] and monitor.evaluate(1.0, off)[0].raised
    for t in (2.0, 5.0, 9.0):
        assert monitor.evaluate(t, AlarmInputs(engaged=True)) == []
    assert AlarmId.OFF_HEADING in monitor.active
    assert monitor.evaluate(10.0, AlarmInputs(engaged=False)) == []
    assert monitor.evaluate(11.0, AlarmInputs(engaged=False))[0].reason.startswith("autopilot disengaged")
    assert monitor.active == {}


def test_limits_are_validated():
    with pytest.raises(ValueError, match="off_heading_delay"):
        AlarmLimits(off_heading_delay=-1.0)
    assert AlarmId("no_heading") is AlarmId.NO_HEADING


def _stuck_gear_raised_at(monitor: AlarmMonitor, until: float) -> float | None:
    """A rate order of 2°/s that the rudder never follows; when the steering alarm is raised."""
    for i in range(int(until * 10)):
        t = i * 0.1
        inputs = AlarmInputs(engaged=True, rudder_order_rate=2.0 * DEG, rudder_angle=0.0, rudder_time=t,
                             max_angle=35.0 * DEG)
        if any(e.alarm is AlarmId.STEERING_FAILURE and e.raised for e in monitor.evaluate(t, inputs)):
            return t
    return None


def test_new_limits_apply_to_the_steering_check_too():
    # A reload sets `limits` on the running monitor: the steering window must take it as well.
    assert 5.0 <= _stuck_gear_raised_at(AlarmMonitor(AlarmLimits(steering_response_time=5.0)), 40.0) <= 7.0
    monitor = AlarmMonitor(AlarmLimits(steering_response_time=5.0))
    monitor.limits = AlarmLimits(steering_response_time=20.0)
    raised_at = _stuck_gear_raised_at(monitor, 40.0)
    assert raised_at is not None and 20.0 <= raised_at <= 22.0
    assert monitor.limits.steering_response_time == 20.0


def test_a_condition_hovering_at_its_limit_still_raises_after_its_delay():
    """Noise dips of one sample below the limit must not restart the delay (they did: an
    off-heading of 5.1° with 0.2° noise was never raised)."""
    limits = AlarmLimits()
    monitor = AlarmMonitor(limits)
    over, under = limits.off_heading_limit + math.radians(0.1), limits.off_heading_limit - math.radians(0.1)
    raised_at = None
    for k in range(int(40.0 / DT)):
        t = k * DT
        error = under if k % 10 == 9 else over  # every 10th sample dips below the limit
        for event in monitor.evaluate(t, AlarmInputs(engaged=True, turning=False, heading_error=error)):
            if event.alarm is AlarmId.OFF_HEADING and event.raised and raised_at is None:
                raised_at = t
    assert raised_at is not None and abs(raised_at - limits.off_heading_delay) < 0.5
    # Good for longer than the tolerance, the delay starts afresh.
    monitor = AlarmMonitor(limits)
    events = []
    for k in range(int(60.0 / DT)):
        t = k * DT
        error = over if (t % 12.0) < 8.0 else under  # 8 s over, 4 s under: never the 10 s delay
        events += monitor.evaluate(t, AlarmInputs(engaged=True, turning=False, heading_error=error))
    assert not any(e.alarm is AlarmId.OFF_HEADING for e in events)


def test_the_heading_monitor_allows_the_compasses_lag_difference_in_a_turn():
    """A magnetic compass lagging a gyrocompass by ~2 s reads 6–7° behind it in a 3°/s turn, with
    nothing wrong (it raised the monitor on the fast boat); on a steady course 8° still raises it."""
    limits = AlarmLimits()
    status = SourceStatus(True)
    def run(turn_rate: float) -> list[AlarmEvent]:
        monitor = AlarmMonitor(limits, ["gyrocompass", "magnetic"])
        events = []
        for k in range(int(30.0 / DT)):
            headings = {"gyrocompass": math.radians(100.0), "magnetic": math.radians(92.0)}
            events += monitor.evaluate(k * DT, AlarmInputs(headings=headings, turn_rate=turn_rate,
                                                           heading_statuses={n: status for n in headings}))
        return [e for e in events if e.alarm is AlarmId.HEADING_MONITOR]
    assert run(math.radians(3.0)) == []
    raised = run(0.0)
    assert raised and raised[0].raised and "differ by 8" in raised[0].reason
    assert run(math.radians(1.0)) != []   # 8° is beyond 5° + 1°/s × 2.5 s
