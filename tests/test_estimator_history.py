"""EstimatorHistory (daemon/estimator_history.py): the filter taken back to a checkpoint and given
the readings without a heading again ends where it would have ended without the headings since."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest

from minorsky.daemon.estimator_history import EstimatorHistory
from minorsky.estimation import EstimatorSettings, HeadingEstimator, NomotoModel
from minorsky.estimation.readings import Measures, Reading

MODEL = NomotoModel(K=0.185, T=107.3)
DT = 0.05


RATE = math.radians(1.0)  # a steady turn to starboard


def _true_heading(time: float) -> float:
    return math.radians(10.0) + RATE * time


def _steady_gyro(time: float) -> float | None:
    return RATE


def _run(compass: Callable[[float], float | None], until: float, history: EstimatorHistory | None = None,
         gyro: Callable[[float], float | None] = _steady_gyro) -> HeadingEstimator:
    """A 1°/s turn read by the rudder sensor, `gyro(time)` and `compass(time)` (None: no reading)."""
    est = HeadingEstimator(MODEL, EstimatorSettings())
    for k in range(round(until / DT) + 1):
        time = k * DT
        readings = [Reading("rudder", Measures.RUDDER_ANGLE, math.radians(5.0), time)]
        rate = gyro(time)
        if rate is not None:
            readings.append(Reading("rate_gyro", Measures.RATE, rate, time))
        heading = compass(time)
        if heading is not None:
            readings.append(Reading("gyrocompass", Measures.HEADING, heading, time))
        for reading in readings:
            est.update(reading)
        est.predict(time)
        if history is not None:
            history.record(time, est, readings)
    return est


def _first_only(time: float) -> float | None:
    return _true_heading(time) if time == 0.0 else None


def test_taken_back_and_given_the_gyro_again_it_ends_as_if_the_compass_had_gone_quiet() -> None:
    # Reference: the compass read until 20 s, then nothing. Taken back: it read a frozen value from
    # 20 s (pulling the estimate behind the 1°/s turn), then was taken back to 20 s at 30 s.
    quiet = _run(lambda time: _true_heading(time) if time < 20.0 else None, 30.0)
    history = EstimatorHistory(30.0)
    frozen = _run(lambda time: _true_heading(min(time, 20.0)), 30.0, history)
    pulled = abs(frozen.estimate().heading - quiet.estimate().heading)
    assert math.degrees(pulled) > 1.0  # the frozen compass held the estimate back
    assert history.rewind(frozen, 20.0, 30.0) == pytest.approx(20.0)
    back, reference = frozen.estimate(), quiet.estimate()
    assert back.time == reference.time
    assert math.degrees(abs(back.heading - reference.heading)) < 0.05
    assert math.degrees(abs(back.gyro_bias - reference.gyro_bias)) < 1e-3
    assert back.heading_var == pytest.approx(reference.heading_var, rel=1e-3)


def test_taken_back_without_a_stuck_gyro_it_ends_as_if_the_gyro_had_gone_quiet() -> None:
    # The faulty-gyro rewind (daemon/runtime.py): the gyro stuck at 0 from 20 s in the turn, the
    # compass healthy; taken back to 20 s at 30 s without the rates ≡ the gyro silent from 20 s.
    quiet = _run(_true_heading, 30.0, gyro=lambda time: RATE if time < 20.0 else None)
    history = EstimatorHistory(30.0)
    stuck = _run(_true_heading, 30.0, history, gyro=lambda time: RATE if time < 20.0 else 0.0)
    assert abs(math.degrees(stuck.estimate().rate - quiet.estimate().rate)) > 0.1  # the stuck gyro pulled it
    assert history.rewind(stuck, 20.0, 30.0, without=Measures.RATE) == pytest.approx(20.0)
    back, reference = stuck.estimate(), quiet.estimate()
    assert math.degrees(abs(back.heading - reference.heading)) < 0.03
    assert math.degrees(abs(back.rate - reference.rate)) < 1e-3
    assert math.degrees(abs(back.disturbance_rudder - reference.disturbance_rudder)) < 0.05  # learned noise apart


def test_a_drift_rewind_moves_the_bias_at_the_checkpoint_and_gives_every_reading_again() -> None:
    history = EstimatorHistory(30.0)
    est = _run(_true_heading, 30.0, history, gyro=lambda time: RATE + (math.radians(0.3) if time >= 20.0 else 0.0))
    reference = _run(_true_heading, 30.0)
    moved = math.radians(0.3)
    assert history.rewind(est, 20.0, 30.0, without=None, bias_correction=moved) == pytest.approx(20.0)
    # From 20 s on the bias is known: the estimate is the healthy gyro's, its bias 0.3°/s higher.
    assert math.degrees(abs(est.estimate().heading - reference.estimate().heading)) < 0.03
    assert est.estimate().gyro_bias - reference.estimate().gyro_bias == pytest.approx(moved, rel=0.05)


def test_it_goes_back_to_the_last_checkpoint_at_or_before_the_time() -> None:
    history = EstimatorHistory(30.0)
    est = _run(_first_only, 10.0, history)
    assert history.rewind(est, 7.5, 10.0) == pytest.approx(7.0)
    assert est.time == pytest.approx(10.0)
    assert history.rewind(est, 7.5, 10.0) is None  # it starts over after a rewind


def test_only_the_span_is_kept_and_a_time_before_it_goes_back_to_the_oldest() -> None:
    history = EstimatorHistory(5.0)
    est = _run(_first_only, 20.0, history)
    assert history.rewind(est, 2.0, 20.0) == pytest.approx(15.0)
    with pytest.raises(ValueError, match="span"):
        EstimatorHistory(0.0)
    assert EstimatorHistory.for_frozen_time(600.0).span == 60.0


def test_a_checkpoint_is_a_copy() -> None:
    est = _run(_first_only, 2.0)
    checkpoint = est.checkpoint()
    before = checkpoint.state.copy()
    est.update(Reading("gyrocompass", Measures.HEADING, math.radians(40.0), 2.05))
    assert np.array_equal(checkpoint.state, before)
    est.restore(checkpoint)
    assert np.array_equal(est.state, before) and est.time == checkpoint.time


def test_readings_given_again_are_not_counted_twice() -> None:
    # Every 40th gyro reading is a spike the gate throws out: the counts must not grow on the replay.
    est = HeadingEstimator(MODEL, EstimatorSettings())
    history = EstimatorHistory(30.0)
    for k in range(round(20.0 / DT) + 1):
        time = k * DT
        rate = RATE + (math.radians(20.0) if k % 40 == 39 else 0.0)
        readings = [Reading("rate_gyro", Measures.RATE, rate, time),
                    Reading("rudder", Measures.RUDDER_ANGLE, math.radians(5.0), time)]
        if time < 10.0:
            readings.append(Reading("gyrocompass", Measures.HEADING, _true_heading(time), time))
        for reading in readings:
            est.update(reading)
        est.predict(time)
        history.record(time, est, readings)
    counts = (dict(est.rejected), dict(est.downweighted), dict(est.reacquired))
    assert counts[0].get("rate_gyro", 0) + counts[1].get("rate_gyro", 0) >= 5
    assert history.rewind(est, 10.0, 20.0) == pytest.approx(10.0)
    assert (est.rejected, est.downweighted, est.reacquired) == counts


def test_a_history_from_before_the_state_was_dropped_is_not_gone_back_to() -> None:
    history = EstimatorHistory(30.0)
    est = _run(_first_only, 5.0, history)
    generation = est.generation
    est.predict(5.0 + 2.0 * est.settings.max_prediction_gap)  # a long outage drops the state
    history.record(est.settings.max_prediction_gap * 2.0 + 5.0, est, [])
    assert history.rewind(est, 4.0, 6.0) is None
    est.update(Reading("gyrocompass", Measures.HEADING, 0.5, 100.0))  # initialised afresh
    assert est.generation == generation + 1


def test_a_history_from_before_a_drop_and_a_new_start_in_one_tick_is_not_gone_back_to() -> None:
    # In the daemon the drop and the new initialisation come in one tick (a long outage, then a
    # heading): the estimator has a state at every record, only its generation tells.
    history = EstimatorHistory(30.0)
    est = _run(_first_only, 5.0, history)
    later = 5.0 + 2.0 * est.settings.max_prediction_gap
    est.update(Reading("gyrocompass", Measures.HEADING, 0.5, later))  # dropped, then initialised afresh
    assert est.time == later
    history.record(later, est, [])
    assert history.rewind(est, 4.0, later) == pytest.approx(later)  # only the new state's checkpoint
