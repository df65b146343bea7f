"""Baselines of the steering benchmark: sign convention and course holding in calm water."""

from __future__ import annotations

import math

import pytest

from minorsky.daemon import simulation
from minorsky.daemon.comparison import CONTROLLERS, RateLag, controller_factory
from minorsky.daemon.config import load_vessel, parse_config
from minorsky.daemon.controller import ControlInput
from conftest import CONFIG_DIR

HEAD_TO_STARBOARD = ControlInput(heading_error=math.radians(2.0), heading_error_rate=0.0,
                                 heading_error_accel=0.0, rudder_angle=0.0)


@pytest.mark.parametrize("vessel", ["mariner", "fast_boat"])
@pytest.mark.parametrize("name", list(CONTROLLERS))
def test_head_to_starboard_gets_port_rudder(name: str, vessel: str) -> None:
    profile = load_vessel(CONFIG_DIR / "vessels" / f"{vessel}.toml")
    controller = CONTROLLERS[name](parse_config({"vessel": vessel}), profile)
    controller.reset(0.0)
    order = controller.step(HEAD_TO_STARBOARD, 0.05)
    # α > 0 (head to starboard): the rudder moves to port, for a rate and an angle gear alike.
    assert order.rate < 0.0
    assert order.angle < 0.0
    mirrored = controller.step(ControlInput(-HEAD_TO_STARBOARD.heading_error, 0.0, 0.0, rudder_angle=0.0), 0.05)
    assert mirrored.rate > 0.0


@pytest.mark.parametrize("name", list(CONTROLLERS))
def test_each_law_holds_course_in_calm_water(name: str) -> None:
    profile = load_vessel(CONFIG_DIR / "vessels" / "frigate.toml")
    config = parse_config({"vessel": "frigate", "sim": {"duration_s": 300.0, "sea_state": 0, "wind_rudder_deg": 0.0,
                                                        "course_change_deg": 0.0}})
    summary = simulation.run(simulation.SimRun(config, profile, controller_factory=controller_factory(name))).summary
    assert summary["rms_heading_error_deg"] < 0.5
    assert summary["max_abs_heading_error_deg"] < 2.0


def test_rate_lag_delays_only_the_rate() -> None:
    seen: list[ControlInput] = []

    class Recorder:
        def reset(self, rudder_angle: float = 0.0) -> None:
            pass

        def step(self, inp: ControlInput, dt: float):
            seen.append(inp)
            return None

    lagged = RateLag(Recorder(), delay=0.5, dt=0.05)
    for k in range(20):
        lagged.step(ControlInput(heading_error=k, heading_error_rate=float(k), heading_error_accel=0.0), 0.05)
    assert seen[-1].heading_error == 19
    assert seen[-1].heading_error_rate == 9.0   # ten ticks = 0.5 s behind
