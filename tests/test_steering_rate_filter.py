"""The rate-order filter of the 'lqr' design (daemon/lqr.design_for) and the joint design it replaced.

The product's filter is τ_f = c/ω_wave behind the plain LQR gains, none when the waves are too
close to the loop; the rate horizon is scaled by the wave/loop separation only where it filters. The joint design (a
rudder-acceleration weight σ, kept for analysis) must be the optimum of its own cost (Riccati
value = Lyapunov cost of the mapped m, n, p and filter; no nearby gain set or filter beats it) and
reduce to the plain design as σ → 0. The controller must realise exactly its filter. Analytic, no
simulation.
"""

from __future__ import annotations

import itertools
import math

import pytest
from conftest import CONFIG_DIR

from minorsky.daemon import assemble
from minorsky.daemon.config import load_vessel, parse_config
from minorsky.daemon.controller import ControlInput, Gains, SecondClassController
from minorsky.daemon.gains import rate_lag_compensated
from minorsky.daemon.lqr import (
    RATE_FILTER_HORIZON,
    design_for,
    filtered_stationary_cost,
    koyama_lqr,
    rate_filter_for,
    rate_horizon_for,
)

HULLS = {"mariner": (0.185, 107.3, 1.0), "tanker": (0.136, 773.0, -1.0), "frigate": (0.18, 27.0, 1.0)}
RHO = 0.1 * 10.0**2
SIGMA = RHO * (1.5 / 0.95) ** 2


@pytest.mark.parametrize("hull", HULLS)
def test_riccati_value_equals_the_cost_of_the_filtered_second_class(hull: str) -> None:
    K, T, n1 = HULLS[hull]
    design = koyama_lqr(K, T, n1, rate_weight=RHO, acceleration_weight=SIGMA)
    cost = filtered_stationary_cost(K, T, n1, design.minorsky_gains, design.rate_filter,
                                    rate_weight=RHO, acceleration_weight=SIGMA)
    assert cost == pytest.approx(float(design.riccati[2, 2]), rel=1e-6)
    assert design.rate_filter > 0.0 and all(p.real < 0.0 for p in design.poles)


@pytest.mark.parametrize("hull", HULLS)
def test_no_nearby_filtered_law_beats_the_design(hull: str) -> None:
    K, T, n1 = HULLS[hull]
    design = koyama_lqr(K, T, n1, rate_weight=RHO, acceleration_weight=SIGMA)
    best, tau = design.minorsky_gains, design.rate_filter
    optimum = filtered_stationary_cost(K, T, n1, best, tau, rate_weight=RHO, acceleration_weight=SIGMA)
    factors = (0.8, 1.0, 1.25)
    costs = [filtered_stationary_cost(K, T, n1, Gains(best.m * a, best.n * b, best.p * c), tau * d,
                                      rate_weight=RHO, acceleration_weight=SIGMA)
             for a, b, c, d in itertools.product(factors, repeat=4)]
    assert min(costs) == pytest.approx(optimum, rel=1e-9)


def test_vanishing_acceleration_weight_gives_the_plain_design() -> None:
    K, T, n1 = HULLS["mariner"]
    plain = koyama_lqr(K, T, n1, rate_weight=RHO).minorsky_gains
    nearly = koyama_lqr(K, T, n1, rate_weight=RHO, acceleration_weight=RHO * 1e-8)
    assert nearly.rate_filter < 0.01
    for name in ("m", "n", "p"):
        assert getattr(nearly.minorsky_gains, name) == pytest.approx(getattr(plain, name), rel=1e-2)


def test_no_filter_when_the_waves_are_close_to_the_loop() -> None:
    # ω_wave only 2.6× the loop (the fast boat): none; well separated (the tanker, 37×): c/ω_wave.
    assert rate_filter_for(1.72, 0.66) == 0.0
    assert rate_filter_for(0.88, 0.024) == pytest.approx(RATE_FILTER_HORIZON / 0.88)
    assert rate_filter_for(0.88, 0.024, horizon=0.0) == 0.0
    assert rate_filter_for(None, 0.07) == 0.0


