"""HeadingEstimator's contract: initialisation, input, gating, re-acquisition, numerics, speed."""

from __future__ import annotations

import math

import numpy as np
import pytest

from minorsky.estimation import EstimatorSettings, HeadingEstimator, NomotoModel
from minorsky.estimation.angles import wrap_2pi, wrap_pi
from minorsky.estimation.readings import Measures, Reading

MODEL = NomotoModel(K=0.1, T=20.0)


def steady_readings(heading: float, duration: float, seed: int, bias: float = 0.0,
                    start: float = 0.0) -> list[Reading]:
    """A vessel holding `heading`: compass at 10 Hz (0.1°), rate gyro at 20 Hz, rudder amidships."""
    rng = np.random.default_rng(seed)
    readings = []
    for k in range(int(round(duration / 0.05)) + 1):
        t = start + k * 0.05
        if k % 2 == 0:
            readings.append(Reading("rudder", Measures.RUDDER_ANGLE, 0.0, t))
            noisy = heading + math.radians(0.1) * rng.standard_normal()
            readings.append(Reading("gyrocompass", Measures.HEADING, wrap_2pi(noisy), t))
        readings.append(Reading("rate_gyro", Measures.RATE, bias + math.radians(0.03) * rng.standard_normal(), t))
    return readings


def feed(est: HeadingEstimator, readings: list[Reading]) -> None:
    for reading in readings:
        est.update(reading)


def test_nothing_until_a_heading_initialises() -> None:
    est = HeadingEstimator(MODEL)
    assert est.estimate() is None and est.time is None
    result = est.update(Reading("rate_gyro", Measures.RATE, 0.01, 0.0))
    assert not result.accepted and result.innovation is None and not est.rejected
    est.predict(5.0)
    assert est.estimate() is None
    assert est.update(Reading("rudder", Measures.RUDDER_ANGLE, 0.1, 0.5)).accepted
    assert est.update(Reading("gyrocompass", Measures.HEADING, math.radians(370.0), 1.0)).accepted
    first = est.estimate()
    assert first is not None and first.time == 1.0
    assert first.heading == pytest.approx(math.radians(10.0))
    assert first.rate == 0.0 and first.gyro_bias == 0.0 and first.wave_yaw == 0.0
    assert first.heading_var == pytest.approx(est.settings.initial_heading_std**2)
    assert HeadingEstimator(MODEL, EstimatorSettings(wave_filter=False)).update(
        Reading("c", Measures.HEADING, 0.0, 0.0)).accepted


def test_starboard_rudder_turns_to_starboard_as_nomoto_predicts() -> None:
    """Rudder readings are the model input of later predictions: r(t) = K·δ·(1 − e^{−t/T})."""
    est = HeadingEstimator(MODEL, EstimatorSettings(wave_filter=False))
    est.update(Reading("gyrocompass", Measures.HEADING, 1.0, 0.0))
    delta = math.radians(10.0)
    est.update(Reading("rudder", Measures.RUDDER_ANGLE, delta, 0.0))
    for k in range(1, 101):
        est.predict(0.05 * k)
    e = est.estimate()
    expected_rate = MODEL.K * delta * (1.0 - math.exp(-5.0 / MODEL.T))
    assert e.rate == pytest.approx(expected_rate, rel=1e-9)
    assert e.rate_rate == pytest.approx(MODEL.K * delta / MODEL.T * math.exp(-5.0 / MODEL.T), rel=1e-9)
    assert e.heading > 1.0
    assert e.rate_rate_var > (MODEL.K / MODEL.T * est.settings.rudder_std) ** 2  # rudder noise included


def test_time_only_moves_forward() -> None:
    est = HeadingEstimator(MODEL)
    feed(est, steady_readings(1.0, 2.0, seed=1))
    before = est.estimate()
    est.predict(1.0)  # earlier: no-op
    est.predict(before.time)  # equal: no-op
    assert est.estimate() == before
    late = est.update(Reading("gyrocompass", Measures.HEADING, 1.0, before.time - 0.3))  # retrodicted
    assert late.accepted and late.innovation is not None and est.time == before.time
    stale = est.update(Reading("gyrocompass", Measures.HEADING, 1.0, before.time - 1.5))
    assert not stale.accepted and stale.innovation is None and est.rejected == {"gyrocompass": 1}


