"""A rate gyro dropped for a frozen value or for disagreeing with the compass: the estimate is taken
back to before it went wrong and given the compass and rudder readings since (daemon/runtime.py
`_take_back_a_faulty_gyro`, daemon/estimator_history.py `rewind(..., without=Measures.RATE)`)."""

from __future__ import annotations

import logging
import math
from pathlib import Path

import pytest

from minorsky.daemon.estimator_history import EstimatorHistory
from minorsky.estimation import EstimatorSettings, HeadingEstimator, NomotoModel
from minorsky.estimation.readings import Measures, Reading

from fake_clock_rig import engaged_fast_boat, engaged_quiet

MODEL = NomotoModel(K=0.185, T=107.3)
DT = 0.05
TURN = math.radians(1.0)


def _run(gyro_until: float | None, stuck_from: float | None, until: float,
         history: EstimatorHistory | None = None) -> HeadingEstimator:
    """A 1°/s turn read by the compass and the rudder sensor, and by the gyro until `gyro_until`
    (None: to the end), stuck at 0 from `stuck_from` (None: never)."""
    est = HeadingEstimator(MODEL, EstimatorSettings())
    for k in range(round(until / DT) + 1):
        time = k * DT
        readings = [Reading("rudder", Measures.RUDDER_ANGLE, math.radians(5.0), time)]
        if gyro_until is None or time < gyro_until:
            rate = 0.0 if stuck_from is not None and time >= stuck_from else TURN
            readings.append(Reading("rate_gyro", Measures.RATE, rate, time))
        if k % 2 == 0:
            readings.append(Reading("gyrocompass", Measures.HEADING, math.radians(10.0) + TURN * time, time))
        for reading in readings:
            est.update(reading)
        est.predict(time)
        if history is not None:
            history.record(time, est, readings)
    return est


def test_taken_back_without_the_stuck_gyro_it_ends_as_if_the_gyro_had_gone_quiet() -> None:
    quiet = _run(gyro_until=20.0, stuck_from=None, until=30.0)
    history = EstimatorHistory(30.0)
    stuck = _run(gyro_until=None, stuck_from=20.0, until=30.0, history=history)
    assert abs(math.degrees(stuck.estimate().rate - quiet.estimate().rate)) > 0.1  # the stuck gyro pulled it
    assert history.rewind(stuck, 20.0, 30.0, without=Measures.RATE) == pytest.approx(20.0)
    back, reference = stuck.estimate(), quiet.estimate()
    assert math.degrees(abs(back.heading - reference.heading)) < 0.01
    assert math.degrees(abs(back.rate - reference.rate)) < 1e-3
    assert math.degrees(abs(back.disturbance_rudder - reference.disturbance_rudder)) < 0.05  # learned noise apart


@pytest.mark.parametrize(("rewind", "drift_check", "limit"), [
    (False, False, None), (True, False, 8.0), (False, True, 5.0), (True, True, 5.0)])
def test_a_gyro_stuck_at_a_small_rate_costs_less_of_the_course(tmp_path: Path, rewind: bool, drift_check: bool,
                                                              limit: float | None) -> None:
    """Mariner, SS4, gyro stuck at −1°/s: the law winds on rudder against a turn that is not there
    until the gyro is found frozen (10 s); taken back, the estimate knows the rudder's turn at once.
    On a steady course the stuck gyro is also a step in its bias, which the drift check finds sooner."""
    rig = engaged_quiet(tmp_path, "mariner", 4, extra=f"[daemon]\ngyro_fault_rewind = {str(rewind).lower()}\n",
                        estimator=f"bias_drift_deg = {0.5 if drift_check else 0.0}\n")
    start = rig.true_heading_deg()
    rig.filters.append(lambda source, value: math.radians(-1.0) if source == "rate_gyro" else value)
    worst = 0.0
    for _ in range(120):
        rig.step(1.0)
        worst = max(worst, abs(rig.true_heading_deg() - start))
    assert not rig.status("rate_gyro").healthy
    if limit is None:
        assert worst > 11.0      # measured 13.0°
    else:
        assert worst < limit     # measured 6.0° (the rewind alone), 3.4° (with the drift check)


def test_a_gyro_that_disagrees_with_the_compass_is_taken_back_before_its_verdict(
        tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    """The 12 m boat, gyro stuck at −10°/s: the turn check drops it in seconds, before the frozen check."""
    rig = engaged_fast_boat(tmp_path, 4)
    rig.filters.append(lambda source, value: math.radians(-10.0) if source == "rate_gyro" else value)
    with caplog.at_level(logging.WARNING, logger="minorsky.daemon.estimator_history"):
        for _ in range(8):
            rig.step(1.0)
    status = rig.status("rate_gyro")
    assert not status.healthy and status.reason == "disagrees with the compass"
    taken_back = [r.getMessage() for r in caplog.records if "faulty rate gyro" in r.getMessage()]
    assert len(taken_back) == 1
    seconds = float(taken_back[0].split("taken back ")[1].split(" s")[0])
    assert seconds > 7.0  # to before the mismatch began (persistence + window), not to the verdict
