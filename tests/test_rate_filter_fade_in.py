"""The rate filter fades in after an engage (`control.rate_filter_fade_in_s`).

At an engage the loop has a transient to answer (the swing the ship had when AUTO took over);
there the filter's lag costs more than it saves, so its time constant grows from 0 to τ_f over
the fade-in. Checked: the time constant's course, that the first order after an engage is the
unfiltered law's, that the config reaches the controller, that every loop the fade passes through
is stable for the shipped designs, and on the simulated Mariner that the engage costs less.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from conftest import CONFIG_DIR
from test_daemon import RecordingNotifier

from minorsky.daemon import assemble
from minorsky.daemon.config import ConfigError, load_vessel, parse_config
from minorsky.daemon.controller import ControlInput, Gains, SecondClassController
from minorsky.daemon.helm import CommandError
from minorsky.daemon.replay import recorded_config
from minorsky.daemon.runtime import Daemon, build
from minorsky.daemon.simulation import SimRun, run
from minorsky.daemon.stability import Lags, UnstableGainsError, check_gains_or_raise, second_class_margins

GAINS = Gains(m=0.1, n=0.0, p=0.0)
DT = 0.05


def _inp(alpha: float) -> ControlInput:
    return ControlInput(heading_error=alpha, heading_error_rate=0.0, heading_error_accel=0.0, rudder_angle=0.0)


def _law(fade_in: float, tau: float = 2.0) -> SecondClassController:
    return SecondClassController(GAINS, max_angle=math.radians(35.0), max_rate=10.0, rate_filter=tau,
                                 rate_filter_fade_in=fade_in)


def test_the_time_constant_grows_from_zero_to_the_filter_after_an_engage() -> None:
    law = _law(fade_in=10.0)
    assert law.rate_filter_now == 2.0          # never engaged: the filter is in
    law.reset(0.0)
    assert law.rate_filter_now == 0.0
    for _ in range(round(5.0 / DT)):
        law.step(_inp(-0.01), DT)
    assert law.rate_filter_now == pytest.approx(1.0)
    for _ in range(round(6.0 / DT)):
        law.step(_inp(-0.01), DT)
    assert law.rate_filter_now == 2.0
    law.reset(0.0)                              # the next engage fades in again
    assert law.rate_filter_now == 0.0


def test_the_first_order_after_an_engage_is_the_unfiltered_laws() -> None:
    faded, filtered = _law(fade_in=60.0), _law(fade_in=0.0)
    unfiltered = SecondClassController(GAINS, max_angle=math.radians(35.0), max_rate=10.0)
    for law in (faded, filtered, unfiltered):
        law.reset(0.0)
    first = [law.step(_inp(-0.01), DT).rate for law in (faded, filtered, unfiltered)]
    assert first[0] == first[2]
    assert first[1] < 0.1 * first[2]            # the full filter passes only 1 − e^(−dt/τ) of the step
    # A second into the fade the order is still close to the law's (τ = 2 s · 1/60 then).
    for _ in range(round(1.0 / DT)):
        rates = [law.step(_inp(-0.01), DT).rate for law in (faded, filtered, unfiltered)]
    assert rates[0] == pytest.approx(rates[2], rel=0.05)
    assert rates[1] < 0.5 * rates[2]


def test_the_fade_in_is_stepped_exactly_for_its_growing_time_constant() -> None:
    """τ = τ_f·t/T: after a step of the input at t₁ the lag decays as (t₁/t)^(T/τ_f), even when the
    fade-in is short against τ_f (T = 1 s, τ_f = 2 s)."""
    law = _law(fade_in=1.0, tau=2.0)
    law.reset(0.0)
    first = law.step(_inp(-0.01), DT).rate
    assert first == pytest.approx(0.001, rel=1e-12)          # the law's own m·|α| at the first tick
    for _ in range(round(0.5 / DT) - 1):
        law.step(_inp(-0.01), DT)                            # t = 0.5 s: the order still 0.001
    for _ in range(round(0.5 / DT)):
        rate = law.step(_inp(-0.03), DT).rate                # the error triples at t₁ = 0.5 s
    assert rate == pytest.approx(0.003 - 0.002 * 0.5 ** 0.5, rel=1e-9)   # t = 1.0 s, T/τ_f = 0.5
    after = law.step(_inp(-0.03), DT).rate                   # then the full filter's exact step
    assert 0.003 - after == pytest.approx((0.003 - rate) * math.exp(-DT / 2.0), rel=1e-9)


def test_the_fade_in_comes_from_the_config_and_is_checked() -> None:
    ship = load_vessel(CONFIG_DIR / "vessels" / "mariner.toml")
    default = assemble.controller(parse_config({"vessel": "mariner"}), ship, "second")
    assert default.rate_filter_fade_in == 60.0 and default.rate_filter > 0.0
    off = assemble.controller(parse_config({"vessel": "mariner", "control": {"rate_filter_fade_in_s": 0.0}}),
                              ship, "second")
    assert off.rate_filter_fade_in == 0.0
    with pytest.raises(ConfigError, match="rate_filter_fade_in_s"):
        parse_config({"vessel": "mariner", "control": {"rate_filter_fade_in_s": -1.0}})
    with pytest.raises(ValueError, match="rate_filter_fade_in"):
        _law(fade_in=math.nan)


@pytest.mark.parametrize("vessel", ["mariner", "tanker", "frigate"])
@pytest.mark.parametrize("wave_frequency", [0.7, 0.95, 1.25])  # SS6 to SS2: each hull filters
def test_every_loop_the_fade_passes_through_is_stable(vessel: str, wave_frequency: float) -> None:
    """The start-up check is at the full filter; the fade passes through every τ below it."""
    profile = load_vessel(CONFIG_DIR / "vessels" / f"{vessel}.toml")
    config = parse_config({"vessel": vessel, "estimator": {"wave_frequency_rad_s": wave_frequency}})
    law = assemble.controller(config, profile, "second")
    assert law.rate_filter > 0.0
    A, B = assemble.minorsky_form(profile)
    for k in range(11):
        tau = law.rate_filter * k / 10
        margins = second_class_margins(A, B, law.gains, assemble.lags(config), tau)
        assert margins.stable, (tau, margins.describe())


def test_the_engage_transient_costs_less_with_the_fade_in() -> None:
    """Mariner, sea state 6, engaged after 30 s: the swing it had then is stopped with less rudder."""
    profile = load_vessel(CONFIG_DIR / "vessels" / "mariner.toml")
    costs = {}
    for fade_in in (0.0, 60.0):
        data = {"vessel": "mariner", "estimator": {"wave_frequency_rad_s": 0.7},
                "control": {"rate_filter_fade_in_s": fade_in},
                "sim": {"seed": 1, "sea_state": 6, "duration_s": 150.0, "engage_time_s": 30.0,
                        "wind_rudder_deg": 0.0, "course_change_deg": 0.0}}
        costs[fade_in] = run(SimRun(parse_config(data), profile)).summary["koyama_cost"]
    assert costs[60.0] < 0.9 * costs[0.0], costs


def test_both_ends_of_the_fade_in_cover_every_time_constant_between() -> None:
    """What `check_gains_or_raise(fade_in=True)` relies on: stable without the filter and with τ_f
    means stable at every τ in between (the conditions are linear or concave in τ). Seeded random
    loops, with lags, on both signs of B (a course-unstable hull)."""
    rng = np.random.default_rng(7)
    checked = 0
    for _ in range(4000):
        A, B = 10 ** rng.uniform(-1, 3), rng.choice([-1.0, 1.0]) * 10 ** rng.uniform(-1, 2)
        gains = Gains(m=10 ** rng.uniform(-4, 0), n=10 ** rng.uniform(-2, 2), p=10 ** rng.uniform(-1, 3))
        lags = Lags(*(rng.uniform(0.0, 2.0, size=3) * (rng.uniform() < 0.5)))
        tau = 10 ** rng.uniform(-1, 1.5)
        if not (second_class_margins(A, B, gains, lags, 0.0).stable and second_class_margins(A, B, gains, lags, tau).stable):
            continue
        checked += 1
        for k in range(1, 20):
            assert second_class_margins(A, B, gains, lags, tau * k / 20).stable, (A, B, gains, lags, tau, k)
    assert checked > 100


def test_the_start_up_check_refuses_a_fade_through_an_unstable_loop() -> None:
    """With T3 the unfiltered loop can fail where the filtered one holds (A − p·T3 < 0 < A − p·T3 + τ·B)."""
    A, B, gains, lags, tau = 10.0, 5.0, Gains(m=0.01, n=3.0, p=8.0), Lags(0.0, 0.0, 1.5), 2.0
    assert second_class_margins(A, B, gains, lags, tau).stable
    assert not second_class_margins(A, B, gains, lags, 0.0).stable
    check_gains_or_raise(A, B, gains, lags, "second", tau)
    with pytest.raises(UnstableGainsError, match="rate_filter_fade_in_s") as refused:
        check_gains_or_raise(A, B, gains, lags, "second", tau, fade_in=True)
    assert refused.value.margins.rate_filter == 0.0


def test_a_recording_made_before_the_fade_in_replays_without_it() -> None:
    recorded = parse_config({"vessel": "mariner"}).model_dump(mode="json")
    assert recorded["control"]["rate_filter_fade_in_s"] == 60.0
    assert recorded_config(recorded) == recorded                  # a new recording: as recorded
    del recorded["control"]["rate_filter_fade_in_s"]              # one made before the key existed
    old = recorded_config(recorded)
    assert parse_config(old).control.rate_filter_fade_in_s == 0.0
    assert "rate_filter_fade_in_s" not in recorded["control"]     # the recording's own data is left alone


FRIGATE = CONFIG_DIR / "vessels" / "frigate.toml"
T3_LAG = Lags(0.0, 0.0, 0.5)


def _frigate_with_t3(directory: Path, gains: Gains, fade_in: float) -> Path:
    """A frigate config with explicit gains, a 2 s rate filter and T3 = 0.5 s (written to `directory`)."""
    path = directory / f"frigate-fade{fade_in:g}.toml"
    path.write_text(f"""vessel = "{FRIGATE}"
