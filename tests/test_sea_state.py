"""The sea-state gain schedule (daemon/sea_state.py): longer rate horizons in a heavier sea, a
shorter one in calm water where the hull's sensors allow it.

Checked: the level choice and its hysteresis (the calm level's too), the levels assembled for each
hull (designed like the base gains, slower with the factor, each stable with the lags, the filter
and its fade-in; a calm level for the frigate and the Mariner, none for the tanker), where there
is no schedule or no calm level, the controller switching on the estimate's σ_w, the gains
command taking it over, on the simulated frigate in sea state 6 that it settles on a longer
horizon and moves the rudder less than the designed gains do, and in sea state 2 that it flies
the calm level and steers with a lower J.
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from conftest import CONFIG_DIR
from test_daemon import RecordingNotifier

from minorsky.daemon import assemble
from minorsky.daemon.config import ConfigError, load_vessel, parse_config
from minorsky.daemon.controller import ControlInput, Gains, SecondClassController
from minorsky.daemon.gains import rate_lag_compensated
from minorsky.daemon.helm import CommandError
from minorsky.daemon.runtime import Daemon
from minorsky.daemon.sea_state import CALM_HYSTERESIS, HYSTERESIS, SeaStateSchedule
from minorsky.daemon.simulation import SimRun, run
from minorsky.daemon.stability import UnstableGainsError, second_class_margins
from minorsky.estimation.readings import Measures, Reading

REFERENCE = math.radians(2.0)
SCHEDULE = SeaStateSchedule(REFERENCE, (1.0, 1.25, 1.5), (Gains(0.3, 3.0, 30.0), Gains(0.2, 2.5, 25.0),
                                                          Gains(0.1, 2.0, 20.0)))
FLOOR = math.radians(1.0)
CALM = SeaStateSchedule(REFERENCE, (0.5, 1.0, 1.25, 1.5), (Gains(0.6, 4.0, 40.0), *SCHEDULE.gains), calm_below=FLOOR)
# Frigate and Mariner get a calm level (the noise model's verdict, tests/test_noise_model.py), the tanker none.
CALM_HULLS = {"mariner": True, "tanker": False, "frigate": True}


def _sigma_for(factor: float) -> float:
    return REFERENCE * factor * factor


def test_the_level_follows_the_square_root_of_the_wave_yaw_with_hysteresis() -> None:
    assert SCHEDULE.wanted_factor(0.0) == 1.0 and SCHEDULE.wanted_factor(REFERENCE / 4) == 1.0   # calm: the design
    assert SCHEDULE.wanted_factor(_sigma_for(1.4)) == pytest.approx(1.4)
    up = 1.125 + HYSTERESIS
    assert SCHEDULE.level_for(_sigma_for(up - 0.01), 0) == 0
    assert SCHEDULE.level_for(_sigma_for(up + 0.01), 0) == 1
    # Back down only past the midpoint minus the band: σ_w wandering about 1.125 keeps level 1.
    assert SCHEDULE.level_for(_sigma_for(1.125), 1) == 1
    assert SCHEDULE.level_for(_sigma_for(1.125 - HYSTERESIS - 0.01), 1) == 0
    assert SCHEDULE.level_for(_sigma_for(3.0), 0) == 2          # a big sea at once: the top level
    assert SCHEDULE.level_for(0.0, 2) == 0


def test_the_calm_level_flies_at_the_floor_and_is_left_only_when_the_sea_has_clearly_risen() -> None:
    assert CALM.design_level == 1 and SCHEDULE.design_level == 0
    assert CALM.level_for(FLOOR, 1) == 0                              # at the floor: calm
    assert CALM.level_for(1.1 * FLOOR, 1) == 1                        # above it, from the design: stays
    assert CALM.level_for(1.1 * FLOOR, 0) == 0                        # within the band, from calm: stays
    assert CALM.level_for(1.01 * CALM_HYSTERESIS * FLOOR, 0) == 1     # past it: the design
    assert CALM.level_for(_sigma_for(3.0), 0) == 3                   # a big sea at once: the top level
    assert CALM.level_for(FLOOR, 3) == 0                              # and back to calm water
    assert CALM.level_for(_sigma_for(1.0), 2) == 1                    # the regular levels never go below the design
    assert SCHEDULE.level_for(0.0, 0) == 0                            # no calm level: the design stays


def test_a_schedule_must_start_at_the_design_and_ascend() -> None:
    gains = SCHEDULE.gains
    with pytest.raises(ValueError, match="ascend from 1.0"):
        SeaStateSchedule(REFERENCE, (1.25, 1.5, 2.0), gains)
    with pytest.raises(ValueError, match="ascend from 1.0"):
        SeaStateSchedule(REFERENCE, (1.0, 1.5, 1.25), gains)
    with pytest.raises(ValueError, match="gain sets"):
        SeaStateSchedule(REFERENCE, (1.0, 1.25), gains)
    with pytest.raises(ValueError, match="reference"):
        SeaStateSchedule(0.0, (1.0, 1.25, 1.5), gains)
    with pytest.raises(ValueError, match="ascend from 1.0"):       # calm_below needs one factor below 1
        SeaStateSchedule(REFERENCE, (1.0, 1.25, 1.5), gains, calm_below=FLOOR)
    with pytest.raises(ValueError, match="ascend from 1.0"):       # and only one
        SeaStateSchedule(REFERENCE, (0.5, 0.75, 1.0), gains, calm_below=FLOOR)
    with pytest.raises(ValueError, match="calm_below"):
        SeaStateSchedule(REFERENCE, CALM.factors, CALM.gains, calm_below=-1.0)
    with pytest.raises(ValueError, match="starts from the controller's gains"):
        SecondClassController(CALM.gains[0], max_angle=0.6, max_rate=0.05, schedule=CALM)
    with pytest.raises(ValueError, match="starts from the controller's gains"):
        SecondClassController(Gains(1.0, 1.0, 1.0), max_angle=0.6, max_rate=0.05, schedule=SCHEDULE)


@pytest.mark.parametrize("vessel", ["mariner", "tanker", "frigate"])
def test_each_hull_gets_slower_checked_levels(vessel: str) -> None:
    profile = load_vessel(CONFIG_DIR / "vessels" / f"{vessel}.toml")
    config = parse_config({"vessel": vessel, "lags": {"heading_s": 1.0, "rate_s": 0.5},
                           "estimator": {"wave_frequency_rad_s": 0.8}})
    law = assemble.controller(config, profile, "second")
    schedule = law.schedule
    calm = (0.5,) if CALM_HULLS[vessel] else ()
    assert schedule is not None and schedule.factors == (*calm, 1.0, 1.25, 1.5, 1.75, 2.0)
    assert (schedule.calm_below is not None) is CALM_HULLS[vessel]
    assert schedule.gains[schedule.design_level] == law.gains and law.horizon_factor == 1.0
    for factor, gains in zip(schedule.factors, schedule.gains):   # each the design for its horizon, T2-compensated
        assert gains == rate_lag_compensated(assemble.lqr_design(config, profile, factor).gains, 0.5)
    A, B = assemble.minorsky_form(profile)
    for slower, quicker in zip(schedule.gains[1:], schedule.gains[:-1]):
        assert slower.m < quicker.m                    # a longer horizon: a softer law
    for gains in schedule.gains:
        for tau in (0.0, law.rate_filter):
            assert second_class_margins(A, B, gains, assemble.lags(config), tau).stable


def test_no_schedule_without_a_filtered_design() -> None:
    boat = load_vessel(CONFIG_DIR / "vessels" / "fast_boat.toml")
    ship = load_vessel(CONFIG_DIR / "vessels" / "mariner.toml")
    quick = parse_config({"vessel": "fast_boat", "estimator": {"wave_frequency_rad_s": 1.72}})
    assert assemble.controller(quick, boat, "second").schedule is None          # no filter: no scaled horizon
    for control in ({"sea_state_schedule": False}, {"design": "poles"},
                    {"gains": {"m": 0.05, "n": 2.0, "p": 50.0}}):
        config = parse_config({"vessel": "mariner", "control": control})
        assert assemble.controller(config, ship, "second").schedule is None, control
    capped = parse_config({"vessel": "mariner", "control": {"sea_state_max_factor": 1.5}})
    assert assemble.controller(capped, ship, "second").schedule.factors == (0.5, 1.0, 1.25, 1.5)
    with pytest.raises(ConfigError, match="sea_state_max_factor"):
        parse_config({"vessel": "mariner", "control": {"sea_state_max_factor": 0.5}})
    with pytest.raises(ConfigError, match="sea_state_calm_factor"):
        parse_config({"vessel": "mariner", "control": {"sea_state_calm_factor": 1.5}})
    # No calm level when asked for none, or when σ_w is not learned (at its floor it says nothing of the sea).
    for data in ({"control": {"sea_state_calm_factor": 1.0}}, {"estimator": {"wave_yaw_tracking": False}},
                 {"estimator": {"wave_tracking": True}}):
        schedule = assemble.controller(parse_config({"vessel": "mariner", **data}), ship, "second").schedule
        assert schedule.calm_below is None and schedule.factors[0] == 1.0, data


def test_the_controller_switches_gains_on_the_estimates_wave_yaw() -> None:
    law = SecondClassController(SCHEDULE.gains[0], max_angle=0.6, max_rate=0.05, rate_filter=2.0, schedule=SCHEDULE)
    law.reset(0.0)

    def step(sigma: float | None) -> None:
        law.step(ControlInput(0.01, 0.0, 0.0, rudder_angle=0.0, wave_yaw_std=sigma), 0.05)

    step(None)                                   # no wave filter: nothing to follow
    assert law.gains == SCHEDULE.gains[0] and law.horizon_factor == 1.0
    step(_sigma_for(1.6))
    assert law.gains == SCHEDULE.gains[2] and law.horizon_factor == 1.5
    step(_sigma_for(1.3))                        # below level 2's midpoint (1.375) by more than the band
    assert law.horizon_factor == 1.25
    step(_sigma_for(1.0))
    assert law.gains == SCHEDULE.gains[0]
    calm = SecondClassController(CALM.gains[1], max_angle=0.6, max_rate=0.05, rate_filter=2.0, schedule=CALM)
    assert calm.horizon_factor == 1.0 and calm.sea_level == 1           # starts at the design, not in calm water
    calm.step(ControlInput(0.01, 0.0, 0.0, rudder_angle=0.0, wave_yaw_std=FLOOR), 0.05)
    assert calm.gains == CALM.gains[0] and calm.horizon_factor == 0.5


def test_the_estimate_carries_the_wave_models_sigma() -> None:
    profile = load_vessel(CONFIG_DIR / "vessels" / "mariner.toml")
    config = parse_config({"vessel": "mariner", "sim": {"duration_s": 5.0}})
    estimator = assemble.estimator(config, profile)
    estimator.update(Reading("gyrocompass", Measures.HEADING, 1.0, 0.0))
    estimate = estimator.estimate()
    assert estimate is not None and estimate.wave_yaw_std == pytest.approx(estimator.wave_model[1])
    assert estimate.wave_yaw_std == pytest.approx(math.radians(config.estimator.wave_yaw_start_deg))


def _frigate_ss6(schedule: bool, sea_state: int = 6, wave_frequency: float = 0.79, seed: int = 2,
                 calm_factor: float = 0.5) -> dict:
    profile = load_vessel(CONFIG_DIR / "vessels" / "frigate.toml")
    data = {"vessel": "frigate", "estimator": {"wave_frequency_rad_s": wave_frequency},
            "control": {"sea_state_schedule": schedule, "sea_state_calm_factor": calm_factor},
            "sim": {"seed": seed, "sea_state": sea_state, "duration_s": 400.0, "engage_time_s": 30.0,
                    "wind_rudder_deg": 0.0, "course_change_deg": 0.0}}
    law = {}

    def factory(config, profile):  # the assembled product law, kept to read its level afterwards
        law["controller"] = assemble.controller(config, profile, "second")
        return law["controller"]

    summary = run(SimRun(parse_config(data), profile, controller_factory=factory)).summary
    return {"travel": summary["rudder_travel_deg_per_min"], "J": summary["koyama_cost"],
            "factor": law["controller"].horizon_factor}


def test_in_a_heavy_sea_the_frigate_holds_its_rudder_longer() -> None:
    scheduled, designed = _frigate_ss6(True), _frigate_ss6(False)
    assert designed["factor"] == 1.0 and scheduled["factor"] >= 1.5
    assert scheduled["travel"] < 0.85 * designed["travel"], (scheduled, designed)
    assert scheduled["J"] < 1.1 * designed["J"], (scheduled, designed)


def test_in_calm_water_the_frigate_steers_tighter_on_the_calm_level() -> None:
    """Sea state 2 (wave yaw 0.14° RMS, the learned σ_w on its 1° floor): the calm level (× 0.5)
    flies, and J falls by more than 5 % against the designed horizon (bench, 3 seeds: 0.0551 →
    0.0492 deg²) at a travel still below pypilot basic's (5.05 °/min in the bench)."""
    costs = {}
    for factor in (0.5, 1.0):
        runs = [_frigate_ss6(True, sea_state=2, wave_frequency=1.24, seed=seed, calm_factor=factor) for seed in (1, 2)]
        costs[factor] = (sum(r["J"] for r in runs) / 2, max(r["travel"] for r in runs), {r["factor"] for r in runs})
    assert costs[0.5][2] == {0.5} and costs[1.0][2] == {1.0}, costs
    assert costs[0.5][0] < 0.95 * costs[1.0][0], costs
    assert costs[0.5][1] < 5.0, costs


