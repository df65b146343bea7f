"""The rate gyro's turn against the steering compass's (daemon/gyro_check.py): a stuck or wrong gyro is
found in seconds, a compass step or a card's lag is not taken for one."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from minorsky.daemon.gyro_check import PERSISTENCE_S, GyroTurnCheck, turn_limit
from minorsky.estimation.health import DISAGREES

from fake_clock_rig import engaged_quiet

DT = 0.05
LIMIT = turn_limit(math.radians(0.2), math.radians(0.1))


def _ship(t: float, wave_deg: float = 5.0) -> tuple[float, float]:
    """Heading (rad) and rate (rad/s): a slow weave about north with 5° of wave yaw at 1.7 rad/s."""
    wave, w = math.radians(wave_deg), 1.7
    return (math.radians(3.0) * math.sin(0.05 * t) + wave * math.sin(w * t),
            math.radians(3.0) * 0.05 * math.cos(0.05 * t) + wave * w * math.cos(w * t))


def _run(seconds: float, gyro=None, compass=None, card_lag: float = 0.0, told_lag: float | None = None,
         seed: int = 1, wave_deg: float = 5.0, bias_deg_s: float = 0.0) -> tuple[float, float | None]:
    """Feed the check for `seconds`: the largest |mismatch| and the time it first disagreed (None: never)."""
    rng = np.random.default_rng(seed)
    check, card, first, worst = GyroTurnCheck(), None, None, 0.0
    for k in range(round(seconds / DT)):
        t = k * DT
        heading, rate = _ship(t, wave_deg)
        rate = (rate if gyro is None else gyro(t, rate)) + math.radians(bias_deg_s)
        check.gyro(t, rate + rng.normal(0.0, math.radians(0.05)), timeout=1.0)
        if card_lag > 0.0:
            card = heading if card is None else card + (heading - card) * (1.0 - math.exp(-DT / card_lag))
            heading = card
        if k % 2 == 0:   # a 10 Hz compass, valid 0.02 s before the tick (between two gyro readings), 0–360°
            valid = t - 0.02
            shown = (_ship(valid, wave_deg)[0] if card_lag == 0.0 else heading) + rng.normal(0.0, math.radians(0.1))
            shown = (shown if compass is None else compass(t, shown)) % (2 * math.pi)
            check.heading(valid, "gyrocompass", shown, LIMIT, card_lag if told_lag is None else told_lag)
        if first is None and check.disagrees(t):
            first = t
        if check.mismatch is not None:
            worst = max(worst, abs(check.mismatch))
    return worst, first


def test_a_healthy_gyro_and_compass_agree_in_a_seaway() -> None:
    worst, first = _run(300.0)
    assert first is None
    assert worst < 0.25 * LIMIT


def test_a_card_is_compared_through_its_lag() -> None:
    worst, first = _run(300.0, card_lag=2.0)
    assert first is None and worst < 0.4 * LIMIT
    # Compared as if it had none, the card's lag of the wave yaw swings past the limit.
    assert _run(300.0, card_lag=2.0, told_lag=0.0)[0] > LIMIT


@pytest.mark.parametrize(("stuck_deg_s", "wave_deg"), [(-10.0, 5.0), (-2.0, 0.0), (3.0, 0.0), (3.0, 1.0)])
def test_a_stuck_gyro_disagrees_within_seconds(stuck_deg_s: float, wave_deg: float) -> None:
    # At a large rate in a seaway; at a small one where the wave yaw does not hide it (the compass sees
    # the waves a stuck gyro does not, and the mismatch dips under the limit with them).
    _, first = _run(60.0, gyro=lambda t, rate: math.radians(stuck_deg_s) if t >= 20.0 else rate, wave_deg=wave_deg)
    assert first is not None and 20.0 < first < 20.0 + PERSISTENCE_S + 3.0


def test_a_compass_step_is_not_the_gyro() -> None:
    # A 20° jump of the compass makes the turns differ for one window, not longer.
    _, first = _run(60.0, compass=lambda t, heading: heading + (math.radians(20.0) if t >= 20.0 else 0.0))
    assert first is None


def test_a_biased_gyro_is_not_a_wrong_one() -> None:
    # 1.5°/s of bias (an uncalibrated MEMS gyro): its own slow mean, not a fixed allowance (review).
    worst, first = _run(300.0, bias_deg_s=1.5)
    assert first is None and worst < 0.5 * LIMIT
    _, first = _run(60.0, bias_deg_s=1.5, gyro=lambda t, rate: math.radians(-10.0) if t >= 30.0 else rate)
    assert first is not None and first < 30.0 + PERSISTENCE_S + 3.0


def test_no_verdict_outlives_the_comparisons_or_blames_a_still_compass() -> None:
    check = GyroTurnCheck()
    for k in range(1200):   # 60 s; the gyro stuck at 5°/s from 20 s, the compass steady
        t = k * DT
        check.gyro(t, math.radians(5.0) if t >= 20.0 else 0.0, timeout=1.0)
        if k % 2 == 0 and t < 40.0:
            check.heading(t, "gyrocompass", math.radians(0.02 * (k % 7)), LIMIT, 0.0)   # moving by noise
    assert check.disagrees(39.9) and not check.disagrees(45.0)   # the compass went silent at 40 s
    # A compass unchanged through the window may be the frozen one: the gyro is not judged against it.
    check = GyroTurnCheck()
    for k in range(1200):
        t = k * DT
        check.gyro(t, math.radians(5.0), timeout=1.0)
        if k % 2 == 0:
            check.heading(t, "gyrocompass", 0.3, LIMIT, 0.0, compass_moving=t < 20.0)
    assert not check.disagrees(59.9)


def test_a_gyro_gap_starts_over() -> None:
    check = GyroTurnCheck()
    for k in range(200):
        check.gyro(k * DT, 0.0, timeout=1.0)
        check.heading(k * DT, "gyrocompass", 0.0, LIMIT, 0.0)
    assert check.mismatch == pytest.approx(0.0)
    check.gyro(20.0, math.radians(30.0), timeout=1.0)       # back after 10 s silent
    assert check.mismatch is None and not check.disagrees(20.0)
    # and compares again from there: the ship turning at the gyro's 30°/s agrees with it.
    for k in range(1, 200):
        t = 20.0 + k * DT
        check.gyro(t, math.radians(30.0), timeout=1.0)
        check.heading(t, "gyrocompass", math.radians(30.0) * (t - 20.0) % (2 * math.pi), LIMIT, 0.0)
    assert check.mismatch == pytest.approx(0.0, abs=1e-9) and not check.disagrees(29.9)
    # A gap of a few intervals (not yet the timeout) starts over too, and with a card's lag waits 3 τ.
    check.heading(30.0, "magnetic", 0.0, LIMIT, 2.0)
    check.gyro(30.05, 0.0, timeout=1.0)
    check.gyro(30.10, 0.0, timeout=1.0)
    check.gyro(30.6, 0.0, timeout=1.0)
    check.heading(30.6, "magnetic", 0.0, LIMIT, 2.0)
    assert check.mismatch is None
    with pytest.raises(ValueError, match="persistence > window"):
        GyroTurnCheck(window=3.0, persistence=2.0)


def test_a_gyro_stuck_at_a_turn_is_dropped_before_it_steers_the_boat_away(tmp_path: Path) -> None:
    # The 12 m boat, SS4, a gyro stuck at −10°/s: the frozen check needed 10 s, and the estimate followed
    # the gyro against the lone compass meanwhile (21° off course). Now it is out in under 7 s.
    rig = engaged_quiet(tmp_path, "fast_boat", 4)
    loop, supervisor = rig.daemon.assembly.loop, rig.daemon.supervisor
    rig.filters.append(lambda source, value: math.radians(-10.0) if source == "rate_gyro" else value)
    worst, dropped = 0.0, None
    for k in range(600):
        rig.step(0.1)
        off = math.remainder(math.radians(rig.true_heading_deg()) - loop.set_heading_value, 2 * math.pi)
        worst = max(worst, abs(math.degrees(off)))
        if dropped is None and not supervisor.rate_valid():
            dropped = k * 0.1
            assert supervisor.statuses["rate_gyro"].reason == DISAGREES
    assert dropped is not None and dropped < 7.0
    assert worst < 15.0


@pytest.mark.parametrize(("vessel", "sea_state"), [("fast_boat", 6), ("mariner", 6)])
def test_no_false_disagreement_in_a_heavy_sea(tmp_path: Path, vessel: str, sea_state: int) -> None:
    rig = engaged_quiet(tmp_path, vessel, sea_state)
    supervisor = rig.daemon.supervisor
    for _ in range(120):
        rig.step(1.0)
        assert supervisor.rate_valid()
    assert abs(supervisor.gyro_check.mismatch) < 0.75 * LIMIT