def test_the_rate_horizon_scales_with_the_wave_separation_only_where_the_rate_order_is_filtered() -> None:
    half_rudder = (math.radians(35.0), math.radians(4.0))
    assert rate_horizon_for(*half_rudder, 1.06) == pytest.approx(10.0 / 1.06)
    assert rate_horizon_for(*half_rudder, 1.06, separation=15.0) == pytest.approx(10.0 / 1.06)
    assert rate_horizon_for(*half_rudder, 1.06, separation=60.0) == pytest.approx(40.0 / 1.06)
    # Never below the time the gear needs for half rudder.
    assert rate_horizon_for(*half_rudder, 1.06, separation=0.5) == pytest.approx(0.5 * 35.0 / 4.0)
    K, T, n1 = HULLS["frigate"]
    plain = koyama_lqr(K, T, n1, rate_weight=0.1 * (10.0 / 1.06) ** 2)
    separation = 1.06 / plain.bandwidth
    assert 5.0 < separation < 15.0  # the frigate: filtered, and a quicker rudder than 10/ω_wave
    frigate, filter_s = design_for(K, T, n1, max_angle=half_rudder[0], max_rate=half_rudder[1], wave_frequency=1.06)
    assert filter_s == pytest.approx(RATE_FILTER_HORIZON / 1.06)
    assert frigate.rate_weight == pytest.approx(0.1 * (10.0 / 1.06 * separation / 15.0) ** 2)
    fast, none = design_for(1.25, 2.04, 1.0, max_angle=math.radians(30.0), max_rate=math.radians(8.0),
                            wave_frequency=1.72)
    assert none == 0.0 and fast.rate_weight == pytest.approx(0.1 * (10.0 / 1.72) ** 2)  # not scaled
    _, unfiltered = design_for(K, T, n1, max_angle=half_rudder[0], max_rate=half_rudder[1], wave_frequency=1.06,
                               wave_filter=False)
    assert unfiltered == 0.0


def test_assembled_controller_carries_the_design_filter() -> None:
    ship = load_vessel(CONFIG_DIR / "vessels" / "mariner.toml")
    boat = load_vessel(CONFIG_DIR / "vessels" / "fast_boat.toml")
    config = parse_config({"vessel": "mariner"})
    controller = assemble.controller(config, ship, "second")
    assert controller.rate_filter == pytest.approx(assemble.lqr_design(config, ship).rate_filter) and controller.rate_filter > 0.5
    boat_config = parse_config({"vessel": "fast_boat", "estimator": {"wave_frequency_rad_s": 1.72}})
    assert assemble.controller(boat_config, boat, "second").rate_filter == 0.0
    off = parse_config({"vessel": "mariner", "control": {"rate_filter_s": 0.0}})
    assert assemble.controller(off, ship, "second").rate_filter == 0.0


def _inp(alpha: float) -> ControlInput:
    return ControlInput(heading_error=alpha, heading_error_rate=0.0, heading_error_accel=0.0, rudder_angle=0.0)


def test_controller_filter_is_a_first_order_lag_on_the_feedback() -> None:
    gains, tau, dt = Gains(m=0.1, n=0.0, p=0.0), 2.0, 0.05
    law = SecondClassController(gains, max_angle=math.radians(35.0), max_rate=10.0, rate_filter=tau)
    order = None
    for _ in range(round(tau / dt)):
        order = law.step(_inp(-0.01), dt)
    # After one time constant a step has reached 1 − 1/e of its final value, m·|α|.
    assert order.rate == pytest.approx(0.001 * (1.0 - math.exp(-1.0)), rel=1e-9)
    assert order.m_term + order.n_term + order.p_term + order.feedforward == pytest.approx(order.rate)
    law.reset(0.0)
    assert law.step(_inp(-0.01), dt).rate == pytest.approx(0.001 * (1.0 - math.exp(-dt / tau)), rel=1e-9)


