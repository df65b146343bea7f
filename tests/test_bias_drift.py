"""A step in the rate gyro's bias, with the compass healthy: the estimator re-learns the bias from the
compass's drifting innovations (estimation.bias_drift.HeadingDrift, HeadingEstimator._watch_drift)
instead of booking the drift as compass noise and following the gyro off course."""

from __future__ import annotations

import logging
import math
from collections import deque
from pathlib import Path

import numpy as np
import pytest

from minorsky.estimation import EstimatorSettings, HeadingEstimator
from minorsky.estimation.bias_drift import HeadingDrift
from minorsky.estimation.angles import wrap_2pi, wrap_pi
from minorsky.estimation.readings import Measures, Reading

from fake_clock_rig import Rig, engaged_quiet, write_config
from test_estimator_unit import MODEL, feed, steady_readings

BIAS = math.radians(0.03)
STEP = math.radians(0.3)


def _drift(time_constant: float = 5.0) -> HeadingDrift:
    return HeadingDrift(time_constant, sigmas=3.0, floor=math.radians(0.5))


NOISE = math.radians(0.2)


def _verdicts(innovation, seconds: float, seed: int = 3, rate_hz: float = 10.0) -> list[float]:
    """Times (s) of the verdicts over `seconds` of `innovation(t)` (rad) plus 0.2° of noise, the
    first 20 s noise alone (the RMS and the mean settle: no verdict before 15 s)."""
    rng = np.random.default_rng(seed)
    drift = _drift()
    verdicts = []
    for k in range(int(seconds * rate_hz)):
        t = k / rate_hz
        drift.observe(t, (innovation(t) if t >= 20.0 else 0.0) + NOISE * rng.standard_normal())
        if drift.drifting():
            verdicts.append(t)
    return verdicts


def test_a_ramping_innovation_is_a_drift_and_its_rate_is_measured() -> None:
    """A gyro's bias step: ψ̂ runs off the compass, the innovation ramps (here 0.2°/s)."""
    verdicts = _verdicts(lambda t: math.radians(0.2) * (t - 20.0), 40.0)
    assert verdicts and 20.0 + 5.0 < verdicts[0] < 20.0 + 12.0
    drift = _drift()
    for k in range(300):
        drift.observe(0.1 * k, math.radians(0.2) * max(0.0, 0.1 * k - 20.0))
    assert drift.drifting() and drift.since is not None
    assert math.degrees(drift.ramp_rate()) == pytest.approx(0.2, rel=0.3)
    assert drift.mean(29.9) is not None and drift.mean(35.0) is None  # not read for 5 s: no say
    drift.refuse()  # the estimator's word: not this excursion
    drift.observe(30.0, math.radians(0.2) * 10.0)
    assert not drift.drifting() and drift.since is not None
    drift.forget()
    assert not drift.drifting() and drift.mean(29.9) is None


@pytest.mark.parametrize(("name", "innovation"), [
    ("noise alone", lambda t: 0.0),
    ("a 3° wave residual of 8 s", lambda t: math.radians(3.0) * math.sin(2.0 * math.pi * t / 8.0)),
    ("a compass's 1.6° step", lambda t: math.radians(1.6)),
    ("a compass's 1.6° step the filter takes up over 20 s", lambda t: math.radians(1.6) * math.exp(-(t - 20.0) / 20.0)),
    ("a compass's 30° jump", lambda t: math.radians(30.0)),
    ("a coarse compass's 2° steps", lambda t: math.radians(2.0) * (math.floor(t / 7.0) % 2)),
])
def test_what_does_not_ramp_is_not_a_drift(name: str, innovation) -> None:
    assert not _verdicts(innovation, 120.0), name