def test_a_late_heading_is_compared_with_the_heading_it_was_valid_for() -> None:
    """Turning at 3°/s, a reading 0.1 s late differs by 0.3° from the heading now: retrodiction
    gives (almost) no innovation where applying it now would pull the estimate back."""
    rate = math.radians(3.0)
    est = HeadingEstimator(MODEL, EstimatorSettings(wave_filter=False))
    truth = lambda t: 1.0 + rate * t  # noqa: E731
    for k in range(401):  # 20 s: r and the bias settle (the gyro is exact here)
        t = 0.05 * k
        est.update(Reading("rate_gyro", Measures.RATE, rate, t))
        if k % 2 == 0 and k > 0:
            est.update(Reading("gyrocompass", Measures.HEADING, truth(t - 0.1), t - 0.1))
    result = est.update(Reading("gyrocompass", Measures.HEADING, truth(19.95), 19.95))
    assert abs(result.innovation) < 0.05 * rate * 0.05
    assert abs(est.estimate().heading - truth(20.0)) < math.radians(0.02)


def test_a_long_gap_drops_the_state_until_the_next_heading() -> None:
    est = HeadingEstimator(MODEL, EstimatorSettings(max_prediction_gap=30.0))
    feed(est, steady_readings(1.0, 2.0, seed=1))
    est.predict(20.0)
    assert est.estimate() is not None
    assert not est.update(Reading("rate_gyro", Measures.RATE, 0.0, 60.0)).accepted
    assert est.estimate() is None
    assert est.update(Reading("gyrocompass", Measures.HEADING, 2.0, 61.0)).accepted
    assert est.estimate().heading == 2.0 and est.estimate().time == 61.0


@pytest.mark.parametrize("heading_deg, spike_deg", [(100.0, 20.0), (350.0, 20.0), (5.0, -20.0)])
def test_a_single_heading_spike_is_gated_out(heading_deg: float, spike_deg: float) -> None:
    heading = math.radians(heading_deg)
    readings = steady_readings(heading, 40.0, seed=2)
    spike_time = 20.0
    clean = HeadingEstimator(MODEL)
    spiked = HeadingEstimator(MODEL)
    feed(clean, [r for r in readings if r.time <= spike_time])
    feed(spiked, [r for r in readings if r.time < spike_time or (r.time == spike_time and r.measures is
                                                                   not Measures.HEADING)])
    before = spiked.estimate().heading
    spike = Reading("gyrocompass", Measures.HEADING, wrap_2pi(heading + math.radians(spike_deg)), spike_time)
    result = spiked.update(spike)
    assert not result.accepted and result.nis > spiked.settings.gate
    assert result.innovation == pytest.approx(math.radians(spike_deg), abs=math.radians(1.0))
    assert spiked.rejected == {"gyrocompass": 1}
    assert abs(math.degrees(wrap_pi(spiked.estimate().heading - before))) < 0.1
    after = [r for r in readings if r.time > spike_time]
    results = [spiked.update(r) for r in after]
    feed(clean, after)
    assert all(r.accepted for r in results)
    assert spiked.rejected == {"gyrocompass": 1} and not clean.rejected
    assert abs(math.degrees(wrap_pi(spiked.estimate().heading - clean.estimate().heading))) < 0.1
    assert abs(math.degrees(wrap_pi(spiked.estimate().heading - heading))) < 0.1