def test_filter_leaves_the_rate_limit_without_lag() -> None:
    """A long error saturates the rate; when it reverses, the order follows at once, not a τ later."""
    tau, dt, max_rate = 5.0, 0.05, 0.01
    law = SecondClassController(Gains(1.0, 0.0, 0.0), max_angle=math.radians(35.0), max_rate=max_rate, rate_filter=tau)
    for _ in range(round(5 * tau / dt)):  # α = −0.1 rad: the law wants 0.1 rad/s, the gear gives 0.01
        order = law.step(_inp(-0.1), dt)
    assert order.saturated and order.rate == pytest.approx(max_rate)
    # The error reverses to a small one: the filtered order starts from what the gear did (the
    # limit), so it comes out of saturation within a few ticks, not after τ·ln(10) ≈ 11.5 s.
    ticks = 0
    while law.step(_inp(0.002), dt).saturated or ticks == 0:
        ticks += 1
        assert ticks < round(tau / dt), "the filter wound up beyond the rate limit"
    assert ticks * dt < 0.1 * tau


def test_feedforward_bypasses_the_filter() -> None:
    law = SecondClassController(Gains(0.1, 0.0, 0.0), max_angle=math.radians(35.0), max_rate=10.0, rate_filter=5.0)
    inp = ControlInput(0.0, 0.0, 0.0, rudder_angle=0.0, feedforward_rate=0.002)
    assert law.step(inp, 0.05).rate == pytest.approx(0.002)


def test_negative_filter_is_refused() -> None:
    with pytest.raises(ValueError, match="rate_filter"):
        SecondClassController(Gains(0.1, 1.0, 1.0), max_angle=0.6, max_rate=0.04, rate_filter=-1.0)


def test_rate_lag_moves_n_times_the_lag_onto_p() -> None:
    # α'(t) ≈ α'(t − T2) + T2·α'': with α' delayed by T2 the order is unchanged to first order.
    gains = Gains(m=0.3, n=8.0, p=100.0)
    compensated = rate_lag_compensated(gains, 0.5)
    assert (compensated.m, compensated.n, compensated.p) == (0.3, 8.0, 104.0)
    alpha_rate, alpha_accel, lag = 0.002, 1e-4, 0.5
    delayed = alpha_rate - lag * alpha_accel
    assert compensated.n * delayed + compensated.p * alpha_accel == pytest.approx(
        gains.n * alpha_rate + gains.p * alpha_accel)
    assert rate_lag_compensated(gains, 0.0) is gains
    with pytest.raises(ValueError):
        rate_lag_compensated(gains, -0.1)


def test_assembled_controller_compensates_the_configured_rate_lag_of_designed_gains_only() -> None:
    ship = load_vessel(CONFIG_DIR / "vessels" / "mariner.toml")
    plain = assemble.controller(parse_config({"vessel": "mariner"}), ship, "second").gains
    lagged = assemble.controller(parse_config({"vessel": "mariner", "lags": {"rate_s": 0.5}}), ship, "second").gains
    assert lagged.p == pytest.approx(plain.p + 0.5 * plain.n) and lagged.n == plain.n
    explicit = {"vessel": "mariner", "lags": {"rate_s": 0.5}, "control": {"gains": {"m": 0.1, "n": 5.0, "p": 50.0}}}
    assert assemble.controller(parse_config(explicit), ship, "second").gains.p == 50.0


def test_no_filter_when_the_quicker_loop_comes_too_close_to_the_waves() -> None:
    # The frigate in long waves (ω_wave 0.5): the 10/ω_wave loop is just 5× slower than the waves, the
    # one with the shortened horizon is not, so neither the filter nor the shorter horizon is used.
    K, T, n1 = HULLS["frigate"]
    limits = {"max_angle": math.radians(35.0), "max_rate": math.radians(4.0)}
    design, filter_s = design_for(K, T, n1, **limits, wave_frequency=0.5)
    uncapped = koyama_lqr(K, T, n1, rate_weight=0.1 * rate_horizon_for(limits["max_angle"], limits["max_rate"], 0.5) ** 2)
    assert 0.5 / uncapped.bandwidth >= 5.0  # the first test passes...
    assert filter_s == 0.0 and design.rate_weight == pytest.approx(uncapped.rate_weight)