def test_the_limit_is_the_means_own_spread_and_a_turn_keeps_it() -> None:
    """The limit is sigmas × ȳ's RMS. A compass's white noise averages out of ȳ (1°, 10 Hz: ȳ's RMS
    1°/√(2·5 s·10 Hz) = 0.1°, under the floor); a wander does not (1° with a 1 s correlation time:
    ȳ's RMS 1°·√(1/(1 + 5)) = 0.41°, fed clipped at twice itself ~0.93 of that: the limit 1.14°)."""
    rng, wander_rng = np.random.default_rng(4), np.random.default_rng(5)
    white, wander = _drift(), _drift()
    phi = math.exp(-0.1 / 1.0)
    slow = 0.0
    limits = []
    for k in range(6000):
        white.observe(0.1 * k, math.radians(1.0) * rng.standard_normal())
        slow = phi * slow + math.sqrt(1.0 - phi * phi) * math.radians(1.0) * wander_rng.standard_normal()
        wander.observe(0.1 * k, slow)
        limits.append(wander.limit)
    expected = math.radians(3.0 * 0.93 * math.sqrt(1.0 / 6.0))
    assert white.limit == pytest.approx(math.radians(0.5))
    assert np.mean(limits[1000:]) == pytest.approx(expected, rel=0.15)  # the last value is ±15% of it
    assert not white.drifting() and not wander.drifting()
    before = wander.limit
    wander.forget(spread=False)
    assert wander.limit == before
    wander.forget()
    assert wander.limit == pytest.approx(math.radians(0.5))  # the floor, until something is read


def test_a_noisy_compass_turn_is_its_slope_and_the_gyro_is_weighed_alike() -> None:
    """A magnetic compass (0.5°, 5 Hz) on a ship yawing in waves: the least-squares slope over 3 s has
    less spread than the end readings' turn, and the gyro's rate weighed as the slope weighs it
    (turn_weights) gives the same turn — the wave yaw alike in both, which a plain mean would not."""
    rng = np.random.default_rng(4)
    yaw = lambda t: 0.05 * t + math.radians(3.0) * math.sin(1.3 * t)   # noqa: E731
    yaw_rate = lambda t: 0.05 + math.radians(3.0) * 1.3 * math.cos(1.3 * t)   # noqa: E731
    end_errors, slope_errors, plain_misses = [], [], []
    estimator = HeadingEstimator(MODEL, EstimatorSettings())
    for start in np.arange(0.0, 200.0, 3.1):
        exact = _drift()
        noisy = _drift()
        for k in range(16):
            t = start + 0.2 * k
            exact.heading(t, wrap_2pi(yaw(t)))
            noisy.heading(t, wrap_2pi(yaw(t) + math.radians(0.5) * rng.standard_normal()))
        window = exact.compass_window()
        truth = (yaw(window[1]) - yaw(window[0])) / (window[1] - window[0])
        end_errors.append(noisy.compass_rate() - truth)
        slope_errors.append(noisy.compass_rate(least_squares=True) - exact.compass_rate(least_squares=True))
        estimator._x = np.zeros((6,))  # b̂ = 0: the gyro's turn is its weighed mean reading
        estimator._gyro_readings = deque((t, yaw_rate(t), ()) for t in np.arange(start, start + 3.01, 0.05))
        slope = exact.compass_rate(least_squares=True)
        assert estimator._gyro_turn(*window, None, exact.turn_weights()) == pytest.approx(slope, abs=math.radians(0.05))
        plain_misses.append(abs(estimator._gyro_turn(*window) - slope))
    assert np.std(slope_errors) < 0.75 * np.std(end_errors)
    assert max(plain_misses) > math.radians(0.3)


def test_a_gap_starts_the_watch_over() -> None:
    drift = _drift()
    for k in range(300):
        drift.observe(0.1 * k, math.radians(0.2) * max(0.0, 0.1 * k - 20.0))
    assert drift.drifting()
    drift.observe(36.0, math.radians(3.0))  # 6 s without a reading
    assert not drift.drifting() and drift.since is None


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


