"""Re-admission of a gated-out compass (daemon/supervision.py `_readmit_agreeing`).

A compass gated out while another steers is not fed to the estimator, so only agreement with the
steering compass can bring it back. A compass preferred to the steering one takes the helm back once
re-admitted and proven (2 s), so it must agree within the heading monitor's limit for
`[alarms] readmit_hold_s` (30 s) through a `readmit_filter_s` (10 s) low-pass; a moment's agreement was enough before, and on the quick hull in a seaway a
gyrocompass 15° off agreed with the damped magnetic card for a moment and took the helm back again
and again. A witness ranked below the steering compass is still re-admitted at a moment's agreement.
Fake-clock daemon (tests/fake_clock_rig.py).
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from fake_clock_rig import TWO_COMPASSES, Rig, engaged_fast_boat, engaged_rig, write_config

from minorsky.daemon.config import ConfigError, parse_config
from minorsky.daemon.supervision import _Readmission

READMIT_HOLD_S = 30.0   # the default [alarms] readmit_hold_s




def _offset(rig, degrees: dict[str, float]) -> None:
    rig.filters.append(lambda source, value: (value + math.radians(degrees["deg"])) % (2 * math.pi)
                       if source == "gyrocompass" else value)


def test_a_moment_of_agreement_does_not_give_a_faulty_compass_the_helm_back(tmp_path: Path) -> None:
    rig = engaged_rig(tmp_path, extra=TWO_COMPASSES)
    supervisor = rig.daemon.supervisor
    jump = {"deg": 30.0}
    _offset(rig, jump)
    rig.step(30.0)
    assert supervisor.selected == "magnetic" and not rig.status("gyrocompass").healthy
    jump["deg"] = 0.0          # right for 10 s (a raw agreement, and through the filter for a few s) ...
    rig.step(10.0)
    jump["deg"] = 30.0         # ... then off again
    for _ in range(600):
        rig.step(0.1)
        assert supervisor.selected == "magnetic"
    # Right for longer than the hold: re-admitted, proven and preferred again.
    jump["deg"] = 0.0
    rig.step(READMIT_HOLD_S + 40.0)   # the 10 s filter's way down from 30°, then the hold
    assert supervisor.selected == "gyrocompass" and rig.status("gyrocompass").healthy


def test_a_gyrocompass_jump_in_a_seaway_stays_failed_over(tmp_path: Path) -> None:
    # The fast boat in SS4, seed 2, a 15° jump of the steering gyrocompass: failed over within 30 s
    # as before; then, with a moment's agreement, it came back and steered 224 s of the next 270.
    rig = engaged_fast_boat(tmp_path, sea_state=4, seed=2)
    supervisor = rig.daemon.supervisor
    _offset(rig, {"deg": 15.0})
    rig.step(30.0)
    assert supervisor.selected == "magnetic"
    steered_by_faulty = 0
    for _ in range(2700):   # 270 s
        rig.step(0.1)
        steered_by_faulty += supervisor.selected == "gyrocompass"
    assert steered_by_faulty == 0
    assert "heading_source_failure" in supervisor.active()


def test_without_a_hold_a_moment_of_agreement_gives_it_back_as_before(tmp_path: Path) -> None:
    rig = engaged_rig(tmp_path, extra=TWO_COMPASSES + "[alarms]\nreadmit_hold_s = 0.0\nreadmit_filter_s = 0.0\n")
    supervisor = rig.daemon.supervisor
    jump = {"deg": 30.0}
    _offset(rig, jump)
    rig.step(30.0)
    assert supervisor.selected == "magnetic"
    jump["deg"] = 0.0
    rig.step(10.0)
    assert supervisor.selected == "gyrocompass"


def test_a_recording_made_before_the_hold_replays_without_it() -> None:
    from minorsky.daemon.config import parse_config
    from minorsky.daemon.replay import recorded_config

    recorded = parse_config({"vessel": "mariner"}).model_dump(mode="json", exclude_none=True)
    del recorded["alarms"]["readmit_hold_s"], recorded["alarms"]["readmit_filter_s"], recorded["lags"]["magnetic_card_s"]
    old = parse_config(recorded_config(recorded))
    assert (old.alarms.readmit_hold_s, old.alarms.readmit_filter_s, old.lags.magnetic_card_s) == (0.0, 0.0, 0.0)


def test_the_window_at_power_on_closes(tmp_path: Path) -> None:
    # A gyrocompass 15° off from 3 s after power-on is gated out at 4.5 s, inside the start-up window
    # (a moment's agreement there); the window closing must put it on the hold: it came back in the
    # swing after the 120 s wind step and steered 183 s of 300, 15° off course.
    path = write_config(tmp_path, vessel="fast_boat", sea_state=4, extra=TWO_COMPASSES)
    path.write_text(path.read_text().replace("wave_frequency_rad_s = 0.95\n", ""), encoding="utf-8")
    rig = Rig(path)
    supervisor = rig.daemon.supervisor
    rig.step(3.0)
    _offset(rig, {"deg": 15.0})
    rig.step(17.0)
    assert rig.command(command="engage")["mode"] == "auto"
    rig.step(20.0)
    steered_by_faulty = 0
    for _ in range(2800):   # to 320 s
        rig.step(0.1)
        steered_by_faulty += supervisor.selected == "gyrocompass"
    assert steered_by_faulty == 0


def test_a_healthy_compass_returns_beside_a_witness_a_few_degrees_off(tmp_path: Path) -> None:
    # The magnetic compass 3° off (a residual deviation, inside the monitor's 5°): compared within half
    # the limit, the healthy gyrocompass never came back.
    # (The deviation from the fail-over on; a witness 3° off from the start is tests/test_sensor_cross_checks.py's.)
    rig = engaged_rig(tmp_path, extra=TWO_COMPASSES)
    supervisor = rig.daemon.supervisor
    jump, deviation = {"deg": 30.0}, {"deg": 0.0}
    rig.filters.append(lambda source, value: (value + math.radians(deviation["deg"])) % (2 * math.pi)
                       if source == "magnetic" else value)
    _offset(rig, jump)
    rig.step(10.0)
    assert supervisor.selected == "magnetic"
    jump["deg"], deviation["deg"] = 0.0, 3.0
    rig.step(READMIT_HOLD_S + 40.0)
    assert supervisor.selected == "gyrocompass"
    # And it keeps the helm: the estimate had followed the witness 3° off, and the hand-back takes the
    # gyrocompass's next reading as the reference (HeadingEstimator.take_next); before, its readings
    # were rejected against the estimate, disputed, and it was gated out again 5 s later.
    rig.step(60.0)
    assert supervisor.selected == "gyrocompass" and rig.status("gyrocompass").healthy


def test_the_card_lag_is_taken_out_of_a_turn() -> None:
    # A steady 5°/s turn: a 2 s card trails the gyrocompass by 10°, and without the card's lag on the
    # gyrocompass side the difference would never come within the 5° limit.
    dt, rate, card = 0.05, math.radians(5.0), 2.0
    comparison, magnetic = _Readmission("magnetic"), 0.0
    for k in range(2400):   # 120 s
        t = k * dt
        gyro = rate * t
        magnetic += (gyro - magnetic) * (1.0 - math.exp(-dt / card))
        filtered = comparison.step(t, "gyrocompass", "magnetic", {"gyrocompass": gyro, "magnetic": magnetic}, card, 10.0)
    assert abs(gyro - magnetic) > math.radians(9.0)
    assert abs(filtered) < math.radians(0.5)


def test_a_hold_needs_a_filter() -> None:
    with pytest.raises(ConfigError, match="readmit_hold_s > 0 needs readmit_filter_s > 0"):
        parse_config({"vessel": "mariner", "alarms": {"readmit_filter_s": 0.0}})
    assert parse_config({"vessel": "mariner", "alarms": {"readmit_filter_s": 0.0, "readmit_hold_s": 0.0}})


def _settled_estimator():
    from minorsky.estimation import HeadingEstimator, NomotoModel
    from minorsky.estimation.readings import Measures, Reading

    estimator = HeadingEstimator(NomotoModel(K=0.185, T=107.3))
    estimator.one_gate = True
    for k in range(400):   # 20 s on 0°, still
        t = 0.05 * k
        estimator.update(Reading("gyrocompass", Measures.HEADING, 0.0, t))
        estimator.update(Reading("rate_gyro", Measures.RATE, 0.0, t))
    return estimator, Measures, Reading


def test_the_new_steering_source_is_taken_once_within_the_bound() -> None:
    # HeadingEstimator.take_next: only the latest call counts, None cancels, and a reading further off
    # than the bound (a spike at the hand-back) is judged by the gate as any other.
    estimator, Measures, Reading = _settled_estimator()
    bound = math.radians(5.0)
    estimator.take_next("magnetic", bound)
    estimator.take_next("gyrocompass", bound)        # the latest call counts
    assert not estimator.update(Reading("magnetic", Measures.HEADING, math.radians(3.0), 20.0)).accepted
    estimator.take_next("magnetic", bound)
    estimator.take_next(None)                        # cancelled
    assert not estimator.update(Reading("magnetic", Measures.HEADING, math.radians(3.0), 20.05)).accepted
    estimator.take_next("magnetic", bound)
    assert not estimator.update(Reading("magnetic", Measures.HEADING, math.radians(20.0), 20.1)).accepted
    assert not estimator.update(Reading("magnetic", Measures.HEADING, math.radians(3.0), 20.15)).accepted  # once
    estimator.take_next("magnetic", bound)
    taken = estimator.update(Reading("magnetic", Measures.HEADING, math.radians(3.0), 20.2))
    assert taken.accepted and taken.reacquired
    assert math.degrees(estimator.estimate().heading) == pytest.approx(3.0, abs=0.3)