[control]
rate_filter_s = 2.0
rate_filter_fade_in_s = {fade_in}
[control.gains]
m = {gains.m}
n = {gains.n}
p = {gains.p}
[lags]
accel_s = {T3_LAG.accel}
[daemon]
control_socket = "{directory / 'ctl.sock'}"
state_dir = "{directory / 'state'}"
""", encoding="utf-8")
    return path


def _frigate_gains(p_over_limit: float) -> Gains:
    """p as a multiple of A/T3, where the unfiltered loop's condition 0 (A − p·T3 > 0) fails."""
    A, _ = assemble.minorsky_form(load_vessel(FRIGATE))
    return Gains(m=0.002, n=1.0, p=p_over_limit * A / T3_LAG.accel)


def test_the_daemon_refuses_to_start_with_gains_unstable_while_the_filter_fades_in(tmp_path: Path) -> None:
    """runtime.build checks the unfiltered loop too; with the fade-in off the same config starts."""
    A, B = assemble.minorsky_form(load_vessel(FRIGATE))
    gains = _frigate_gains(1.05)
    assert second_class_margins(A, B, gains, T3_LAG, 2.0).stable
    assert not second_class_margins(A, B, gains, T3_LAG, 0.0).stable
    build(_frigate_with_t3(tmp_path, gains, fade_in=0.0))
    with pytest.raises(UnstableGainsError, match="fades in"):
        build(_frigate_with_t3(tmp_path, gains, fade_in=60.0))


def test_the_gains_command_refuses_gains_unstable_while_the_filter_fades_in(tmp_path: Path) -> None:
    stable, unfiltered_unstable = _frigate_gains(0.5), _frigate_gains(1.05)
    daemon = Daemon(_frigate_with_t3(tmp_path, stable, fade_in=60.0), notifier=RecordingNotifier())
    status = daemon.command({"command": "status"})
    assert status["gains"]["rate_filter_s"] == 2.0 and status["gains"]["rate_filter_now_s"] == 2.0  # not engaged yet
    with pytest.raises(CommandError, match="fades in"):
        daemon.command({"command": "gains", "p": unfiltered_unstable.p})
    assert daemon.assembly.loop.controller.gains == stable
    daemon.command({"command": "gains", "p": 0.9 * stable.p})      # stable at both ends: taken
    assert daemon.assembly.loop.controller.gains.p == pytest.approx(0.9 * stable.p)