@pytest.mark.parametrize("gyro_says", ["nothing", "the other way", "a tenth of it"])
def test_a_ramp_the_gyros_turn_does_not_explain_is_not_relearned(monkeypatch: pytest.MonkeyPatch,
                                                                 gyro_says: str) -> None:
    """ψ̂ runs off a compass at no more than the gyro's excess turn while the gyro is trusted; a ramp
    the gyro's turn over the same 3 s does not explain (none, of the wrong sign, a tenth of it: the ramp
    is then more than twice the gyro's excess) is the estimate running off for another reason, and
    moves no bias — refused once, not asked again while the excursion lasts (asked on every reading,
    the tenth passed in the end). (Bench: the 12 m boat 1 s late in a
    wind step, ȳ 11° ramping at 0.75°/s against a gyro excess of 0.22°/s, re-learned once: LQG's J +6 %.)"""
    real = HeadingEstimator._gyro_turn
    share = {"nothing": None, "the other way": -1.0, "a tenth of it": 0.1}[gyro_says]

    def gyro_turn(self: HeadingEstimator, start: float, end: float, *how: object) -> float | None:
        turn = real(self, start, end, *how)  # the ship holds its course: the gyro's turn is its bias's excess
        return None if turn is None or share is None else share * turn

    monkeypatch.setattr(HeadingEstimator, "_gyro_turn", gyro_turn)
    est, worst = _bias_step(EstimatorSettings(), STEP)
    assert not est.bias_relearned and worst > 10.0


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


def _turn_read_by_a_lagging_card(settings: EstimatorSettings, lag: float = 3.0, step: float = 0.0,
                                 duration: float = 180.0) -> HeadingEstimator:
    """Straight for 60 s, then a rudder step into a turn of 1°/s (T = 20 s) until 150 s; the compass a
    card `lag` s behind (first order; 0: none): its innovation ramps up with the turn, and comes back
    after it. The gyro's bias steps by `step` 90 s in, mid-turn."""
    est = HeadingEstimator(MODEL, settings)
    rng = np.random.default_rng(6)
    heading = card = 1.0
    rate = 0.0
    final_rate = math.radians(1.0)
    for k in range(int(round(duration / 0.05))):
        t = k * 0.05
        rudder = final_rate / MODEL.K if 60.0 <= t < 150.0 else 0.0
        rate += 0.05 * (MODEL.K * rudder - rate) / MODEL.T
        heading += 0.05 * rate
        card = heading if lag == 0.0 else card + 0.05 * (heading - card) / lag
        if k % 2 == 0:
            est.update(Reading("rudder", Measures.RUDDER_ANGLE, rudder, t))
            est.update(Reading("gyrocompass", Measures.HEADING, wrap_2pi(card + NOISE * rng.standard_normal()), t))
        bias = BIAS + (step if t >= 90.0 else 0.0)
        est.update(Reading("rate_gyro", Measures.RATE, rate + bias + math.radians(0.03) * rng.standard_normal(), t))
    return est


def test_a_turn_read_by_a_lagging_card_is_not_a_drift() -> None:
    est = _turn_read_by_a_lagging_card(EstimatorSettings())
    assert not est.bias_relearned
    assert abs(math.degrees(est.estimate().gyro_bias) - 0.03) < 0.05


def test_a_compass_without_a_card_is_watched_in_a_turn_too() -> None:
    """A gyrocompass turns with the ship: its innovation ramps in a turn only for the gyro, so a step
    mid-turn is found in the turn (before: once the ship held its course again, 17° off on the Mariner
    in a 60° change). A turn alone is no drift for it either; a card is still watched only on a course."""
    in_turns = EstimatorSettings(drift_in_turns=frozenset({"gyrocompass"}))
    assert not _turn_read_by_a_lagging_card(in_turns, lag=0.0).bias_relearned
    found = _turn_read_by_a_lagging_card(in_turns, lag=0.0, step=STEP, duration=120.0)
    assert found.bias_relearned == {"gyrocompass": 1} and 90.0 < found.drift_found.time < 110.0
    assert math.degrees(found.estimate().gyro_bias) == pytest.approx(0.33, abs=0.05)
    on_a_course_only = _turn_read_by_a_lagging_card(EstimatorSettings(), lag=0.0, step=STEP, duration=120.0)
    assert not on_a_course_only.bias_relearned  # still turning at 120 s: not watched