def test_gains_by_command_take_over_from_the_schedule(tmp_path: Path) -> None:
    path = tmp_path / "minorsky.toml"
    path.write_text(f"""vessel = "{CONFIG_DIR / 'vessels' / 'mariner.toml'}"
[daemon]
control_socket = "{tmp_path / 'ctl.sock'}"
state_dir = "{tmp_path / 'state'}"
""", encoding="utf-8")
    daemon = Daemon(path, notifier=RecordingNotifier())
    controller = daemon.assembly.loop.controller
    status = daemon.command({"command": "status"})["gains"]
    assert status["sea_state_schedule"] is True and status["horizon_factor"] == 1.0
    with pytest.raises(CommandError, match="refused"):
        daemon.command({"command": "gains", "m": -1.0})
    assert controller.schedule is not None                         # a refused set leaves it running
    daemon.command({"command": "gains", "m": 0.9 * controller.gains.m})
    assert controller.schedule is None
    assert daemon.command({"command": "status"})["gains"]["sea_state_schedule"] is False


def test_a_recording_made_before_the_schedule_replays_without_it() -> None:
    from minorsky.daemon.replay import recorded_config

    recorded = parse_config({"vessel": "mariner"}).model_dump(mode="json")
    del recorded["control"]["sea_state_schedule"]
    assert parse_config(recorded_config(recorded)).control.sea_state_schedule is False
    # One made with the schedule but before its calm level replays without the calm level.
    recorded = parse_config({"vessel": "mariner"}).model_dump(mode="json")
    del recorded["control"]["sea_state_calm_factor"]
    replayed = parse_config(recorded_config(recorded)).control
    assert replayed.sea_state_schedule is True and replayed.sea_state_calm_factor == 1.0


