"""The magnetic card's lag taken out with the rate gyro (daemon/card_lag.py), and what it does to the loop:
the law holds its error filters while a card steers without a trusted gyro."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from minorsky.daemon import simulation
from minorsky.daemon.card_lag import CardLagCompensation
from minorsky.daemon.config import load_vessel, parse_config
from minorsky.daemon.controller import ControlInput, Gains, SecondClassController
from minorsky.daemon.sources import ReadingMapper

from conftest import CONFIG_DIR

TAU = 2.0            # s, the card
DT = 0.01            # s, the truth's step
WAVE = 1.7           # rad/s, a 12 m boat's encounter frequency in SS4


def _truth(t: float) -> tuple[float, float]:
    """A 1°/s turn with 4° of wave yaw on it: heading (rad) and its rate (rad/s)."""
    amplitude = math.radians(4.0)
    return (math.radians(10.0) + math.radians(1.0) * t + amplitude * math.sin(WAVE * t),
            math.radians(1.0) + amplitude * WAVE * math.cos(WAVE * t))


def _run(compensation: CardLagCompensation, seconds: float, gyro_until: float = math.inf,
         start: float = 0.0, card: float | None = None) -> tuple[list[float], list[float], list[float], float]:
    """The card (an exact first-order lag of the truth) read at 5 Hz, the gyro at 20 Hz: the
    compensated heading's errors, the card's own errors, the compensated headings, the card's state."""
    errors, card_errors, headings = [], [], []
    steps = round(seconds / DT)
    card = _truth(start)[0] if card is None else card
    for k in range(1, steps + 1):
        t = start + k * DT
        heading, rate = _truth(t)
        card += (heading - card) * (1.0 - math.exp(-DT / TAU))
        if k % 5 == 0 and t <= gyro_until:
            compensation.rate(rate, t)
        if k % 20 == 0:
            shown = compensation.heading(card % (2 * math.pi), t)
            headings.append(shown)
            if t > 5 * TAU:
                errors.append(math.remainder(shown - heading, 2 * math.pi))
                card_errors.append(math.remainder(card - heading, 2 * math.pi))
    return errors, card_errors, headings, card


def test_the_card_lag_is_taken_out_of_a_turn_in_a_seaway() -> None:
    compensation = CardLagCompensation(TAU, rate_timeout=1.0)
    errors, card_errors, _, _ = _run(compensation, 60.0)
    assert max(map(abs, card_errors)) > math.radians(4.0)       # 2° behind in the turn, ±3.5° of the waves' phase
    # What is left is the gyro's 20 Hz hold (the lag of a held rate): a twentieth of the card's error.
    assert max(map(abs, errors)) < 0.05 * max(map(abs, card_errors))
    assert compensation.active(60.0)


def test_a_card_lag_set_wrong_leaves_its_share_of_the_lag() -> None:
    # Set to 1.5 s for a 2 s card: a quarter of the lag's effect stays, no more (not a new error).
    errors, card_errors, _, _ = _run(CardLagCompensation(1.5, rate_timeout=1.0), 60.0)
    ratio = np.sqrt(np.mean(np.square(errors))) / np.sqrt(np.mean(np.square(card_errors)))
    assert 0.1 < ratio < 0.35


def test_the_correction_fades_smoothly_when_the_gyro_goes_silent() -> None:
    compensation = CardLagCompensation(TAU, rate_timeout=1.0)
    _, _, before, card = _run(compensation, 30.0)
    correction = compensation.correction
    assert abs(correction) > math.radians(0.5)
    _, _, after, _ = _run(compensation, 30.0, gyro_until=30.0, start=30.0, card=card)
    assert not compensation.active(31.5)
    # No jump: from one 5 Hz reading to the next the shown heading moves as the ship and card do
    # (≤ 1.3°/s of turn and wave rate through the card), never by the correction at once.
    steps_before = np.abs(np.diff(np.unwrap(before)))
    steps = np.abs(np.diff(np.unwrap([before[-1], *after])))
    assert steps.max() < steps_before.max()
    assert abs(compensation.correction) < 1e-4 * abs(correction) + 1e-9   # 14 τ later: the card as it reads


def test_an_untrusted_gyro_is_not_used() -> None:
    compensation = CardLagCompensation(TAU, rate_timeout=1.0)
    assert compensation.heading(1.0, 0.0) == 1.0                # no gyro yet: the card as it reads
    compensation.trust_rate(False)
    compensation.rate(math.radians(10.0), 0.05)
    assert not compensation.active(0.05) and compensation.heading(1.0, 0.1) == 1.0
    compensation.trust_rate(True)
    for k in range(1, 41):
        compensation.rate(math.radians(10.0), 0.1 + 0.05 * k)
    assert compensation.active(2.1)
    assert compensation.heading(1.0, 2.1) > 1.0 + 0.5 * TAU * math.radians(10.0) * (1 - math.exp(-2.0 / TAU))
    with pytest.raises(ValueError, match="time_constant"):
        CardLagCompensation(0.0, 1.0)


def test_the_mapper_corrects_the_magnetic_heading_only() -> None:
    mapper = ReadingMapper(card=CardLagCompensation(TAU, rate_timeout=1.0))
    for k in range(200):
        mapper.map_one("rate_gyro", math.radians(2.0), 0.05 * k)
    magnetic = mapper.map_one("magnetic", 1.0, 10.0)
    gyrocompass = mapper.map_one("gyrocompass", 1.0, 10.0)
    assert magnetic.value == pytest.approx(1.0 + TAU * math.radians(2.0), rel=1e-3)
    assert gyrocompass.value == 1.0
    assert not mapper.card_uncompensated(10.0) and mapper.card_uncompensated(12.0)
    assert not ReadingMapper().card_uncompensated(12.0)         # no compensation configured: nothing held