def test_settings_reject_a_nonsense_drift_check() -> None:
    with pytest.raises(ValueError, match="drift_floor"):
        EstimatorSettings(drift_floor=-1.0)
    with pytest.raises(ValueError, match="drift_time"):
        EstimatorSettings(drift_time=0.0)
    with pytest.raises(ValueError, match="magnetic's lag"):
        EstimatorSettings(drift_card_lags=(("magnetic", 0.0),))


@pytest.mark.parametrize(("vessel", "step_deg_s", "drift_deg"), [
    ("tanker", 0.3, 0.5), ("mariner", -1.0, 0.5), ("frigate", 1.0, 0.5), ("tanker", 0.3, 0.0), ("mariner", -1.0, 0.0)])
def test_the_daemon_holds_its_course_through_a_gyro_bias_step(tmp_path: Path, caplog: pytest.LogCaptureFixture,
                                                              vessel: str, step_deg_s: float, drift_deg: float) -> None:
    """Fake-clock daemon, SS4: the gyro's bias steps, the gyrocompass stays healthy. The drift found,
    the daemon takes the estimate back to before it with the bias moved (daemon/runtime.py)."""
    rig = engaged_quiet(tmp_path, vessel, 4, estimator=f"bias_drift_deg = {drift_deg}\n")
    start = rig.true_heading_deg()
    step = math.radians(step_deg_s)
    rig.filters.append(lambda source, value: value + step if source == "rate_gyro" else value)
    worst = 0.0
    with caplog.at_level(logging.WARNING, logger="minorsky.daemon.estimator_history"):
        for _ in range(200):
            rig.step(1.0)
            worst = max(worst, abs(rig.true_heading_deg() - start))
    estimator = rig.daemon.assembly.loop.estimator
    taken_back = [r for r in caplog.records if "the gyro's bias moved" in r.getMessage()]
    if drift_deg > 0.0:
        assert estimator.bias_relearned == {"gyrocompass": 1} and len(taken_back) == 1
        # Measured 1.1° (tanker), 3.6° (Mariner), 2.5° (frigate: 31° while the watch took the compass's
        # own 3 s turn, waves and all, for the ship's — agreeing by chance with the biased r̂, a turn).
        assert worst < 4.0
        assert math.degrees(estimator.estimate().gyro_bias) == pytest.approx(0.03 + step_deg_s, abs=0.05)
        assert rig.status("gyrocompass").healthy and rig.status("rate_gyro").healthy
    else:  # the contrast: the old estimator let the ship run off (and circle, given time)
        assert not estimator.bias_relearned and not taken_back and worst > 30.0


@pytest.mark.parametrize(("vessel", "step_deg_s"), [("frigate", 0.3), ("mariner", -1.0)])
def test_a_gyro_bias_step_is_found_through_a_known_heading_latency(tmp_path: Path, vessel: str,
                                                                    step_deg_s: float) -> None:
    """Fake-clock daemon, SS4, the gyrocompass 1 s late and configured so (`[lags] heading_s`): its
    retrodicted innovation is wide (frigate: RMS 0.7°) but white, so ȳ's own spread, not the
    innovation's, sets the limit. Measured 2.1° (frigate) and 0.3° (Mariner) off at worst; with the
    limit at 3 × the innovation's RMS the frigate's step went unfound (10.2° and running off) and the
    Mariner's was found 26 s late (11.5°)."""
    rig = engaged_quiet(tmp_path, vessel, 4, extra="[lags]\nheading_s = 1.0\n")
    start = rig.true_heading_deg()
    step = math.radians(step_deg_s)
    rig.filters.append(lambda source, value: value + step if source == "rate_gyro" else value)
    worst = 0.0
    for _ in range(200):
        rig.step(1.0)
        worst = max(worst, abs(rig.true_heading_deg() - start))
    estimator = rig.daemon.assembly.loop.estimator
    assert estimator.bias_relearned == {"gyrocompass": 1}
    assert estimator.drift_found is not None and estimator.drift_found.time < 80.0 + 20.0
    assert worst < 4.0
    assert math.degrees(estimator.estimate().gyro_bias) == pytest.approx(0.03 + step_deg_s, abs=0.05)


