"""A step in the rate gyro's bias, with the compass healthy: the estimator re-learns the bias from the
compass's drifting innovations (estimation.adaptation.HeadingDrift, HeadingEstimator._watch_drift)
instead of booking the drift as compass noise and following the gyro off course."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from minorsky.estimation import EstimatorSettings, HeadingEstimator
from minorsky.estimation.adaptation import HeadingDrift
from minorsky.estimation.angles import wrap_2pi, wrap_pi
from minorsky.estimation.readings import Measures, Reading

from fake_clock_rig import engaged_quiet
from test_estimator_unit import MODEL, feed, steady_readings

BIAS = math.radians(0.03)
STEP = math.radians(0.3)


def _drift(time_constant: float = 5.0) -> HeadingDrift:
    return HeadingDrift(time_constant, sigmas=3.0, floor=math.radians(0.5))


def test_a_lasting_mean_past_the_floor_and_three_sigma_is_a_drift() -> None:
    s = math.radians(0.2) ** 2
    drift = _drift()
    for k in range(75):  # 7.4 s of a 1° mean: past the limit for 2.4 s, after the first 5 s
        drift.observe(0.1 * k, math.radians(1.0), s)
        assert not drift.drifting()
    drift.observe(7.5, math.radians(1.0), s)
    assert drift.drifting()
    assert drift.mean(10.0) == pytest.approx(math.radians(1.0))
    assert drift.mean(15.1) is None  # not read for longer than the averaging time: no say
    drift.forget()
    assert not drift.drifting() and drift.mean(10.0) is None
    for k in range(80):  # a mean that turns over resets the time past the limit
        drift.observe(0.1 * k, math.radians(1.0 if k < 72 else -30.0), s)
    assert not drift.drifting()


def test_noise_a_wave_and_a_small_mean_are_not_a_drift() -> None:
    s = math.radians(0.2) ** 2
    rng = np.random.default_rng(3)
    cases = {
        "noise of 3σ": lambda t: 3.0 * math.sqrt(s) * rng.standard_normal(),
        "a 3° wave of 8 s": lambda t: math.radians(3.0) * math.sin(2.0 * math.pi * t / 8.0),
        "a mean of 0.4°": lambda t: math.radians(0.4),
    }
    for name, innovation in cases.items():
        drift = _drift()
        verdicts = []
        for k in range(600):
            drift.observe(0.1 * k, innovation(0.1 * k), s)
            verdicts.append(drift.drifting())
        assert not any(verdicts), name
    # A mean past the floor and 3√S is one; a mean under 3√S is not.
    drift = _drift()
    for k in range(101):
        drift.observe(0.1 * k, math.radians(0.7), s)
    assert drift.drifting()
    wide = _drift()
    for k in range(101):  # S of (1°)²: 3σ is 3°, above a 2° mean
        wide.observe(0.1 * k, math.radians(2.0), math.radians(1.0) ** 2)
    assert not wide.drifting()


def _bias_step(settings: EstimatorSettings, step: float) -> tuple[HeadingEstimator, float]:
    """A ship holding 1 rad; the gyro's bias steps from 0.03°/s by `step` after 60 s: the worst
    heading estimate's error (deg) over the next 120 s."""
    est = HeadingEstimator(MODEL, settings)
    feed(est, steady_readings(1.0, 60.0, seed=7, bias=BIAS))
    worst = 0.0
    for k in range(12):
        feed(est, steady_readings(1.0, 10.0, seed=10 + k, bias=BIAS + step, start=60.05 + 10.0 * k))
        worst = max(worst, abs(math.degrees(wrap_pi(est.estimate().heading - 1.0))))
    return est, worst


@pytest.mark.parametrize("step_deg_s", [0.3, -1.0])
def test_a_gyro_bias_step_is_relearned_from_the_compass(step_deg_s: float) -> None:
    est, worst = _bias_step(EstimatorSettings(), math.radians(step_deg_s))
    # Once, or twice where the re-learned bias overshoots (its innovations' mean turns over).
    assert set(est.bias_relearned) == {"gyrocompass"} and est.bias_relearned["gyrocompass"] <= 2
    assert worst < 2.0
    assert math.degrees(est.estimate().gyro_bias) == pytest.approx(0.03 + step_deg_s, abs=0.02)
    assert est.noise_scales["gyrocompass"] < 2.0
    # Without the check the compass's R is raised to the limit and the estimate follows the gyro.
    off, worst_off = _bias_step(EstimatorSettings(drift_floor=0.0), math.radians(step_deg_s))
    assert not off.bias_relearned
    assert worst_off > 20.0
    assert off.noise_scales["gyrocompass"] > 1000.0