def test_the_law_holds_its_error_filters_while_the_heading_lags() -> None:
    gains = Gains(0.05, 0.5, 0.4)
    filtered = SecondClassController(gains, math.radians(35), math.radians(5), error_filters=(2.6, 0.76))
    plain = SecondClassController(gains, math.radians(35), math.radians(5))
    filtered.reset(), plain.reset()
    rng = np.random.default_rng(3)
    for k in range(100):
        inp = ControlInput(*rng.normal(0.0, 0.02, 3), heading_lagged=True)
        assert filtered.step(inp, 0.05).rate == plain.step(inp, 0.05).rate
    assert filtered.error_filters_now == (0.0, 0.0)
    # Released: the filters are back, and they filter (a step in α reaches the order late).
    step = ControlInput(0.1, 0.0, 0.0)
    assert abs(filtered.step(step, 0.05).m_term) < 0.1 * abs(plain.step(step, 0.05).m_term)
    assert filtered.error_filters_now == (2.6, 0.76)


def _magnetic_only(mode: str, seed: int) -> simulation.SimResult:
    profile = load_vessel(CONFIG_DIR / "vessels" / "fast_boat.toml")
    config = parse_config({"vessel": "fast_boat",
                           "sim": {"seed": seed, "sea_state": 4, "duration_s": 240.0, "engage_time_s": 30.0,
                                   "wind_rudder_deg": 0.0, "course_change_deg": 0.0,
                                   "gyrocompass": {"enabled": False}, "magnetic": {"enabled": True, "lag_s": TAU}},
                           "daemon": {"heading_sources": ["magnetic"]},
                           "lags": {"magnetic_card_s": TAU, "magnetic_card_compensation": mode},
                           "estimator": {"wave_frequency_rad_s": 1.72}})
    return simulation.run(simulation.SimRun(config, profile))


def test_a_boat_steering_by_its_card_alone_steers_as_without_the_lag() -> None:
    # The 12 m boat (T = 2 s) steering by a 2 s card, SS4: the card's lag in the loop costs damping
    # (seed §9). Compensated, J and the rudder's travel come near those of a card without lag, which
    # lets the error filters fly as well (bench: J 1.17 → 0.49 deg², travel 42 → 10.7 °/min, 3 seeds).
    uncompensated, compensated = _magnetic_only("off", 2), _magnetic_only("auto", 2)
    j_off, j_on = uncompensated.summary["koyama_cost"], compensated.summary["koyama_cost"]
    travel_off = uncompensated.summary["rudder_travel_deg_per_min"]
    travel_on = compensated.summary["rudder_travel_deg_per_min"]
    assert j_on < 0.75 * j_off and travel_on < 0.5 * travel_off
    assert compensated.summary["rms_heading_error_deg"] < 1.0


def test_a_stuck_gyro_stops_the_compensation_and_holds_the_filters(tmp_path: Path) -> None:
    from fake_clock_rig import Rig, write_config

    extra = ('[sim.magnetic]\nenabled = true\n[sim.gyrocompass]\nenabled = false\n'
             '[daemon]\nheading_sources = ["magnetic"]\n[lags]\nmagnetic_card_compensation = "auto"\n')
    path = write_config(tmp_path, vessel="fast_boat", sea_state=4, extra=extra)
    path.write_text(path.read_text().replace("wave_frequency_rad_s = 0.95\n", ""), encoding="utf-8")
    rig = Rig(path)
    loop = rig.daemon.assembly.loop
    card = loop.mapper.card
    assert card is not None and loop.controller.error_filters != (0.0, 0.0)
    rig.step(20.0)
    assert rig.command(command="engage")["mode"] == "auto"
    rig.step(60.0)
    assert card.active(rig.time) and loop.controller.error_filters_now[0] > 0.0
    rig.filters.append(lambda source, value: math.radians(-10.0) if source == "rate_gyro" else value)   # stuck
    rig.step(3.0)
    # The card's own turn disagrees with the gyro's: not used, long before the health finds it frozen.
    assert not card.active(rig.time) and rig.daemon.supervisor.rate_valid()
    assert loop.controller.error_filters_now == (0.0, 0.0)
    rig.step(27.0)
    assert not rig.daemon.supervisor.rate_valid() and not card.active(rig.time)
    assert abs(card.correction) < math.radians(0.05)            # faded to the card as it reads


def test_the_lag_step_is_exact_for_a_held_input() -> None:
    """daemon/first_order_lag.lag_step against a fine Euler run of τ·L̇ = u − L, and one long step
    against many short ones (the card's correction and both gyro checks advance by it)."""
    from minorsky.daemon.first_order_lag import lag_step

    lagged, held, tau, dt = 0.3, -0.1, 2.0, 1.7
    euler, integral, steps = lagged, 0.0, 200_000
    for _ in range(steps):
        integral += euler * dt / steps
        euler += (held - euler) / tau * dt / steps
    after, turned = lag_step(lagged, held, dt, tau)
    assert after == pytest.approx(euler, abs=1e-5) and turned == pytest.approx(integral, abs=1e-5)
    chained, total = lagged, 0.0
    for _ in range(17):
        chained, part = lag_step(chained, held, dt / 17, tau)
        total += part
    assert chained == pytest.approx(after, abs=1e-12) and total == pytest.approx(turned, abs=1e-12)