def test_the_daemon_finds_a_gyro_bias_step_in_a_course_change(tmp_path: Path) -> None:
    """Fake-clock daemon, Mariner SS4: the bias steps by 1°/s 15 s into a 60° change. Found in the turn
    (`bias_drift_in_turns`: the gyrocompass is watched there too): measured 3.1° off the turning
    reference at worst; by default, found only once the ship holds its course again, 40°."""
    rig = engaged_quiet(tmp_path, "mariner", 4, estimator="bias_drift_in_turns = true\n")
    rig.command(command="adjust", degrees=60.0)
    rig.step(15.0)
    step = math.radians(1.0)
    rig.filters.append(lambda source, value: value + step if source == "rate_gyro" else value)
    worst = 0.0
    for _ in range(200):
        rig.step(1.0)
        reference = rig.daemon.last_result.reference
        worst = max(worst, abs(math.degrees(wrap_pi(reference.heading - rig.vessel.truth().heading_lf))))
    estimator = rig.daemon.assembly.loop.estimator
    assert estimator.bias_relearned == {"gyrocompass": 1}
    assert estimator.drift_found is not None and estimator.drift_found.time < 20.0 + 60.0 + 15.0 + 15.0
    assert worst < 6.0
    assert math.degrees(estimator.estimate().gyro_bias) == pytest.approx(1.03, abs=0.05)


def test_an_unconfigured_compass_delay_in_turns_relearns_nothing_by_default(tmp_path: Path) -> None:
    """Why `bias_drift_in_turns` is off: a gyrocompass 2 s late and nobody told (a smoothed satellite
    compass, a slow multiplexer), the frigate in calm water turning at 2°/s. Watched in turns, its
    lag's ramps were taken for bias steps back and forth (4 re-learns here; the review's 9, ±0.35°/s, a
    ±6–7° yaw); on the steady-course rule none (measured 4.4° off the turning reference at worst)."""
    path = write_config(tmp_path, vessel="frigate", sea_state=1)
    text = path.read_text().replace("rate_hz = 20.0\n", "rate_hz = 20.0\nturn_rate_deg_s = 2.0\n")
    text = text.replace("wave_frequency_rad_s = 0.95\n", "")
    path.write_text(text.replace("seed = 1\n", "seed = 1\nwind_rudder_deg = 0.0\ncourse_change_deg = 0.0\n"))
    rig = Rig(path)
    delayed: deque[tuple[float, float]] = deque()

    def two_seconds_late(source: str, value: float | None) -> float | None:
        if source != "gyrocompass" or value is None:
            return value
        delayed.append((rig.time, value))
        late = None
        while delayed and delayed[0][0] <= rig.time - 2.0 + 1e-9:
            late = delayed.popleft()[1]
        return late

    rig.filters.append(two_seconds_late)
    rig.step(20.0)
    assert rig.command(command="engage")["mode"] == "auto"
    rig.step(60.0)
    worst = 0.0
    for change in (90.0, -120.0, 40.0):
        rig.command(command="adjust", degrees=change)
        for _ in range(150):
            rig.step(1.0)
            reference = rig.daemon.last_result.reference
            worst = max(worst, abs(math.degrees(wrap_pi(reference.heading - rig.vessel.truth().heading_lf))))
    assert not rig.daemon.assembly.loop.estimator.bias_relearned
    assert worst < 8.0


