"""A stuck instrument is found by the other instrument, not by the estimate it pulls towards
itself (daemon/supervision.py cross-checks), and a rate gyro found unhealthy stops feeding the
estimator. Fake-clock daemon on the simulated Mariner (tests/fake_clock_rig.py)."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from minorsky.estimation.health import FROZEN_VALUE, SourceHealth
from minorsky.estimation.readings import Measures

from fake_clock_rig import Rig, engaged_rig, write_config


def test_a_stuck_rate_gyro_is_found_by_the_compass_and_left_out(tmp_path: Path) -> None:
    rig = engaged_rig(tmp_path)
    rig.filters.append(lambda source, value: 0.0 if source == "rate_gyro" else value)
    rig.step(20.0)
    assert "error" not in rig.command(command="heading", degrees=85.0)
    found_at = None
    for _ in range(120):
        rig.step(1.0)
        if found_at is None and not rig.status("rate_gyro").healthy:
            found_at = rig.time
    assert found_at is not None and found_at - 60.0 <= 40.0  # within 40 s of the order to turn
    assert rig.status("rate_gyro").reason == FROZEN_VALUE
    assert "rate_gyro_failure" in rig.daemon.supervisor.active()
    fed = [reading.source for reading, _ in rig.daemon.last_result.updates]
    assert "rate_gyro" not in fed  # found unhealthy: its readings no longer reach the estimator
    # Steered on the compass alone, the ship makes the new course and holds it (before the fix
    # it swung on past 250° with the rudder hard over); 20 s on, the rudder is back near the helm
    # the sea needs (the last of the turn's counter-rudder, 10° at 180 s, has gone by then).
    assert abs(rig.true_heading_deg() - 85.0) < 2.0
    rig.step(20.0)
    assert abs(rig.true_heading_deg() - 85.0) < 1.0
    assert abs(math.degrees(rig.vessel.truth().rudder)) < 10.0


def test_a_rate_gyro_stuck_from_power_up_is_found_too(tmp_path: Path) -> None:
    # Its run starts before the bias is learned: the check re-anchors once the bias is known, so
    # a later turn still exposes it (it was found only after 155 s, the ship swung to 217°).
    rig = Rig(write_config(tmp_path))
    rig.filters.append(lambda source, value: 0.0 if source == "rate_gyro" else value)
    rig.step(20.0)
    rig.command(command="engage")
    rig.step(40.0)
    assert "error" not in rig.command(command="heading", degrees=85.0)
    for _ in range(120):
        rig.step(1.0)
        if not rig.status("rate_gyro").healthy:
            break
    assert rig.status("rate_gyro").reason == FROZEN_VALUE and rig.time <= 110.0
    rig.step(120.0)
    assert abs(rig.true_heading_deg() - 85.0) < 2.0


def test_a_frozen_compass_is_found_by_the_rate_gyro(tmp_path: Path) -> None:
    # The only compass freezes on a steady course; a course change is then ordered. The ship
    # turns (the gyro shows it) while the compass value stays bit-identical; the estimate, pulled
    # by the compass, shows too little turn for the estimate-based check (0.2°/s) to see it.
    rig = engaged_rig(tmp_path)
    frozen: dict[str, float] = {}
    rig.filters.append(lambda source, value: frozen.setdefault("v", value) if source == "gyrocompass" else value)
    rig.step(5.0)
    assert "error" not in rig.command(command="adjust", degrees=20.0)
    for _ in range(120):
        rig.step(1.0)
        if not rig.status("gyrocompass").healthy:
            break
    assert rig.status("gyrocompass").reason == FROZEN_VALUE
    assert rig.time <= 90.0                       # within 45 s of the order
    assert abs(rig.true_heading_deg() - 45.0) < 8.0  # found after a few degrees of the turn
    rig.step(2.0)  # the source alarm follows the failover's verdict
    assert {"heading_source_failure", "no_heading"} <= set(rig.daemon.supervisor.active())


def test_a_steady_ship_with_a_repeating_compass_is_not_called_frozen(tmp_path: Path) -> None:
    # At the berth: calm water, a noiseless gyrocompass at 0.1° repeats its value for minutes,
    # and the gyro's bias is not yet learned (0.03°/s here): the gyro's integral drifts, which
    # must not read as a turn. (The first cross-checks called this compass frozen after 40 s.)
    extra = ("wind_rudder_deg = 0.0\ngauss_markov_rudder_deg = 0.0\n"
             "[sim.gyrocompass]\nnoise_deg = 0.0\nresolution_deg = 0.1\n[sim.rate_gyro]\nbias_deg_s = 0.03")
    rig = Rig(write_config(tmp_path, extra=extra, sea_state=0))
    for _ in range(60):
        rig.step(10.0)
        assert rig.status("gyrocompass").healthy
    assert rig.daemon.supervisor.active() == []


TWO_COMPASSES = '[sim.magnetic]\nenabled = true\n[daemon]\nheading_sources = ["gyrocompass", "magnetic"]'


@pytest.mark.parametrize(("vessel", "sea_state"), [("mariner", 4), ("fast_boat", 6)])
def test_no_alarm_in_a_fault_free_seaway_with_course_changes(tmp_path: Path, vessel: str, sea_state: int) -> None:
    # Two compasses (the magnetic one lags), turns both ways, a heavy sea on the quick hull (its
    # wave yaw rate reaches 60°/s): no cross-check, bound or monitor may fire on healthy instruments.
    rig = Rig(write_config(tmp_path, vessel=vessel, sea_state=sea_state, extra=TWO_COMPASSES))
    rig.step(20.0)
    assert rig.command(command="engage")["mode"] == "auto"
    for k in range(40):
        rig.step(10.0)
        if k == 5:
            rig.command(command="adjust", degrees=90.0)
        if k == 22:
            rig.command(command="adjust", degrees=-170.0)
        assert all(status.healthy for status in rig.daemon.supervisor.statuses.values())
    assert [e for e in rig.daemon.supervisor.events if e.raised] == []


def test_moved_calls_an_unchanged_run_frozen_only_after_frozen_time() -> None:
    health = SourceHealth("compass", Measures.HEADING, frozen_time=10.0, recovery_time=0.0)
    for k in range(100):
        health.observe(0.1 * k, 1.0)  # bit-identical for 10 s
        status = health.status(0.1 * k, expected_change_rate=0.0, moved=True)
        assert status.healthy == (0.1 * k < 10.0 - 1e-9) or k == 0
    health.observe(10.0, 1.0)
    assert health.status(10.0, moved=True).reason == FROZEN_VALUE
    # Without the other instrument's word (and a still estimate) the same run stays healthy.
    other = SourceHealth("compass", Measures.HEADING, frozen_time=10.0, recovery_time=0.0)
    for k in range(150):
        other.observe(0.1 * k, 1.0)
        assert other.status(0.1 * k, expected_change_rate=0.0).healthy or k == 0


def test_a_steering_compass_that_jumps_is_failed_over_while_the_other_agrees(tmp_path: Path) -> None:
    rig = engaged_rig(tmp_path, extra='[sim.magnetic]\nenabled = true\n[daemon]\nheading_sources = ["gyrocompass", "magnetic"]')
    set_heading = math.degrees(rig.daemon.assembly.loop.set_heading_value)
    jump = {"deg": 30.0}
    rig.filters.append(lambda source, value: (value + math.radians(jump["deg"])) % (2 * math.pi)
                       if source == "gyrocompass" else value)
    rig.step(10.0)
    supervisor = rig.daemon.supervisor
    assert supervisor.selected == "magnetic"
    assert rig.status("gyrocompass").reason == "gated out repeatedly"
    assert rig.daemon.assembly.loop.estimator.reacquired == {}  # the jump was never taken for the ship's
    rig.step(60.0)
    assert abs(rig.true_heading_deg() - set_heading) < 2.0     # before: steered 30° off course
    jump["deg"] = 0.0  # reads right again: re-admitted (agreeing through a 10 s low-pass for 30 s), proven, preferred
    rig.step(70.0)
    assert supervisor.selected == "gyrocompass" and rig.status("gyrocompass").healthy


def test_a_compass_not_among_the_heading_sources_is_never_heard(tmp_path: Path) -> None:
    # A magnetic compass on the link but not in heading_sources: while the gyrocompass glitches
    # (its readings rejected), only listed sources may be heard (it raised KeyError and stopped).
    rig = engaged_rig(tmp_path, extra="[sim.magnetic]\nenabled = true")
    glitch = {"on": True}
    rig.filters.append(lambda source, value: (value + math.radians(20.0)) % (2 * math.pi)
                       if source == "gyrocompass" and glitch["on"] else value)
    rig.step(0.7)
    glitch["on"] = False
    rig.step(10.0)
    assert rig.daemon.mode.value == "auto"
    assert all(reading.source != "magnetic" for reading, _ in rig.daemon.last_result.updates)


@pytest.mark.parametrize(("vessel", "bias"), [("mariner", -0.5), ("frigate", 0.5)])
def test_a_coarse_compass_and_a_biased_gyro_are_not_failed(tmp_path: Path, vessel: str, bias: float) -> None:
    # A noiseless compass giving whole degrees (coarser than the configured 0.2° noise: the
    # estimator rejects some of its readings by up to half a degree) beside a second compass, and a
    # gyro with a large bias: neither those rejects nor the repeating value are a fault.
    extra = (f"[sim.gyrocompass]\nnoise_deg = 0.0\nresolution_deg = 1.0\n[sim.rate_gyro]\nbias_deg_s = {bias}\n"
             + TWO_COMPASSES)
    rig = Rig(write_config(tmp_path, vessel=vessel, sea_state=1, extra=extra))
    rig.step(20.0)
    rig.command(command="engage")
    for k in range(60):
        rig.step(20.0)
        if k == 10:
            rig.command(command="adjust", degrees=90.0)
    assert [e for e in rig.daemon.supervisor.events if e.raised and e.alarm.value != "off_heading"] == []


def test_a_healthy_witness_rejected_alike_with_the_steering_card_is_not_failed(tmp_path: Path) -> None:
    """Steering by a magnetic compass (its card lags), the gyrocompass second. After 300 s of a
    STANDBY circle in a 10° wind the engage stops the swing; the estimate falls behind the lagging
    card, so the card is disputed and the gyrocompass heard — and rejected too, although it agrees
    with the card. Both rejected alike: the estimate is off, not the witness (it was failed as
    "gated out repeatedly" 17 s after the engage)."""
    extra = ('wind_rudder_deg = 10.0\nwind_step_time_s = 120.0\n[sim.rate_gyro]\nbias_deg_s = 0.03\n'
             '[sim.magnetic]\nenabled = true\n[daemon]\nheading_sources = ["magnetic", "gyrocompass"]\n')
    rig = Rig(write_config(tmp_path, vessel="frigate", extra=extra))
    rig.step(20.0)
    rig.command(command="engage")
    rig.step(80.0)
    rig.command(command="standby")
    rig.step(300.0)
    assert abs(math.degrees(rig.vessel.truth().rate)) > 0.5          # circling when AUTO takes over
    rig.command(command="engage")
    rig.step(60.0)
    raised = [(e.alarm.value, e.source) for e in rig.daemon.supervisor.events if e.raised]
    assert ("heading_source_failure", "gyrocompass") not in raised, raised
    assert rig.status("gyrocompass").healthy
    assert rig.daemon.supervisor.selected == "magnetic"


def test_a_jump_is_failed_over_beside_a_witness_a_few_degrees_off(tmp_path: Path) -> None:
    # The magnetic compass 3° off (a residual deviation): heard in the dispute, it was rejected too
    # (a ship's R is tight), so after 10 rejects the estimator re-acquired the 30° jump and steered by
    # it. A witness rejected by less than a third of the jump's innovation now blocks the re-acquisition.
    rig = engaged_rig(tmp_path, extra='[sim.magnetic]\nenabled = true\n[daemon]\nheading_sources = ["gyrocompass", "magnetic"]')
    rig.filters.append(lambda source, value: (value + math.radians(3.0)) % (2 * math.pi)
                       if source == "magnetic" else value)
    rig.step(20.0)
    set_heading = math.degrees(rig.daemon.assembly.loop.set_heading_value)
    rig.filters.append(lambda source, value: (value + math.radians(30.0)) % (2 * math.pi)
                       if source == "gyrocompass" else value)
    rig.step(5.0)
    assert rig.daemon.supervisor.selected == "magnetic"
    assert "gyrocompass" not in rig.daemon.assembly.loop.estimator.reacquired
    rig.step(120.0)
    assert abs((rig.true_heading_deg() - set_heading + 180.0) % 360.0 - 180.0) < 6.0   # the witness's 3°, not 30°
