"""The heading monitor on a quick hull in a seaway: the difference between a gyrocompass and a
damped magnetic card is low-passed before it is compared (`[alarms] heading_monitor_filter_s`).

On the 12 m boat in SS4–6 the card's damping makes the two differ by the wave yaw's fast part
(±3.5–5°, a quarter to nearly half of the time past the 5° limit with nothing wrong), so a real
10° offset kept dipping under the limit and was never alarmed (the autopilot followed it).
Fake-clock daemon (tests/fake_clock_rig.py)."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from fake_clock_rig import Rig, engaged_fast_boat


def _heading_monitor_raised(rig: Rig, since: int) -> list[float]:
    return [e.time for e in list(rig.daemon.supervisor.events)[since:] if e.alarm.value == "heading_monitor" and e.raised]


@pytest.mark.parametrize(("filter_s", "raised"), [(None, True), (0.0, False)])
def test_a_10_degree_offset_is_alarmed_in_a_seaway(tmp_path: Path, filter_s: float | None, raised: bool) -> None:
    alarms = "" if filter_s is None else f"[alarms]\nheading_monitor_filter_s = {filter_s}\n"
    rig = engaged_fast_boat(tmp_path, 4, alarms)
    since = len(rig.daemon.supervisor.events)
    rig.filters.append(lambda source, value: (value + math.radians(10.0)) % (2 * math.pi)
                       if source == "gyrocompass" else value)
    start = rig.time
    rig.step(60.0)
    times = _heading_monitor_raised(rig, since)
    assert bool(times) == raised  # without the filter (the old monitor) it never is
    if raised:
        assert times[0] - start < 40.0


@pytest.mark.parametrize("sea_state", [4, 6])
def test_no_false_heading_monitor_alarm_in_a_seaway(tmp_path: Path, sea_state: int) -> None:
    rig = engaged_fast_boat(tmp_path, sea_state)
    since = len(rig.daemon.supervisor.events)
    rig.step(120.0)
    assert _heading_monitor_raised(rig, since) == []


def test_a_recording_made_before_the_filter_replays_with_the_raw_difference() -> None:
    from minorsky.daemon.config import parse_config
    from minorsky.daemon.replay import recorded_config

    recorded = parse_config({"vessel": "fast_boat"}).model_dump(mode="json")
    assert recorded["alarms"]["heading_monitor_filter_s"] == 2.0
    del recorded["alarms"]["heading_monitor_filter_s"]
    assert parse_config(recorded_config(recorded)).alarms.heading_monitor_filter_s == 0.0
    # And one made before the soft gate (gate_chi2 10.83, no soft_gate_chi2) keeps its one gate.
    recorded = parse_config({"vessel": "fast_boat", "estimator": {"gate_chi2": 10.83}}).model_dump(mode="json")
    del recorded["estimator"]["soft_gate_chi2"]
    estimator = parse_config(recorded_config(recorded)).estimator
    assert estimator.gate_chi2 == estimator.soft_gate_chi2 == 10.83
