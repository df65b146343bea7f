"""The summary metrics' arithmetic on hand-made traces."""

from __future__ import annotations

import math

import numpy as np
import pytest

from minorsky.daemon.metrics import (
    Scenario,
    SteeringTrace,
    course_change_response,
    course_keeping_mask,
    koyama_cost,
    rudder_travel_deg_per_min,
    summarise,
    wrap_pi_array,
)


def make_trace(alpha_deg: np.ndarray, rudder_deg: np.ndarray, dt: float = 1.0, ref_deg: float = 10.0,
               turning: np.ndarray | None = None, wave_deg: np.ndarray | None = None) -> SteeringTrace:
    n = alpha_deg.size
    ref = np.full(n, math.radians(ref_deg))
    return SteeringTrace(
        time=np.arange(n) * dt,
        reference_heading=ref,
        turning=np.zeros(n, bool) if turning is None else turning,
        heading_lf=np.mod(ref + np.radians(alpha_deg), 2 * math.pi),
        wave_yaw=np.zeros(n) if wave_deg is None else np.radians(wave_deg),
        rudder=np.radians(rudder_deg),
    )


def test_wrap_pi_array_range() -> None:
    wrapped = wrap_pi_array(np.array([math.pi, -math.pi, 3 * math.pi, 0.1, -0.1 + 2 * math.pi]))
    assert wrapped == pytest.approx([math.pi, math.pi, math.pi, 0.1, -0.1])


def test_rms_koyama_and_travel_by_hand() -> None:
    alpha = np.array([1.0, -1.0, 1.0, -1.0])
    rudder = np.array([0.0, 2.0, 0.0, 2.0])
    trace = make_trace(alpha, rudder, dt=20.0, ref_deg=359.5)  # across the 0/360 wrap
    summary = summarise(trace, Scenario())
    assert summary["rms_heading_error_deg"] == pytest.approx(1.0)
    assert summary["max_abs_heading_error_deg"] == pytest.approx(1.0)
    # J = mean(α² + 0.1·δ²) = 1 + 0.1·mean([0, 4, 0, 4]) = 1.2
    assert summary["koyama_cost"] == pytest.approx(1.2)
    assert koyama_cost(alpha, rudder) == pytest.approx(1.2)
    # travel: 3 moves of 2° over 60 s = 6°/min
    assert rudder_travel_deg_per_min(trace.time, trace.rudder) == pytest.approx(6.0)
    assert summary["rms_rudder_deg"] == pytest.approx(math.sqrt(2.0))
    assert summary["steady_error_deg"] is None and summary["course_change_overshoot_deg"] is None


def test_wave_yaw_reported_apart() -> None:
    wave = 2.0 * np.sin(np.arange(400) * 0.7)
    summary = summarise(make_trace(np.zeros(400), np.zeros(400), wave_deg=wave), Scenario())
    assert summary["rms_heading_error_deg"] == 0.0
    assert summary["rms_wave_yaw_deg"] == pytest.approx(math.sqrt(2.0), rel=0.02)


def test_course_keeping_mask_excludes_turn_and_recovery() -> None:
    turning = np.zeros(100, bool)
    turning[10:20] = True
    trace = make_trace(np.zeros(100), np.zeros(100), turning=turning)
    mask = course_keeping_mask(trace, recovery_s=5.0)
    assert mask[:10].all() and not mask[10:25].any() and mask[25:].all()


def test_steady_error_is_mean_of_late_window() -> None:
    alpha = np.concatenate([np.zeros(100), np.linspace(3, 1, 100), np.full(200, 1.0)])
    trace = make_trace(alpha, np.zeros(400))
    summary = summarise(trace, Scenario(wind_step_time=100.0))
    assert summary["steady_error_deg"] == pytest.approx(1.0)


def test_overshoot_and_settling() -> None:
    # Target 40°: approach from 10°, peak at 41.5°, settle at 40° from t = 150 s.
    heading = np.concatenate([np.linspace(10, 41.5, 100), np.linspace(41.5, 40, 50), np.full(100, 40.0)])
    n = heading.size
    trace = SteeringTrace(time=np.arange(n, dtype=float), reference_heading=np.radians(np.full(n, 40.0)),
                          turning=np.zeros(n, bool), heading_lf=np.radians(heading), wave_yaw=np.zeros(n), rudder=np.zeros(n))
    overshoot, settle = course_change_response(
        trace, Scenario(course_change_time=0.0, course_change=math.radians(30), course_target=math.radians(40)))
    assert overshoot == pytest.approx(1.5)
    # last sample outside ±1° is on the way down from 41.5 (at 41.0 and above)
    last_outside = np.flatnonzero(np.abs(heading - 40.0) > 1.0)[-1]
    assert settle == pytest.approx(last_outside + 1)
    # A port turn measures overshoot the other way.
    overshoot_port, _ = course_change_response(
        trace, Scenario(course_change_time=0.0, course_change=math.radians(-30), course_target=math.radians(40)))
    assert overshoot_port == pytest.approx(30.0)


def test_overshoot_is_the_turns_not_a_later_course_keeping_peak() -> None:
    # Turn ordered at 0 s, commanded turn until 100 s; peak 40.6° at 120 s; then a sea-driven 42.5°
    # excursion at 300 s, well after the recovery window (60 s): that one is course keeping.
    n = 400
    time = np.arange(n, dtype=float)
    heading = np.concatenate([np.linspace(10, 40.6, 121), np.linspace(40.6, 40, 60), np.full(n - 181, 40.0)])
    heading[300] = 42.5
    turning = time < 100.0
    trace = SteeringTrace(time=time, reference_heading=np.radians(np.full(n, 40.0)), turning=turning,
                          heading_lf=np.radians(heading), wave_yaw=np.zeros(n), rudder=np.zeros(n))
    scenario = Scenario(course_change_time=0.0, course_change=math.radians(30), course_target=math.radians(40))
    overshoot, settle = course_change_response(trace, scenario)
    assert overshoot == pytest.approx(0.6)
    assert settle == pytest.approx(301.0)  # the band is left again at 300 s: settling still sees it
    # The same excursion inside the window (at 150 s) is the turn's.
    heading[300], heading[150] = 40.0, 42.5
    trace = SteeringTrace(time=time, reference_heading=np.radians(np.full(n, 40.0)), turning=turning,
                          heading_lf=np.radians(heading), wave_yaw=np.zeros(n), rudder=np.zeros(n))
    assert course_change_response(trace, scenario)[0] == pytest.approx(2.5)
