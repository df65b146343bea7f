"""Engaging AUTO: at a chosen time in the simulation, and safely at power-on on a quick hull.

A filter that starts with a 10° disturbance prior reads the first wave-rate readings of a 12 m
boat in sea state 4 (≈ 6°/s of wave rate) as a big disturbance and a turn; an autopilot engaged
at that moment steered the boat up to 35° off. The prior is capped at the disturbance that gives
`initial_disturbance_yaw_accel_deg_s2` of yaw acceleration (assemble.estimator).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from minorsky.daemon import assemble
from minorsky.daemon.config import load_vessel, parse_config
from minorsky.daemon.metrics import wrap_pi_array
from minorsky.daemon.simulation import SimRun, run
from minorsky.drivers.sim import SimulatedVessel

from conftest import CONFIG_DIR

FAST_BOAT = load_vessel(CONFIG_DIR / "vessels" / "fast_boat.toml")
MARINER = load_vessel(CONFIG_DIR / "vessels" / "mariner.toml")


def test_the_disturbance_prior_is_capped_by_the_yaw_acceleration_it_would_give() -> None:
    config = parse_config({"vessel": "fast_boat"})
    fast = assemble.estimator(config, FAST_BOAT).settings.initial_disturbance_std
    ship = assemble.estimator(config, MARINER).settings.initial_disturbance_std
    assert math.degrees(fast) == pytest.approx(2.0 * FAST_BOAT.vessel.nomoto_T / FAST_BOAT.vessel.nomoto_K)
    assert math.degrees(ship) == pytest.approx(10.0)  # a slow hull keeps the configured prior
    loose = parse_config({"vessel": "fast_boat", "estimator": {"initial_disturbance_yaw_accel_deg_s2": 100.0}})
    assert math.degrees(assemble.estimator(loose, FAST_BOAT).settings.initial_disturbance_std) == pytest.approx(10.0)


def _power_on_sea(seed: int, **estimator: Any) -> dict[str, Any]:
    sim = {"seed": seed, "sea_state": 4, "course_change_deg": 0.0, "wind_rudder_deg": 0.0, "duration_s": 120.0,
           "engage_time_s": 0.0}
    data: dict[str, Any] = {"vessel": "fast_boat", "sim": sim}
    config = parse_config(data)
    waves = SimulatedVessel(assemble.sim_params(config, FAST_BOAT), seed=seed).wave_encounter_frequency
    data["estimator"] = {"wave_frequency_rad_s": waves, **estimator}
    return data


def _max_swing_deg(data: dict[str, Any]) -> float:
    result = run(SimRun(parse_config(data), FAST_BOAT))
    trace = result.trace
    engaged = ~np.isnan(trace["reference_heading"])
    return float(np.max(np.abs(np.degrees(wrap_pi_array(trace["heading_lf"][engaged]
                                                         - trace["reference_heading"][engaged])))))


def test_engaging_at_power_on_in_a_seaway_does_not_swing_a_quick_hull() -> None:
    # Seed 5 is the worst of six in the steering bench's startup cell.
    capped = _max_swing_deg(_power_on_sea(5))
    uncapped = _max_swing_deg(_power_on_sea(5, initial_disturbance_yaw_accel_deg_s2=100.0))
    # The failure the cap mends (35° with the old hard gate at p = 0.001; 15° since readings past it
    # are down-weighted rather than rejected, estimation/model.py).
    assert uncapped > 12.0
    assert capped < 10.0 and capped < 0.6 * uncapped


def test_the_simulation_engages_at_the_configured_time() -> None:
    data = {"vessel": "mariner", "sim": {"seed": 1, "sea_state": 2, "duration_s": 60.0, "engage_time_s": 20.0,
                                         "course_change_deg": 0.0}}
    result = run(SimRun(parse_config(data), MARINER))
    time, reference = result.trace["time"], result.trace["reference_heading"]
    assert np.all(np.isnan(reference[time < 20.0 - 1e-9]))
    assert np.all(np.isfinite(reference[time >= 20.0 - 1e-9]))
    # Before engagement the rudder is not moved by the autopilot.
    assert np.max(np.abs(result.trace["rudder"][time < 20.0 - 1e-9])) < 1e-9


@pytest.mark.parametrize(("sim", "named"), [
    ({"engage_time_s": 900.0, "duration_s": 900.0}, "duration_s"),
    ({"engage_time_s": 500.0, "course_change_time_s": 480.0, "course_change_deg": 30.0}, "course_change_time_s"),
])
def test_an_engagement_after_the_run_or_the_course_change_is_refused(sim: dict[str, float], named: str) -> None:
    from minorsky.daemon.config import ConfigError

    with pytest.raises(ConfigError, match=named):
        parse_config({"vessel": "mariner", "sim": sim})
    # No course change: engaging after its (unused) time is fine.
    parse_config({"vessel": "mariner", "sim": {**sim, "course_change_deg": 0.0, "duration_s": 1000.0}})


def test_a_late_engagement_is_recorded_and_replays_bit_for_bit(tmp_path) -> None:
    from minorsky.daemon.replay import compare, load_recording, replay

    data = {"vessel": "mariner", "sim": {"seed": 2, "sea_state": 3, "duration_s": 60.0, "engage_time_s": 25.0,
                                         "course_change_deg": 10.0, "course_change_time_s": 40.0}}
    out = tmp_path / "late.mcap"
    run(SimRun(parse_config(data), MARINER, record=out))
    recording = load_recording(out)
    engaged_at = [time for time, commands in recording.commands.items()
                  if any(c["request"]["command"] == "engage" for c in commands)]
    assert engaged_at == [pytest.approx(25.0)]
    states = recording.states
    assert all(s["heading_error"] is None for s in states if s["time"] < 25.0 - 1e-9)
    assert all(s["heading_error"] is not None for s in states if s["time"] >= 25.0 + 1e-9)
    assert compare(states, replay(recording).states).exact
