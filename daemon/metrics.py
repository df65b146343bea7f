"""Steering-quality metrics of a run (DESIGN.md, "Run summary").

Pure arithmetic on sampled traces so that hand-made traces can check it. Heading errors are the
low-frequency part (truth ψ_lf against the course reference): wave-frequency yaw is reported on
its own, since no rudder can or should correct it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

KOYAMA_RUDDER_WEIGHT = 0.1  # λ in J = mean(α² + λ·δ²), degrees
SETTLE_BAND_DEG = 1.0       # a course change has settled once |α| stays inside this band


@dataclass(frozen=True, slots=True)
class SteeringTrace:
    """Samples at the control tick. Angles in rad; `heading_lf`, `wave_yaw`, `rudder` are truth."""

    time: np.ndarray
    reference_heading: np.ndarray  # ψ_ref, the course reference the controller steers to
    turning: np.ndarray            # bool: the reference is in a commanded turn
    heading_lf: np.ndarray
    wave_yaw: np.ndarray
    rudder: np.ndarray


@dataclass(frozen=True, slots=True)
class Scenario:
    """When the scenario's events happen (s) and what they are."""

    wind_step_time: float | None = None       # None: no wind step in the run
    course_change_time: float | None = None   # None: no course change
    course_change: float = 0.0                # rad, signed (> 0 to starboard)
    course_target: float | None = None        # rad, the set heading after the change
    recovery_s: float = 60.0                  # samples this long after a turn are not "course keeping"


def wrap_pi_array(angle: np.ndarray) -> np.ndarray:
    """Wrap angle differences into (−π, π] element-wise."""
    wrapped = np.mod(angle + math.pi, 2.0 * math.pi)
    wrapped[wrapped == 0.0] = 2.0 * math.pi
    return wrapped - math.pi


def heading_error_deg(trace: SteeringTrace) -> np.ndarray:
    return np.degrees(wrap_pi_array(trace.heading_lf - trace.reference_heading))


def course_keeping_mask(trace: SteeringTrace, recovery_s: float) -> np.ndarray:
    """Samples not in a commanded turn nor within `recovery_s` after one ended."""
    keeping = ~trace.turning.astype(bool)
    turn_ends = np.flatnonzero(trace.turning[:-1].astype(bool) & ~trace.turning[1:].astype(bool))
    for index in turn_ends:
        end_time = trace.time[index + 1]
        keeping &= ~((trace.time >= end_time) & (trace.time < end_time + recovery_s))
    return keeping


def rms(values: np.ndarray) -> float:
    return float(math.sqrt(np.mean(np.square(values)))) if values.size else float("nan")


def rudder_travel_deg_per_min(time: np.ndarray, rudder: np.ndarray) -> float:
    minutes = (time[-1] - time[0]) / 60.0
    return float(np.sum(np.abs(np.diff(np.degrees(rudder)))) / minutes) if minutes > 0 else float("nan")


def koyama_cost(alpha_deg: np.ndarray, rudder_deg: np.ndarray) -> float:
    """J = mean(α² + λ·δ²) with α and δ in degrees (Koyama's course-keeping cost)."""
    return float(np.mean(np.square(alpha_deg) + KOYAMA_RUDDER_WEIGHT * np.square(rudder_deg)))


def steady_error_deg(trace: SteeringTrace, alpha_deg: np.ndarray, scenario: Scenario) -> float | None:
    """Mean α over the last stretch of the wind-step segment (before a course change, if any)."""
    if scenario.wind_step_time is None:
        return None
    segment_end = trace.time[-1]
    if scenario.course_change_time is not None and scenario.course_change_time > scenario.wind_step_time:
        segment_end = scenario.course_change_time
    window = min(120.0, 0.5 * (segment_end - scenario.wind_step_time))
    in_window = (trace.time >= segment_end - window) & (trace.time < segment_end)
    return float(np.mean(alpha_deg[in_window])) if np.any(in_window) else None


def course_change_response(trace: SteeringTrace, scenario: Scenario) -> tuple[float | None, float | None]:
    """(overshoot in deg beyond the target in the turn's direction, time to settle in s).

    The overshoot is taken over the turn's window: from the order until `recovery_s` after the
    commanded turn ends (the samples `course_keeping_mask` leaves out), or over the rest of the
    run if the trace marks no turn. Later excursions are course keeping in the sea, not the
    turn, and are counted in the RMS error and J. The settling time is the last exit from the
    ±SETTLE_BAND_DEG band over the rest of the run (None if the run ends outside it)."""
    if scenario.course_change_time is None or scenario.course_target is None or scenario.course_change == 0.0:
        return None, None
    after = trace.time >= scenario.course_change_time
    to_target = np.degrees(wrap_pi_array(trace.heading_lf[after] - scenario.course_target))
    direction = 1.0 if scenario.course_change > 0 else -1.0
    turning_after = np.flatnonzero(trace.turning[after].astype(bool))
    in_turn = np.ones(to_target.size, dtype=bool)
    if turning_after.size:
        turn_end = trace.time[after][turning_after[-1]]
        in_turn = trace.time[after] <= turn_end + scenario.recovery_s
    overshoot = max(0.0, float(np.max(direction * to_target[in_turn])))
    outside = np.flatnonzero(np.abs(to_target) > SETTLE_BAND_DEG)
    if outside.size == 0:
        settle = 0.0
    elif outside[-1] == to_target.size - 1:
        settle = None  # never settled within the run
    else:
        settle = float(trace.time[after][outside[-1] + 1] - scenario.course_change_time)
    return overshoot, settle


def summarise(trace: SteeringTrace, scenario: Scenario) -> dict[str, float | None]:
    """The truth-based keys of the run summary (DESIGN.md)."""
    alpha_deg = heading_error_deg(trace)
    rudder_deg = np.degrees(trace.rudder)
    keeping = course_keeping_mask(trace, scenario.recovery_s)
    overshoot, settle = course_change_response(trace, scenario)
    return {
        "rms_heading_error_deg": rms(alpha_deg[keeping]),
        "rms_wave_yaw_deg": rms(np.degrees(trace.wave_yaw)),
        "max_abs_heading_error_deg": float(np.max(np.abs(alpha_deg))),
        "rms_rudder_deg": rms(rudder_deg[keeping]),
        "rudder_travel_deg_per_min": rudder_travel_deg_per_min(trace.time, trace.rudder),
        "koyama_cost": koyama_cost(alpha_deg[keeping], rudder_deg[keeping]),
        "steady_error_deg": steady_error_deg(trace, alpha_deg, scenario),
        "course_change_overshoot_deg": overshoot,
        "course_change_settle_s": settle,
    }


TRUTH_KEYS = (
    "rms_heading_error_deg",
    "rms_wave_yaw_deg",
    "max_abs_heading_error_deg",
    "koyama_cost",
    "steady_error_deg",
    "course_change_overshoot_deg",
    "course_change_settle_s",
)