def test_a_lasting_heading_jump_is_reacquired() -> None:
    """A compass that jumps 30° for good (a swap, a new offset) is followed after N rejects."""
    est = HeadingEstimator(MODEL)
    feed(est, steady_readings(math.radians(40.0), 20.0, seed=3))
    jumped = steady_readings(math.radians(70.0), 20.0, seed=4, start=20.05)
    compass = [i for i, r in enumerate(jumped) if r.measures is Measures.HEADING]
    results = [est.update(r) for r in jumped]
    n = est.settings.reacquire_after
    assert [results[i].accepted for i in compass[:n]] == [False] * n
    assert results[compass[n]].accepted and results[compass[n]].reacquired
    assert est.rejected == {"gyrocompass": n} and est.reacquired == {"gyrocompass": 1}
    assert abs(math.degrees(wrap_pi(est.estimate().heading - math.radians(70.0)))) < 0.2
    assert all(results[i].accepted for i in compass[n:])


def test_no_reacquire_while_another_heading_source_agrees_with_the_filter() -> None:
    est = HeadingEstimator(MODEL)
    feed(est, steady_readings(math.radians(40.0), 20.0, seed=5))
    good = steady_readings(math.radians(40.0), 10.0, seed=6, start=20.05)
    for reading in good:
        est.update(reading)
        if reading.measures is Measures.HEADING:
            est.update(Reading("magnetic", Measures.HEADING, math.radians(70.0), reading.time))
    compass_readings = sum(1 for r in good if r.measures is Measures.HEADING)
    assert est.rejected == {"magnetic": compass_readings} and not est.reacquired
    assert abs(math.degrees(wrap_pi(est.estimate().heading - math.radians(40.0)))) < 0.2


def test_a_rate_gyro_bias_jump_is_reacquired() -> None:
    est = HeadingEstimator(MODEL)
    feed(est, steady_readings(1.0, 20.0, seed=7, bias=math.radians(0.1)))
    jump = math.radians(3.0)
    feed(est, steady_readings(1.0, 30.0, seed=8, bias=jump, start=20.05))
    assert est.reacquired == {"rate_gyro": 1}
    assert est.estimate().gyro_bias == pytest.approx(jump, rel=0.05)
    assert abs(math.degrees(wrap_pi(est.estimate().heading - 1.0))) < 0.3


def test_reading_std_overrides_the_settings() -> None:
    moves = []
    for std in (None, math.radians(5.0)):
        est = HeadingEstimator(MODEL)
        feed(est, steady_readings(1.0, 10.0, seed=9))
        est.predict(10.05)
        before = est.estimate().heading
        est.update(Reading("gyrocompass", Measures.HEADING, 1.0 + math.radians(0.5), 10.05, std))
        moves.append(est.estimate().heading - before)
    assert moves[0] > 5.0 * moves[1] > 0.0


def test_covariance_stays_symmetric_for_a_fast_unstable_hull() -> None:
    """With n1 < 0, F·P·Fᵀ amplifies any antisymmetric round-off by e^{2t/T}; 60 s at T = 2 s
    would be e^60 without the periodic symmetrisation."""
    est = HeadingEstimator(NomotoModel(K=1.0, T=2.0, n1=-1.0))
    feed(est, steady_readings(1.0, 60.0, seed=10))
    p = est.covariance
    assert np.max(np.abs(p - p.T)) <= 1e-13 * np.max(np.abs(p))
    assert np.all(np.linalg.eigvalsh(0.5 * (p + p.T)) > 0.0)


@pytest.mark.parametrize("kwargs", [dict(heading_std=0.0), dict(gate=-1.0), dict(reacquire_after=0),
                                    dict(yaw_accel_noise=-1e-9), dict(wave_frequency=math.nan)])
def test_settings_are_validated(kwargs: dict[str, float]) -> None:
    with pytest.raises(ValueError):
        EstimatorSettings(**kwargs)


@pytest.mark.parametrize("kwargs", [dict(K=0.0, T=10.0), dict(K=0.1, T=-1.0), dict(K=0.1, T=10.0, n1=math.inf)])
def test_model_is_validated(kwargs: dict[str, float]) -> None:
    with pytest.raises(ValueError):
        NomotoModel(**kwargs)