@pytest.mark.parametrize(("compensation", "card_s", "card_lags"), [
    ("off", 2.0, (("magnetic", 2.0),)), ("on", 2.0, ()), ("off", 0.0, ())])
def test_a_magnetic_compass_is_watched_through_its_card(compensation: str, card_s: float,
                                                      card_lags: tuple[tuple[str, float], ...]) -> None:
    """Uncompensated, its turn is compared with the gyro's through the card's lag; compensated (the
    mapper took the lag out) or without a lag, with the gyro's own."""
    from minorsky.daemon import assemble
    from minorsky.daemon.config import load_vessel, parse_config

    from conftest import CONFIG_DIR

    config = parse_config({"vessel": "mariner", "daemon": {"heading_sources": ["magnetic"]},
                           "lags": {"magnetic_card_s": card_s, "magnetic_card_compensation": compensation},
                           "sim": {"magnetic": {"enabled": True}}})
    estimator = assemble.estimator(config, load_vessel(CONFIG_DIR / "vessels" / "mariner.toml"))
    assert estimator.settings.drift_sources == frozenset({"gyrocompass", "magnetic"})
    assert estimator.settings.drift_card_lags == card_lags
    gyrocompass_only = parse_config({"vessel": "mariner", "lags": {"magnetic_card_s": card_s}})
    lags = assemble.estimator(gyrocompass_only, load_vessel(CONFIG_DIR / "vessels" / "mariner.toml")).settings
    assert lags.drift_card_lags == ()   # no card read: the gyro is not lagged on every reading for nothing
    assert estimator.settings.drift_in_turns == frozenset()  # by default every compass waits for a steady course
    asked = parse_config({"vessel": "mariner", "estimator": {"bias_drift_in_turns": True}})
    in_turns = assemble.estimator(asked, load_vessel(CONFIG_DIR / "vessels" / "mariner.toml")).settings.drift_in_turns
    assert in_turns == frozenset({"gyrocompass"})  # a card still waits for one


def _by_a_lone_card(tmp_path: Path, vessel: str, sea_state: int, card_s: float, seed: int = 1) -> Rig:
    """`vessel` steering by a magnetic compass alone, read through an uncompensated card of `card_s`
    (the default: no compensation), no wind step or course change, engaged 20 s in, 80 s on."""
    extra = ("wind_rudder_deg = 0.0\ncourse_change_deg = 0.0\n"
             f"[sim.magnetic]\nenabled = true\nlag_s = {card_s}\n[sim.gyrocompass]\nenabled = false\n"
             f'[daemon]\nheading_sources = ["magnetic"]\n[lags]\nmagnetic_card_s = {card_s}\n')
    path = write_config(tmp_path, vessel=vessel, sea_state=sea_state, extra=extra)
    text = path.read_text().replace("seed = 1\n", f"seed = {seed}\n")
    if vessel != "mariner":
        text = text.replace("wave_frequency_rad_s = 0.95\n", "")
    path.write_text(text, encoding="utf-8")
    rig = Rig(path)
    assert rig.daemon.assembly.loop.mapper.card is None   # not compensated
    rig.step(20.0)
    assert rig.command(command="engage")["mode"] == "auto"
    rig.step(80.0)
    return rig


def _worst_off_course(rig: Rig, seconds: float) -> float:
    loop, worst = rig.daemon.assembly.loop, 0.0
    for _ in range(int(seconds)):
        rig.step(1.0)
        worst = max(worst, abs(math.degrees(wrap_pi(rig.vessel.truth().heading_lf - loop.reference_target()))))
    return worst


def test_a_gyro_bias_step_is_found_through_an_uncompensated_card(tmp_path: Path) -> None:
    """The Mariner by its 2 s card alone, SS4, +1°/s: unwatched, the estimate followed the gyro and the
    helm went hard over both ways, 99° off in 2 min (62° in the first); now found, 4.3°."""
    rig = _by_a_lone_card(tmp_path, "mariner", 4, 2.0)
    rig.filters.append(lambda source, value: value + math.radians(1.0) if source == "rate_gyro" else value)
    worst = _worst_off_course(rig, 120.0)
    assert rig.daemon.assembly.loop.estimator.bias_relearned.get("magnetic", 0) >= 1
    assert worst < 10.0


