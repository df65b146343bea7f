"""A Daemon stepped by hand on a fake clock, the simulated vessel as the plant: no threads, no
real time, so a fault scenario of several simulated minutes runs in seconds and is exact.

`Rig.filters` rewrite or drop the vessel's readings before the daemon sees them (a stuck gyro,
a frozen compass, a sensor gone quiet): each is `(source, value) -> value | None`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

from minorsky.daemon.runtime import Daemon
from minorsky.drivers.base import RawReading

from conftest import CONFIG_DIR

ReadingFilter = Callable[[str, float], float | None]


def write_config(directory: Path, vessel: str = "mariner", extra: str = "", sea_state: int = 1) -> Path:
    path = directory / "minorsky.toml"
    path.write_text(f'''vessel = "{CONFIG_DIR / 'vessels' / (vessel + '.toml')}"
[control]
rate_hz = 20.0
[estimator]
wave_frequency_rad_s = 0.95
[sim]
seed = 1
sea_state = {sea_state}
initial_heading_deg = 45.0
{extra}
''', encoding="utf-8")
    return path


class RecordingGear:
    """Takes the daemon's orders for the plant to follow; hold/release as a real gear would."""

    def __init__(self, steering: str) -> None:
        self.steering = steering
        self.released = True
        self.value: float | None = None

    def order(self, value: float) -> None:
        assert math.isfinite(value), f"non-finite order {value}"
        self.released, self.value = False, value

    def hold(self) -> None:
        self.value = None

    def release(self) -> None:
        self.released, self.value = True, None


class Rig:
    def __init__(self, config: Path, dt: float = 0.05) -> None:
        self.time = 0.0
        self.dt = dt
        self.daemon = Daemon(config)
        self.daemon.epoch = 1000.0
        self.daemon.clock = lambda: self.daemon.epoch + self.time
        self.vessel = self.daemon.drivers[0].vessel
        self.gear = RecordingGear(self.vessel.steering)
        self.daemon.gear = self.gear
        self.filters: list[ReadingFilter] = []

    def _plant_order(self) -> float:
        if self.gear.value is None:  # held: a rate gear stops, an angle gear stays where it is
            return 0.0 if self.gear.steering == "rate" else self.vessel.truth().rudder
        return self.gear.value

    def step(self, seconds: float) -> None:
        for _ in range(round(seconds / self.dt)):
            self.vessel.step(self.dt, self._plant_order())
            self.time = round(self.time + self.dt, 6)
            for source, value in self.vessel.readings().items():
                for rewrite in self.filters:
                    value = rewrite(source, value)
                    if value is None:
                        break
                if value is not None:
                    self.daemon.readings.put(RawReading(source, value, self.time))
            self.daemon._serve_commands()
            self.daemon.tick(self.time, self.dt)

    def command(self, **request: object) -> dict:
        return self.daemon.command(request)

    def true_heading_deg(self) -> float:
        return math.degrees(self.vessel.truth().heading_lf)

    def status(self, source: str):
        return self.daemon.supervisor.statuses[source]


TWO_COMPASSES = '[sim.magnetic]\nenabled = true\n[daemon]\nheading_sources = ["gyrocompass", "magnetic"]\n'


def engaged_rig(directory: Path, extra: str = "") -> Rig:
    """The Mariner of `write_config` (sea state 1), engaged (AUTO) 20 s in, 20 s on."""
    rig = Rig(write_config(directory, extra=extra))
    rig.step(20.0)
    assert rig.command(command="engage")["mode"] == "auto"
    rig.step(20.0)
    return rig


def engaged_fast_boat(directory: Path, sea_state: int, extra: str = "", seed: int = 1) -> Rig:
    """The 12 m boat with a gyrocompass and a magnetic compass, engaged (AUTO) 20 s in, 60 s on.
    The rig's wave frequency is the Mariner's; the boat gets the profile's default instead."""
    path = write_config(directory, vessel="fast_boat", sea_state=sea_state, extra=TWO_COMPASSES + extra)
    text = path.read_text().replace("wave_frequency_rad_s = 0.95\n", "").replace("seed = 1\n", f"seed = {seed}\n")
    path.write_text(text, encoding="utf-8")
    return _engaged(path, 40.0)


def engaged_quiet(directory: Path, vessel: str, sea_state: int, extra: str = "", estimator: str = "") -> Rig:
    """`vessel` in a seaway with no wind step and no course change (the profile's wave frequency
    but the Mariner's), engaged (AUTO) 20 s in, 60 s on. `estimator`: lines for `[estimator]`."""
    path = write_config(directory, vessel=vessel, sea_state=sea_state, extra=extra)
    text = path.read_text().replace("seed = 1\n", "seed = 1\nwind_rudder_deg = 0.0\ncourse_change_deg = 0.0\n")
    text = text.replace("[estimator]\n", f"[estimator]\n{estimator}")
    if vessel != "mariner":
        text = text.replace("wave_frequency_rad_s = 0.95\n", "")
    path.write_text(text, encoding="utf-8")
    return _engaged(path, 60.0)


def _engaged(path: Path, settle: float) -> Rig:
    rig = Rig(path)
    rig.step(20.0)
    assert rig.command(command="engage")["mode"] == "auto"
    rig.step(settle)
    return rig