def test_a_level_that_fails_a_stability_condition_is_left_out_with_the_ones_above(monkeypatch, caplog) -> None:
    """Softer levels are, if anything, more stable than the design, so the failure is made: the
    check refuses the third level, and the schedule keeps the two below it, with a warning."""
    from minorsky.daemon.stability import UnstableGainsError, check_gains_or_raise

    profile = load_vessel(CONFIG_DIR / "vessels" / "mariner.toml")
    config = parse_config({"vessel": "mariner"})
    refused = assemble.lqr_design(config, profile, 1.5).gains

    def strict(A, B, gains, *args, **kwargs):
        margins = check_gains_or_raise(A, B, gains, *args, **kwargs)
        if gains == refused:
            raise UnstableGainsError(margins, gains)
        return margins

    monkeypatch.setattr(assemble, "check_gains_or_raise", strict)
    with caplog.at_level("WARNING", logger="minorsky.daemon.assemble"):
        law = assemble.controller(config, profile, "second")
    assert law.schedule.factors == (0.5, 1.0, 1.25)
    assert "no rate horizon × 1.50 or longer" in caplog.text


def test_no_calm_level_where_the_floor_is_no_calm_sea_or_its_design_fails(tmp_path: Path, caplog) -> None:
    frigate = load_vessel(CONFIG_DIR / "vessels" / "frigate.toml")
    # A floor of 3° is above the 2° reference: at it the schedule wants × 1.25, and a calm level
    # would override that with the busiest horizon.
    high_floor = parse_config({"vessel": "frigate", "estimator": {"wave_yaw_deg": 3.0}})
    schedule = assemble.controller(high_floor, frigate, "second").schedule
    assert schedule.calm_below is None and schedule.factors[0] == 1.0
    # A hull whose half-horizon design is unstable keeps the rest of its schedule and its start-up.
    odd = tmp_path / "odd.toml"
    odd.write_text('[vessel]\nname = "Odd"\nlength_m = 100.0\nspeed_mps = 8.0\nnomoto_K = 0.01\nnomoto_T = 1.0\n'
                   'norrbin_n1 = -0.3\n[rudder]\nmax_deg = 35.0\nrate_deg_s = 3.0\nsteering = "rate"\n', encoding="utf-8")
    config = parse_config({"vessel": str(odd)})
    with pytest.raises(UnstableGainsError, match="unstable"):
        assemble.lqr_design(config, load_vessel(odd), 0.5)          # the calm design itself fails
    with caplog.at_level("WARNING", logger="minorsky.daemon.assemble"):
        law = assemble.controller(config, load_vessel(odd), "second")
    assert law.schedule is not None and law.schedule.calm_below is None and law.schedule.factors[0] == 1.0
    assert "no calm-water level" in caplog.text