def test_a_steady_ship_with_a_steady_gyro_relearns_nothing() -> None:
    est = HeadingEstimator(MODEL)
    feed(est, steady_readings(1.0, 300.0, seed=11, bias=BIAS))
    assert not est.bias_relearned


def _two_compasses(offset: float, step: float, duration: float = 120.0) -> HeadingEstimator:
    """A ship holding 1 rad read by a gyrocompass and a magnetic compass `offset` rad apart (both
    0.2° of noise); the gyro's bias steps by `step` at 60 s."""
    est = HeadingEstimator(MODEL)
    rng = np.random.default_rng(5)
    for k in range(int(round(duration / 0.05))):
        t = k * 0.05
        if k % 2 == 0:
            est.update(Reading("rudder", Measures.RUDDER_ANGLE, 0.0, t))
            for source, truth in (("gyrocompass", 1.0), ("magnetic", 1.0 + offset)):
                noisy = truth + math.radians(0.2) * rng.standard_normal()
                est.update(Reading(source, Measures.HEADING, wrap_2pi(noisy), t))
        bias = BIAS + (step if t >= 60.0 else 0.0)
        est.update(Reading("rate_gyro", Measures.RATE, bias + math.radians(0.03) * rng.standard_normal(), t))
    return est


def test_two_compasses_apart_are_a_dispute_not_a_drift() -> None:
    """ψ̂ sits between two compasses 3° apart, each with a 1.5° mean innovation of its own sign."""
    est = _two_compasses(math.radians(3.0), 0.0, duration=300.0)
    assert not est.bias_relearned
    both = _two_compasses(math.radians(3.0), STEP, duration=180.0)
    assert both.bias_relearned  # a drift both see the same way is the gyro's
    assert math.degrees(both.estimate().gyro_bias) == pytest.approx(0.33, abs=0.03)


def test_a_steady_turn_by_a_lagging_compass_is_not_a_drift() -> None:
    """A card 2 s behind in a 1°/s turn reads 2° short for as long as the turn lasts."""
    model_rate = math.radians(1.0)
    rudder = model_rate / MODEL.K  # the steady turn's rudder (n1 = 1)
    est = HeadingEstimator(MODEL)
    rng = np.random.default_rng(6)
    for k in range(int(round(300.0 / 0.05))):
        t = k * 0.05
        if k % 2 == 0:
            est.update(Reading("rudder", Measures.RUDDER_ANGLE, rudder, t))
            lagged = 1.0 + model_rate * (t - 2.0) + math.radians(0.1) * rng.standard_normal()
            est.update(Reading("gyrocompass", Measures.HEADING, wrap_2pi(lagged), t))
        est.update(Reading("rate_gyro", Measures.RATE, model_rate + BIAS + math.radians(0.03) * rng.standard_normal(), t))
    assert not est.bias_relearned
    assert abs(math.degrees(est.estimate().gyro_bias) - 0.03) < 0.05


def test_settings_reject_a_nonsense_drift_check() -> None:
    with pytest.raises(ValueError, match="drift_floor"):
        EstimatorSettings(drift_floor=-1.0)
    with pytest.raises(ValueError, match="drift_time"):
        EstimatorSettings(drift_time=0.0)


@pytest.mark.parametrize(("vessel", "drift_deg", "limit"), [("tanker", 0.5, 5.0), ("tanker", 0.0, None)])
def test_the_daemon_holds_its_course_through_a_gyro_bias_step(tmp_path: Path, vessel: str, drift_deg: float,
                                                              limit: float | None) -> None:
    """Fake-clock daemon, SS4: the gyro's bias steps by 0.3°/s, the gyrocompass stays healthy."""
    rig = engaged_quiet(tmp_path, vessel, 4, estimator=f"bias_drift_deg = {drift_deg}\n")
    start = rig.true_heading_deg()
    rig.filters.append(lambda source, value: value + STEP if source == "rate_gyro" else value)
    worst = 0.0
    for _ in range(200):
        rig.step(1.0)
        worst = max(worst, abs(rig.true_heading_deg() - start))
    relearned = rig.daemon.assembly.loop.estimator.bias_relearned
    if limit is not None:
        assert set(relearned) == {"gyrocompass"} and relearned["gyrocompass"] <= 2 and worst < limit
        assert rig.status("gyrocompass").healthy
    else:  # the contrast: the old estimator let the tanker run off (and circle, given time)
        assert not relearned and worst > 30.0
