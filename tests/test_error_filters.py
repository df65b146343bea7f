"""The low-passes on α and α' for a quick hull (controller.py `error_filters`, lqr.error_filters_for).

Where the waves stand less than five times faster than the loop (the 12 m boat) the 'lqr' design has
no rate filter; it low-passes α and α' in front of the law instead, re-balances the gains for their
lag, fades them in after an engage and scales them with the sea. The loop is then a quintic, checked
by its Routh array at every share of the filters between none and whole.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from minorsky.daemon import assemble, simulation
from minorsky.daemon.config import ConfigError, load_vessel, parse_config
from minorsky.daemon.controller import ControlInput, Gains, SecondClassController
from minorsky.daemon.lqr import ERROR_FILTER_GAIN_FACTORS, MIN_WAVE_SEPARATION, error_filters_for
from minorsky.daemon.stability import (
    Lags,
    UnstableGainsError,
    check_gains_or_raise,
    second_class_margins,
    second_class_polynomial,
)

from tests.conftest import REPO

VESSELS = REPO / "config" / "vessels"
FAST_A, FAST_B = 2.04 / 1.25, 1.0 / 1.25    # the 12 m boat's Minorsky form (T/K, n1/K)


def _config(vessel: str, **control: object):
    return parse_config({"vessel": vessel, "control": dict(control),
                         "estimator": {"wave_frequency_rad_s": 1.72 if vessel == "fast_boat" else 1.06}})


def test_only_a_hull_whose_waves_stand_close_to_its_loop_gets_them() -> None:
    assert error_filters_for(1.72, 0.66) == pytest.approx((1.72 / 0.66, 0.50 / 0.66))
    assert error_filters_for(MIN_WAVE_SEPARATION * 0.66, 0.66) == (0.0, 0.0)
    assert error_filters_for(None, 0.66) == (0.0, 0.0)
    for vessel in ("mariner", "tanker", "frigate"):
        config = _config(vessel)
        controller = assemble.controller(config, load_vessel(VESSELS / f"{vessel}.toml"), "second")
        assert controller.error_filters == (0.0, 0.0) and controller.rate_filter > 0.0


def test_the_fast_boat_flies_them_with_rebalanced_gains() -> None:
    profile = load_vessel(VESSELS / "fast_boat.toml")
    filtered = assemble.controller(_config("fast_boat"), profile, "second")
    plain = assemble.controller(_config("fast_boat", error_filters=False), profile, "second")
    assert plain.error_filters == (0.0, 0.0) and plain.rate_filter == 0.0
    tau_alpha, tau_rate = filtered.error_filters
    assert 1.5 < tau_alpha < 4.0 and 0.4 < tau_rate < 1.5 and tau_alpha > tau_rate
    km, kn, kp = ERROR_FILTER_GAIN_FACTORS
    assert filtered.gains.m == pytest.approx(plain.gains.m * km)
    assert filtered.gains.n == pytest.approx(plain.gains.n * kn)
    assert filtered.gains.p == pytest.approx(plain.gains.p * kp)
    # Gains by hand: no filters unless designed.
    by_hand = assemble.controller(_config("fast_boat", gains={"m": 0.5, "n": 1.6, "p": 1.6}), profile, "second")
    assert by_hand.error_filters == (0.0, 0.0)


def test_the_config_keys_are_checked() -> None:
    with pytest.raises(ConfigError, match="error_filters_full_sea_deg"):
        parse_config({"vessel": "fast_boat", "control": {"error_filters_full_sea_deg": -1.0}})
    with pytest.raises(ConfigError, match="error_filters"):
        parse_config({"vessel": "fast_boat", "control": {"error_filters": "sometimes"}})


def _step(controller: SecondClassController, alpha: float, rate: float = 0.0, sigma: float | None = None):
    return controller.step(ControlInput(alpha, rate, 0.0, wave_yaw_std=sigma), 0.1)


def test_each_term_passes_its_own_first_order_lowpass() -> None:
    gains = Gains(m=0.6, n=1.5, p=1.7)
    controller = SecondClassController(gains, math.radians(30), math.radians(8), error_filters=(2.0, 0.5))
    controller.reset()
    first = _step(controller, 0.01, 0.002)
    assert first.m_term == pytest.approx(-0.6 * 0.01) and first.n_term == pytest.approx(-1.5 * 0.002)
    _step(controller, 0.0, 0.0)
    # From 0.01 the filtered α decays as exp(−t/2 s), α' as exp(−t/0.5 s): one tick of 0.1 s.
    after = _step(controller, 0.0, 0.0)
    assert after.m_term == pytest.approx(-0.6 * 0.01 * math.exp(-0.2 / 2.0))
    assert after.n_term == pytest.approx(-1.5 * 0.002 * math.exp(-0.2 / 0.5))
    assert after.p_term == 0.0   # α'' (the model's acceleration) is not filtered
    assert after.rate == pytest.approx(after.m_term + after.n_term)


def test_they_fade_in_after_an_engage_and_scale_with_the_sea() -> None:
    controller = SecondClassController(Gains(0.6, 1.5, 1.7), math.radians(30), math.radians(8),
                                       rate_filter_fade_in=60.0, error_filters=(2.0, 0.5),
                                       error_filter_full_sea=math.radians(4.0))
    controller.reset()
    for _ in range(300):   # 30 s into the fade-in, in a full sea
        _step(controller, 0.0, sigma=math.radians(6.0))
    assert controller.error_filters_now == pytest.approx((1.0, 0.25))
    for _ in range(400):   # faded in; the learned σ_w falls to three quarters of the full sea's
        _step(controller, 0.0, sigma=math.radians(3.0))
    assert controller.error_filters_now == pytest.approx((1.5, 0.375))
    _step(controller, 0.0, sigma=None)   # no σ_w this tick: the share stays
    assert controller.error_filters_now == pytest.approx((1.5, 0.375))
    with pytest.raises(ValueError, match="error_filters"):
        SecondClassController(Gains(0.6, 1.5, 1.7), 0.5, 0.14, error_filters=(2.0, -1.0))


def test_the_quintic_reduces_to_the_cubic_and_routh_agrees_with_the_roots() -> None:
    gains = Gains(0.5448, 1.6457, 1.6679)
    lags = Lags(1.0, 0.5, 0.0)
    tiny = second_class_polynomial(FAST_A, FAST_B, gains, lags, 0.0, (1e-9, 1e-9))
    assert tiny[-4:] == pytest.approx(second_class_polynomial(FAST_A, FAST_B, gains, lags), rel=1e-6)
    quartic = second_class_polynomial(FAST_A, FAST_B, gains, lags, 2.0)
    assert second_class_polynomial(FAST_A, FAST_B, gains, lags, 2.0, (1e-9, 1e-9))[-5:] == pytest.approx(quartic, rel=1e-6)
    rng = np.random.default_rng(3)
    verdicts = set()
    for k in range(400):
        trial = Gains(*np.exp(rng.uniform(-3.0, 2.0, 3)))
        filters = tuple(float(t) for t in np.exp(rng.uniform(-2.0, 2.5, 2)))
        trial_lags = Lags(*rng.uniform(0.0, 1.0, 2), 0.0) if k % 2 else None
        stable = second_class_margins(FAST_A, FAST_B, trial, trial_lags, 0.0, filters).stable
        roots = np.roots(second_class_polynomial(FAST_A, FAST_B, trial, trial_lags, 0.0, filters))
        assert stable == bool(np.max(roots.real) < 0.0), (trial, filters, trial_lags)
        verdicts.add(stable)
    assert verdicts == {True, False}


def test_gains_stable_with_none_and_whole_filters_but_not_between_are_refused() -> None:
    gains = Gains(0.12734, 0.35432, 0.15874)
    filters = (5.9627, 0.78297)
    assert second_class_margins(FAST_A, FAST_B, gains).stable
    assert second_class_margins(FAST_A, FAST_B, gains, None, 0.0, filters).stable
    assert not second_class_margins(FAST_A, FAST_B, gains, None, 0.0, (filters[0] * 0.38, filters[1] * 0.38)).stable
    with pytest.raises(UnstableGainsError, match="of their time constants"):
        check_gains_or_raise(FAST_A, FAST_B, gains, None, "second", error_filters=filters)
    designed = assemble.controller(_config("fast_boat"), load_vessel(VESSELS / "fast_boat.toml"), "second")
    margins = check_gains_or_raise(FAST_A, FAST_B, designed.gains, None, "second", error_filters=designed.error_filters)
    assert margins.stable and "error filters" in margins.describe()


def test_transmission_lags_shorten_them_until_the_lagged_loop_passes(caplog: pytest.LogCaptureFixture) -> None:
    profile = load_vessel(VESSELS / "fast_boat.toml")
    whole = assemble.controller(_config("fast_boat"), profile, "second")
    config = parse_config({"vessel": "fast_boat", "lags": {"heading_s": 1.0, "rate_s": 0.5},
                           "estimator": {"wave_frequency_rad_s": 1.72}})
    with caplog.at_level("WARNING"):
        lagged = assemble.controller(config, profile, "second")
    lags = assemble.lags(config)
    # The whole filters fail the lagged check with the gains flown (p + n·T2); the shortened ones pass.
    with pytest.raises(UnstableGainsError):
        check_gains_or_raise(FAST_A, FAST_B, lagged.gains, lags, "second", error_filters=whole.error_filters)
    assert check_gains_or_raise(FAST_A, FAST_B, lagged.gains, lags, "second", error_filters=lagged.error_filters).stable
    share = lagged.error_filters[0] / whole.error_filters[0]
    assert 0.0 < share < 1.0 and lagged.error_filters[1] / whole.error_filters[1] == pytest.approx(share)
    assert "shortened" in caplog.text
    # A lag no share survives: none, and the loop flown is the unfiltered one (which passes).
    hopeless = parse_config({"vessel": "fast_boat", "lags": {"heading_s": 1.6, "rate_s": 0.5},
                             "estimator": {"wave_frequency_rad_s": 1.72}})
    with caplog.at_level("WARNING"):
        unfiltered = assemble.controller(hopeless, profile, "second")
    assert unfiltered.error_filters == (0.0, 0.0)
    assert second_class_margins(FAST_A, FAST_B, unfiltered.gains, assemble.lags(hopeless)).stable
    assert "no error filters" in caplog.text


def _fast_boat_ss4(error_filters: bool) -> dict:
    config = parse_config({"vessel": "fast_boat", "control": {"error_filters": error_filters},
                           "estimator": {"wave_frequency_rad_s": 1.72},
                           "sim": {"sea_state": 4, "duration_s": 300.0, "seed": 1, "engage_time_s": 30.0,
                                   "wind_rudder_deg": 0.0, "course_change_deg": 0.0}})
    return simulation.run(simulation.SimRun(config, load_vessel(VESSELS / "fast_boat.toml"))).summary


def test_on_the_fast_boat_in_a_seaway_they_cut_rudder_travel_at_little_cost() -> None:
    filtered, plain = _fast_boat_ss4(True), _fast_boat_ss4(False)
    assert filtered["rudder_travel_deg_per_min"] < 0.5 * plain["rudder_travel_deg_per_min"]
    assert filtered["koyama_cost"] < 1.2 * plain["koyama_cost"]


def test_a_recording_made_before_them_replays_without_them() -> None:
    from minorsky.daemon.replay import recorded_config

    recorded = _config("fast_boat").model_dump(mode="json", exclude_none=True)
    assert recorded["control"]["error_filters"] is True
    del recorded["control"]["error_filters"]
    old = parse_config(recorded_config(recorded))
    assert old.control.error_filters is False
    assert assemble.controller(old, load_vessel(VESSELS / "fast_boat.toml"), "second").error_filters == (0.0, 0.0)


def test_check_and_sim_take_the_filters_as_flown(config_dir, capsys: pytest.CaptureFixture[str]) -> None:
    from minorsky.daemon.cli import main

    path = config_dir / "fast_lagged.toml"
    path.write_text('vessel = "fast_boat"\n[estimator]\nwave_frequency_rad_s = 1.72\n'
                    '[lags]\nheading_s = 1.0\nrate_s = 0.5\n')
    # The whole filters fail the lagged check; the shortened ones are what is flown and checked.
    assert main(["check", "--config", str(path)]) == 0
    out = capsys.readouterr().out
    assert "error filters τ_α" in out and "All stability conditions hold" in out
    assert main(["sim", "--config", str(path), "--no-progress", "--duration", "10"]) == 0


def test_a_listed_magnetic_compass_counts_its_card_lag_unless_compensated(caplog: pytest.LogCaptureFixture) -> None:
    # The 2 s card of a magnetic compass delays the heading like T1 while it steers: the filtered loop
    # swung by ±16° after a fail-over to it (fast boat, SS4). Uncompensated, the lagged loop fails every
    # share, so none is flown; a card without lag (0 s) leaves them whole. Compensated with the rate
    # gyro (daemon/card_lag.py) the card is no lag, and the law holds the filters while it steers
    # without a trusted gyro (tests/test_card_lag.py): whole.
    profile = load_vessel(VESSELS / "fast_boat.toml")

    def flown(card_s: float, sources: list[str], compensated: bool = False) -> tuple[float, float]:
        config = parse_config({"vessel": "fast_boat",
                               "lags": {"magnetic_card_s": card_s,
                                        "magnetic_card_compensation": "on" if compensated else "off"},
                               "daemon": {"heading_sources": sources}, "estimator": {"wave_frequency_rad_s": 1.72}})
        return assemble.controller(config, profile, "second").error_filters

    whole = assemble.controller(_config("fast_boat"), profile, "second").error_filters
    with caplog.at_level("WARNING"):
        assert flown(2.0, ["gyrocompass", "magnetic"]) == (0.0, 0.0)
    assert "no error filters" in caplog.text and "card lag (lags.magnetic_card_s, uncompensated)" in caplog.text
    assert flown(0.0, ["gyrocompass", "magnetic"]) == whole
    assert flown(2.0, ["gyrocompass"]) == whole          # no magnetic compass, no card
    shortened = flown(1.0, ["magnetic"])
    assert 0.0 < shortened[0] < whole[0]
    assert flown(2.0, ["gyrocompass", "magnetic"], compensated=True) == whole
    assert flown(2.0, ["magnetic"], compensated=True) == whole
    # "auto" compensates a lone magnetic compass only; "off" (the default) none.
    def compensation(sources: list[str], mode: str | None) -> object:
        lags = {} if mode is None else {"magnetic_card_compensation": mode}
        return assemble.card_lag_compensation(parse_config({"vessel": "fast_boat", "lags": lags,
                                                            "daemon": {"heading_sources": sources}}))

    assert compensation(["magnetic"], "auto") is not None and compensation(["gyrocompass", "magnetic"], "auto") is None
    assert compensation(["gyrocompass", "magnetic"], "on") is not None and compensation(["magnetic"], None) is None


def test_a_rate_filter_set_by_hand_flies_alone() -> None:
    # One filter on the law, not both: with both, start-up refused a config that had run (the sextic
    # failed with T1 = 1 s, T2 = 0.5 s) and `check` never showed that loop.
    profile = load_vessel(VESSELS / "fast_boat.toml")
    config = parse_config({"vessel": "fast_boat", "control": {"rate_filter_s": 0.25},
                           "lags": {"heading_s": 1.0, "rate_s": 0.5}, "estimator": {"wave_frequency_rad_s": 1.72}})
    controller = assemble.controller(config, profile, "second")
    assert controller.rate_filter == 0.25 and controller.error_filters == (0.0, 0.0)
    plain = assemble.controller(_config("fast_boat", error_filters=False, rate_filter_s=0.25), profile, "second")
    assert controller.gains.m == pytest.approx(plain.gains.m)   # not re-balanced
    check_gains_or_raise(FAST_A, FAST_B, controller.gains, assemble.lags(config), "second", 0.25, fade_in=True)


def test_when_no_share_survives_the_lags_the_plain_gains_fly() -> None:
    # T1 = 1.8 s: the re-balanced gains fail condition 2 unfiltered (m × 1.25 shrinks n − m·T1), the
    # plain ones pass; the daemon used to refuse to start where the plain design flies.
    profile = load_vessel(VESSELS / "fast_boat.toml")
    config = parse_config({"vessel": "fast_boat", "lags": {"heading_s": 1.8}, "estimator": {"wave_frequency_rad_s": 1.72}})
    controller = assemble.controller(config, profile, "second")
    assert controller.error_filters == (0.0, 0.0)
    plain = assemble.controller(_config("fast_boat", error_filters=False), profile, "second")
    assert controller.gains == plain.gains
    check_gains_or_raise(FAST_A, FAST_B, controller.gains, assemble.lags(config), "second")
    with pytest.raises(UnstableGainsError):
        check_gains_or_raise(FAST_A, FAST_B, assemble.rebalanced(plain.gains), assemble.lags(config), "second")


def test_a_leading_coefficient_that_is_zero_fails() -> None:
    # A = p·T3: the cubic fails condition 0; the filtered polynomial keeps its zero leading term and fails too.
    gains, lags = Gains(0.5, 1.6, FAST_A / 0.5), Lags(0.0, 0.0, 0.5)
    assert not second_class_margins(FAST_A, FAST_B, gains, lags).stable
    for filters in ((1.0, 0.0), (0.0, 1.0), (1.0, 1.0)):
        polynomial = second_class_polynomial(FAST_A, FAST_B, gains, lags, 0.0, filters)
        assert len(polynomial) == 4 + sum(t > 0.0 for t in filters) and polynomial[0] == 0.0
        assert not second_class_margins(FAST_A, FAST_B, gains, lags, 0.0, filters).stable
