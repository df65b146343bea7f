"""The innovation gate's two levels: readings past `soft_gate` are used with a bounded pull,
past `gate` rejected; and what that is for — a seaway on a quick hull, whose large wave groups
the old single gate at p = 0.001 threw away (docs/steering-benchmark.md, seventh session)."""

from __future__ import annotations

import copy
import logging
import math
from typing import Any

import pytest

from minorsky.daemon import assemble
from minorsky.daemon.config import ConfigError, load_vessel, parse_config
from minorsky.daemon.simulation import SimRun, run
from minorsky.drivers.sim import SimulatedVessel
from minorsky.estimation import EstimatorSettings, HeadingEstimator
from minorsky.estimation.angles import wrap_2pi, wrap_pi
from minorsky.estimation.readings import Measures, Reading
from minorsky.estimation.results import UpdateResult

from conftest import CONFIG_DIR
from test_estimator_unit import MODEL, feed, steady_readings

FAST_BOAT = load_vessel(CONFIG_DIR / "vessels" / "fast_boat.toml")
SETTLE_S = 20.0


def _settled(settings: EstimatorSettings) -> HeadingEstimator:
    est = HeadingEstimator(MODEL, settings)
    feed(est, [r for r in steady_readings(1.0, SETTLE_S, seed=11) if r.time < SETTLE_S])
    return est


def _pull_deg(settings: EstimatorSettings, sigmas: float) -> tuple[float, UpdateResult, HeadingEstimator]:
    """How far one compass reading `sigmas` innovation-σ off the prediction moves ψ̂; its result; the filter."""
    est = _settled(settings)
    est.predict(SETTLE_S)
    before = est.estimate().heading
    probe = copy.deepcopy(est).update(Reading("gyrocompass", Measures.HEADING, before, SETTLE_S))
    s = probe.innovation**2 / probe.nis
    predicted = before - probe.innovation   # H·x̂ at SETTLE_S (ψ̂_lf + ψ̂_w)
    result = est.update(Reading("gyrocompass", Measures.HEADING, wrap_2pi(predicted + sigmas * math.sqrt(s)), SETTLE_S))
    return math.degrees(wrap_pi(est.estimate().heading - before)), result, est


def test_a_reading_between_the_gates_is_used_with_a_bounded_pull() -> None:
    settings = EstimatorSettings()
    small, small_result, _ = _pull_deg(settings, 2.0)
    large, large_result, est = _pull_deg(settings, 6.0)
    assert small_result.accepted and small_result.nis < settings.soft_gate
    assert large_result.accepted and settings.soft_gate < large_result.nis < settings.gate
    assert est.downweighted == {"gyrocompass": 1} and not est.rejected
    # A plain Kalman update would pull 3× as far for 3× the innovation; the down-weighted one is
    # taken with S = y²/soft_gate, so its pull is soft_gate/6 σ against the 2σ reading's 2σ.
    assert large == pytest.approx(small * settings.soft_gate / 12.0, rel=0.02)


def test_past_the_gate_a_reading_is_rejected_and_with_equal_gates_as_before() -> None:
    pull, result, est = _pull_deg(EstimatorSettings(), 12.0)  # NIS 144 > 100
    assert not result.accepted and est.rejected == {"gyrocompass": 1} and abs(pull) < 1e-9
    single = EstimatorSettings(gate=10.83, soft_gate=10.83)
    pull, result, est = _pull_deg(single, 6.0)
    assert not result.accepted and est.rejected == {"gyrocompass": 1} and not est.downweighted


def test_the_soft_gate_may_not_lie_past_the_gate() -> None:
    with pytest.raises(ValueError, match="soft_gate"):
        EstimatorSettings(gate=10.0, soft_gate=20.0)
    with pytest.raises(ConfigError, match="soft_gate_chi2"):
        parse_config({"vessel": "fast_boat", "estimator": {"gate_chi2": 10.0, "soft_gate_chi2": 20.0}})
    with pytest.raises(ConfigError, match="soft_gate_chi2"):
        parse_config({"vessel": "fast_boat", "estimator": {"soft_gate_chi2": 200.0}})  # past the default gate


def _fast_boat_sea_state_4(seed: int, **estimator: Any) -> dict[str, Any]:
    sim = {"seed": seed, "sea_state": 4, "course_change_deg": 0.0, "wind_rudder_deg": 0.0, "duration_s": 300.0,
           "engage_time_s": 30.0}
    data: dict[str, Any] = {"vessel": "fast_boat", "sim": sim}
    waves = SimulatedVessel(assemble.sim_params(parse_config(data), FAST_BOAT), seed=seed).wave_encounter_frequency
    data["estimator"] = {"wave_frequency_rad_s": waves, **estimator}
    return data


def test_a_quick_hull_in_a_seaway_keeps_its_readings_and_steers_far_better(caplog: pytest.LogCaptureFixture) -> None:
    caplog.set_level(logging.ERROR)
    old = run(SimRun(parse_config(_fast_boat_sea_state_4(1, gate_chi2=10.83, soft_gate_chi2=10.83)), FAST_BOAT))
    new = run(SimRun(parse_config(_fast_boat_sea_state_4(1)), FAST_BOAT))
    old_rejected = sum(old.summary["rejected_readings"].values())
    new_rejected = sum(new.summary["rejected_readings"].values())
    # 300 s of a 10 Hz compass and a 20 Hz gyro: the single gate threw away a few per cent of them.
    assert old_rejected > 100 and new_rejected < 0.05 * old_rejected
    # Used, not thrown away (fewer than were rejected: a state that no longer coasts predicts better).
    assert sum(new.summary["downweighted_readings"].values()) > 0.3 * old_rejected
    assert not old.summary["downweighted_readings"]
    assert new.summary["koyama_cost"] < 0.5 * old.summary["koyama_cost"]


@pytest.mark.parametrize("gate", [6.0, 10.83, 20.0])
def test_a_config_that_sets_only_the_gate_keeps_one_gate(gate: float) -> None:
    # Written before the soft gate existed (and every recording made then: its config dump has
    # gate_chi2 and no soft_gate_chi2): gate_chi2 alone meant "reject past it".
    config = parse_config({"vessel": "fast_boat", "estimator": {"gate_chi2": gate}})
    settings = assemble.estimator(config, FAST_BOAT).settings
    assert settings.gate == settings.soft_gate == gate
    default = assemble.estimator(parse_config({"vessel": "fast_boat"}), FAST_BOAT).settings
    assert (default.soft_gate, default.gate) == (10.83, 100.0)
    both = parse_config({"vessel": "fast_boat", "estimator": {"gate_chi2": 50.0, "soft_gate_chi2": 9.0}})
    assert (both.estimator.soft_gate_chi2, both.estimator.gate_chi2) == (9.0, 50.0)
