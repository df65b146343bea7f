"""The linear closed loop with the sensors' noise (daemon/noise_model.py).

Checked: the stationary covariance is what the loop's own dynamics keep (an exact discrete
simulation of the same linear system: the Lyapunov arithmetic, not the model), noisier sensors and
a heavier sea cost more, unstable gains cost infinitely, the calm-water verdict per hull (a
shorter horizon pays on the frigate and the Mariner, not on the tanker), and the model against
the simulator: the frigate's noise-only J in sea state 2 within a factor of two of the prediction.
"""

from __future__ import annotations

import math
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg

from minorsky.daemon import assemble, lqr
from minorsky.daemon.config import parse_config
from minorsky.daemon.controller import Gains
from minorsky.daemon.noise_model import NoisyShip, calm_water_cost, closed_loop, predict_course_keeping

REPO = Path(__file__).resolve().parents[1]
FRIGATE = NoisyShip(K=0.18, T=27.0, n1=1.0, wave_frequency=1.1, wave_yaw_true=math.radians(0.5),
                    wave_yaw_model=math.radians(1.0), disturbance_psd=5e-6 * 27.0)


def _gains(ship: NoisyShip, horizon: float) -> Gains:
    return lqr.koyama_lqr(ship.K, ship.T, ship.n1, rate_weight=0.1 * horizon * horizon).minorsky_gains


def _square_root(covariance: np.ndarray) -> np.ndarray:
    """S with S·Sᵀ = covariance, for a covariance that is only semi-definite (exact relations)."""
    values, vectors = np.linalg.eigh(0.5 * (covariance + covariance.T))
    return vectors * np.sqrt(np.clip(values, 0.0, None))


def test_the_stationary_covariance_is_what_the_loop_produces() -> None:
    a, noise = closed_loop(FRIGATE, _gains(FRIGATE, 5.0), 1.8)
    covariance = scipy.linalg.solve_continuous_lyapunov(a, -noise)
    # Exact discretisation (Van Loan) and many independent realisations from the stationary law.
    dt, n = 0.5, a.shape[0]
    block = np.zeros((2 * n, 2 * n))
    block[:n, :n], block[:n, n:], block[n:, n:] = -a, noise, a.T
    expo = scipy.linalg.expm(block * dt)
    step = expo[n:, n:].T
    step_noise = step @ expo[:n, n:]
    rng = np.random.default_rng(7)
    chol, noise_chol = _square_root(covariance), _square_root(step_noise)
    x = chol @ rng.standard_normal((n, 4000))
    for _ in range(200):   # 100 s: the covariance must stay where it is
        x = step @ x + noise_chol @ rng.standard_normal((n, 4000))
    empirical = np.cov(x)
    for index in (0, 2, 12):   # α, δ, the rate order
        assert empirical[index, index] == pytest.approx(covariance[index, index], rel=0.08)


def test_noisier_sensors_and_a_heavier_sea_cost_more_and_unstable_gains_cost_infinitely() -> None:
    gains = _gains(FRIGATE, 5.0)
    base = predict_course_keeping(FRIGATE, gains, 1.8)
    assert 0.0 < base.koyama_cost < math.inf and base.travel > 0.0
    noisy = predict_course_keeping(replace(FRIGATE, compass_std=4 * FRIGATE.compass_std), gains, 1.8)
    rough = predict_course_keeping(replace(FRIGATE, wave_yaw_true=math.radians(1.5)), gains, 1.8)
    assert noisy.koyama_cost > base.koyama_cost and rough.koyama_cost > base.koyama_cost
    assert rough.travel > base.travel
    assert math.isinf(predict_course_keeping(FRIGATE, Gains(-0.01, 1.0, 10.0), 1.8).koyama_cost)
    with pytest.raises(ValueError, match="rate filter"):
        predict_course_keeping(FRIGATE, gains, 0.0)


@pytest.mark.parametrize(("vessel", "shorter_pays"), [("frigate", True), ("mariner", True), ("tanker", False)])
def test_in_calm_water_a_shorter_horizon_pays_only_where_the_sensors_allow(vessel: str, shorter_pays: bool) -> None:
    from minorsky.daemon.config import load_vessel

    profile = load_vessel(REPO / "config" / "vessels" / f"{vessel}.toml")
    config = parse_config({"vessel": vessel, "estimator": {"wave_frequency_rad_s": 1.1}})
    settings = assemble.estimator(config, profile).settings
    hull = profile.vessel
    costs = []
    for factor in (0.5, 1.0):
        design = assemble.lqr_design(config, profile, factor)
        costs.append(calm_water_cost(hull.nomoto_K, hull.nomoto_T, hull.norrbin_n1, design.gains,
                                     design.rate_filter, settings))
    assert bool(costs[0] < costs[1]) is shorter_pays, costs


def test_the_prediction_is_within_a_factor_of_two_of_the_simulated_noise_cost() -> None:
    """The frigate in sea state 2 without the Gauss–Markov torque (whose 300 s wander makes any
    window's J vary by seed far more than the noise does): what is left is the sensors' noise
    through the gains, which is what the model is for. It is a linear, continuous-time
    approximation (no rate limit, no rounding, no latency, the sea as one resonance), so the
    check is loose: the simulated J after the engage transient lies within a factor of two of the
    prediction (measured: 0.0015 and 0.0022 deg² for seeds 1 and 2 against 0.0028)."""
    sys.path.insert(0, str(REPO / "bench"))
    try:
        import horizon_model
    finally:
        sys.path.remove(str(REPO / "bench"))
    ship, designed, rate_filter, _ = horizon_model.ship_for("frigate", "ss2")
    quiet = replace(ship, torque_std=0.0)
    predicted = predict_course_keeping(quiet, horizon_model.gains_for(ship, designed), rate_filter).koyama_cost
    simulated = horizon_model.simulated_stationary_cost("frigate", "ss2", seeds=(1, 2), duration_s=900.0,
                                                        sim={"gauss_markov_rudder_deg": 0.0},
                                                        control={"sea_state_calm_factor": 1.0}, since_s=300.0)
    assert predicted / 2.0 < simulated < predicted * 2.0, (simulated, predicted)
