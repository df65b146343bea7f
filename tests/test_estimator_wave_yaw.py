"""Wave-yaw tracking (σ_w only, ω0 kept): the estimator learns how much the sea yaws the hull.

The truth is test_estimator_tracking's Nomoto hull with sinusoid-sum wave yaw; the daemon-side
wiring (`[estimator] wave_yaw_tracking`, floor, start and margin) is checked through assemble.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from minorsky.daemon import assemble
from minorsky.daemon.config import load_vessel, parse_config
from minorsky.estimation import EstimatorSettings
from minorsky.estimation.adaptation import WaveTracker
from test_estimator_tracking import MANOEUVRE, Truth, heading_errors, make_estimator, rms, simulate

from conftest import CONFIG_DIR

FAST_SEA = Truth(K=1.25, T=2.0, wave_rms=math.radians(4.0), wave_frequency=1.7, disturbance_swing=0.0)


def yaw_tracking(**overrides: float | bool) -> dict[str, float | bool]:
    settings: dict[str, float | bool] = dict(
        wave_frequency=1.7, wave_yaw_std=math.radians(3.0), wave_adaptation=True, wave_frequency_adaptation=False,
        wave_yaw_std_limits=(math.radians(1.0), math.radians(20.0)))
    settings.update(overrides)
    return settings


def test_yaw_tracking_learns_the_wave_yaw_and_keeps_the_frequency() -> None:
    est = make_estimator(FAST_SEA, **yaw_tracking())
    simulate(FAST_SEA, MANOEUVRE, 300.0, seed=21, estimator=est)
    frequency, yaw_std = est.wave_model
    assert frequency == 1.7  # not moved: only σ_w is tracked
    assert yaw_std == pytest.approx(FAST_SEA.wave_rms, rel=0.3)


def test_the_margin_scales_the_learned_wave_yaw() -> None:
    learned = {}
    for margin in (1.0, 2.0):
        est = make_estimator(FAST_SEA, **yaw_tracking(wave_yaw_margin=margin))
        simulate(FAST_SEA, MANOEUVRE, 300.0, seed=21, estimator=est)
        learned[margin] = est.wave_model[1]
    assert learned[2.0] / learned[1.0] == pytest.approx(2.0, rel=0.25)


def test_a_calm_sea_stops_at_the_floor() -> None:
    """Little wave yaw: σ_w falls from the wide start to the floor and no lower."""
    calm = Truth(wave_rms=math.radians(0.05), wave_frequency=0.8)
    est = make_estimator(calm, **yaw_tracking(wave_frequency=0.8))
    simulate(calm, MANOEUVRE, 300.0, seed=22, estimator=est)
    assert est.wave_model[1] == pytest.approx(math.radians(1.0))


def test_learning_the_wave_yaw_beats_a_too_narrow_wave_model() -> None:
    """4° of wave yaw against a model that assumes 1°: tracking keeps ψ̂_lf closer to the truth."""
    errors = {}
    for tracking in (False, True):
        settings = yaw_tracking() if tracking else dict(wave_frequency=1.7, wave_yaw_std=math.radians(1.0))
        est = make_estimator(FAST_SEA, **settings)
        a = simulate(FAST_SEA, MANOEUVRE, 300.0, seed=23, estimator=est).arrays()
        errors[tracking] = rms(heading_errors(a)[a["time"] >= 120.0])
    assert errors[True] < 0.8 * errors[False]


def test_the_variance_is_not_biased_low_while_it_fills() -> None:
    """Unit-variance residuals for 15 s, a quarter of the 60 s averaging time: an average started
    from zero would read 1 − e^(−1/4) ≈ 0.22 of the truth, the bias-corrected one ~1."""
    tracker = WaveTracker(1.0, math.radians(1.0), 60.0, (0.3, 4.0), (1e-6, 10.0), track_frequency=False)
    rng = np.random.default_rng(3)
    for k in range(150):  # 10 Hz
        tracker.heading_residual(float(rng.standard_normal()), 0.1 * k)
    assert tracker.retune(0.0, 0.0)
    assert tracker.yaw_std == pytest.approx(1.0, rel=0.2)


def test_settings_reject_a_non_positive_margin() -> None:
    with pytest.raises(ValueError, match="wave_yaw_margin"):
        EstimatorSettings(wave_yaw_margin=0.0)


def test_the_daemon_config_wires_start_floor_and_margin() -> None:
    profile = load_vessel(CONFIG_DIR / "vessels" / "fast_boat.toml")
    config = parse_config({"vessel": "fast_boat", "estimator": {"wave_yaw_deg": 1.5, "wave_yaw_start_deg": 4.0,
                                                                 "wave_yaw_margin": 2.5}})
    settings = assemble.estimator(config, profile).settings
    assert settings.wave_adaptation and not settings.wave_frequency_adaptation
    assert settings.wave_yaw_std == pytest.approx(math.radians(4.0))
    assert settings.wave_yaw_std_limits[0] == pytest.approx(math.radians(1.5))
    assert settings.wave_yaw_margin == 2.5
    fixed = parse_config({"vessel": "fast_boat", "estimator": {"wave_yaw_tracking": False}})
    settings = assemble.estimator(fixed, profile).settings
    assert not settings.wave_adaptation and settings.wave_yaw_std == pytest.approx(math.radians(1.0))


def test_a_wave_yaw_retune_rescales_the_cached_steps_exactly_without_discretising(monkeypatch) -> None:
    """Retuning σ_w must not put an expm on the control tick: the retuned model's steps and
    late-reading rows equal a fresh discretisation, computed from the shared ones by scaling."""
    from dataclasses import replace

    from minorsky.estimation import NomotoModel, discretisation
    from minorsky.estimation.readings import Measures

    model = NomotoModel(K=1.25, T=2.0)
    old = EstimatorSettings(**yaw_tracking())
    new = replace(old, wave_yaw_std=math.radians(7.5))
    cached = discretisation.DiscreteModel(model, old)
    for dt in (0.1, 0.05):
        cached.step(dt)
    cached.delayed_row(Measures.HEADING, 1.05)
    calls: list[float] = []
    real_discretise = discretisation.discretise
    monkeypatch.setattr(discretisation, "discretise", lambda *a: calls.append(a[-1]) or real_discretise(*a))
    retuned = cached.retuned(new)
    fresh = discretisation.DiscreteModel(model, new)
    for dt in (0.1, 0.05):
        calls.clear()
        step = retuned.step(dt)
        assert calls == []  # shared, not discretised again
        expected = fresh.step(dt)
        np.testing.assert_allclose(step.F, expected.F, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(step.G, expected.G, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(step.Q, expected.Q, rtol=1e-9, atol=1e-18)
    calls.clear()
    h, h_input, q_h = retuned.delayed_row(Measures.HEADING, 1.05)
    assert calls == []  # the late-reading row too
    h_fresh, h_input_fresh, q_h_fresh = fresh.delayed_row(Measures.HEADING, 1.05)
    np.testing.assert_allclose(h, h_fresh, rtol=1e-12)
    assert h_input == pytest.approx(h_input_fresh, rel=1e-12)
    np.testing.assert_allclose(q_h, q_h_fresh, rtol=1e-9, atol=1e-18)
    assert not np.allclose(q_h, cached.delayed_row(Measures.HEADING, 1.05)[2])  # the wave part did change
    # A new wave frequency changes A: that one is a fresh discretisation.
    moved = cached.retuned(replace(new, wave_frequency=1.2))
    calls.clear()
    moved.step(0.1)
    assert calls == [0.1]
