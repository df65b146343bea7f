"""A Daemon stepped by hand on a fake clock (drivers never started), for the helm and command tests.

The simulated vessel is the plant; commands go through the daemon's own queue and are served
between ticks, as from the socket, Zenoh or MAVLink.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from minorsky.daemon.commands import PendingCommand
from minorsky.daemon.runtime import Daemon
from minorsky.drivers.base import RawReading

from conftest import CONFIG_DIR

DT = 0.05


def write_config(directory: Path) -> Path:
    path = directory / "minorsky.toml"
    path.write_text(f'''vessel = "{CONFIG_DIR / 'vessels' / 'mariner.toml'}"
[control]
rate_hz = 20.0
[estimator]
wave_frequency_rad_s = 0.95
[sim]
seed = 1
sea_state = 1
wind_rudder_deg = 0.0
initial_heading_deg = 45.0
[daemon]
drivers = "sim"
''', encoding="utf-8")
    return path


class RecordingGear:
    """Takes the daemon's orders; the rig steps the vessel with them."""

    def __init__(self, steering: str) -> None:
        self.steering = steering
        self.released = True
        self.value: float | None = None

    def order(self, value: float) -> None:
        self.released, self.value = False, value

    def hold(self) -> None:
        self.value = None

    def release(self) -> None:
        self.released, self.value = True, None


class Rig:
    """A Daemon on a fake clock: each step moves the vessel, queues its readings and ticks."""

    def __init__(self, config: Path) -> None:
        self.t = 0.0
        self.daemon = Daemon(config)
        self.daemon.epoch = 1000.0
        self.daemon.clock = lambda: self.daemon.epoch + self.t
        self.vessel = self.daemon.drivers[0].vessel
        self.gear = RecordingGear(self.vessel.steering)
        self.daemon.gear = self.gear

    def step(self, n: int = 1) -> None:
        for _ in range(n):
            order = self.gear.value
            if order is None:
                order = 0.0 if self.gear.steering == "rate" else self.vessel.truth().rudder
            self.vessel.step(DT, order)
            self.t = round(self.t + DT, 6)
            for source, value in self.vessel.readings().items():
                self.daemon.readings.put(RawReading(source, value, self.t))
            self.daemon._serve_commands()
            self.daemon.tick(self.t, DT)

    def queue(self, **request: Any) -> PendingCommand:
        pending = PendingCommand(request)
        self.daemon.command_queue.put(pending)
        return pending

    def set_heading_deg(self) -> float:
        return math.degrees(self.daemon.assembly.loop.set_heading_value)