def test_a_weave_read_through_a_slow_card_is_not_a_drift(tmp_path: Path) -> None:
    """The 12 m boat by a 5 s card alone in SS2 weaves (the card's lag in the loop: 14° off at worst
    unwatched); against the gyro's own turn the card's lag read as a bias step, 18 times in 300 s (52°
    off). Against the gyro's turn through the same lag, at most once — where b̂ had wandered, and back
    towards the gyro's true bias."""
    rig = _by_a_lone_card(tmp_path, "fast_boat", 2, 5.0)
    worst = _worst_off_course(rig, 300.0)
    estimator = rig.daemon.assembly.loop.estimator
    assert sum(estimator.bias_relearned.values()) <= 1
    assert worst < 20.0
    true_bias = rig.vessel.truth().rate_gyro_bias
    assert abs(math.degrees(estimator.estimate().gyro_bias - true_bias)) < 0.1


def test_a_deviation_step_read_through_the_card_is_not_a_drift(tmp_path: Path) -> None:
    """The Mariner by its 2 s card in SS2, the compass's deviation stepping by 4° (the card follows it
    with its lag): for the card's τ or two the card turns as the gyro's excess would after a bias
    step. A verdict is given again 2 τ later, when a step's share has decayed to e⁻² (review: the
    first version re-learned 3 times, 13.9° off; unwatched 5.0°)."""
    rig = _by_a_lone_card(tmp_path, "mariner", 2, 2.0)
    onset = rig.time
    step = math.radians(4.0)
    rig.filters.append(lambda source, value: wrap_2pi(value + step * (1.0 - math.exp(-(rig.time - onset) / 2.0)))
                       if source == "magnetic" else value)
    worst = _worst_off_course(rig, 200.0)
    assert not rig.daemon.assembly.loop.estimator.bias_relearned
    assert worst < 7.0


def test_the_gyro_is_lagged_as_the_card_and_waits_for_the_lag_to_settle() -> None:
    """The gyro's rate through the card's first-order lag: a step reaches 1 − e⁻¹ of itself one τ on;
    its turn through the lag is not given until the lag has run 2 τ."""
    tau = 2.0
    est = HeadingEstimator(MODEL, EstimatorSettings(drift_card_lags=(("magnetic", tau),)))
    est.update(Reading("magnetic", Measures.HEADING, 1.0, 0.0))
    for k in range(1, 401):   # 20 s at 20 Hz, 0.1 rad/s from 10 s on
        t = 0.05 * k
        est.update(Reading("rate_gyro", Measures.RATE, 0.1 if t > 10.0 else 0.0, t))
        if k == 200 + round(tau / 0.05):
            assert est._gyro_readings[-1][2][0] == pytest.approx(0.1 * (1.0 - math.exp(-1.0)), rel=0.02)
    bias = est.estimate().gyro_bias
    lagged_mean = 0.1 * (1.0 - tau / 3.0 * (math.exp(-6.0 / tau) - math.exp(-9.0 / tau)))   # over 16–19 s
    assert est._gyro_turn(16.0, 19.0, 0) + bias == pytest.approx(lagged_mean, abs=2e-4)   # less b̂, as the raw
    assert est._gyro_turn(16.0, 19.0) + bias == pytest.approx(0.1, abs=1e-9)
    est.restore(est.checkpoint())   # a rewind: the lag starts again from the first reading given
    for k in range(1, 21):
        est.update(Reading("rate_gyro", Measures.RATE, 0.1, 20.0 + 0.05 * k))
    assert est._gyro_turn(20.05, 21.0, 0) is None and est._gyro_turn(20.05, 21.0) is not None
