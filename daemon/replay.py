"""`minorsky replay`: a flight recording's inputs through the same estimator and controller, offline.

A daemon recording is replayed through `Daemon.tick` itself: a Daemon is built from the recorded
config (or another one) with no driver started, its clock set to the recorded times, the recorded
raw readings put on its queue before each recorded tick and the recorded commands run before the
tick they preceded. The steering gear is a stand-in that takes the orders. A sim recording
(`minorsky sim --record`) is replayed through `ClosedLoop.tick` as `minorsky sim` runs it.

Replay is open loop: the recorded rudder readings are what the recorded orders did, so with
another config the replayed orders show what that config would have ordered on the same inputs.
"""

from __future__ import annotations

import json
import logging
import math
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from minorsky.daemon import assemble
from minorsky.daemon.closed_loop import ClosedLoop
from minorsky.daemon.config import load_config, load_vessel, parse_config, parse_vessel, vessel_path
from minorsky.daemon.helm import CommandError
from minorsky.daemon.notify import SystemdNotifier
from minorsky.daemon.persistence import save_learned
from minorsky.daemon.recording import sim_snapshot
from minorsky.daemon.replay_load import Recording, ReplayError, Selection, load_recording, recording_files
from minorsky.daemon.snapshot import TickSnapshot, state_message
from minorsky.daemon.toml_out import dump_toml

log = logging.getLogger(__name__)

__all__ = ["Comparison", "Recording", "ReplayError", "ReplayResult", "Selection", "compare", "load_recording",
           "recording_files", "replay", "steering_figures"]


@dataclass(slots=True)
class ReplayResult:
    states: list[dict[str, Any]]
    command_mismatches: int = 0  # commands whose ok/refused differs from the recording


class _ReplayGear:
    """Stands in for the steering gear: takes the orders and goes nowhere."""

    name = "replay"

    def __init__(self, steering: str) -> None:
        self.steering = steering
        self.released = True

    def order(self, value: float) -> None:
        self.released = False

    def hold(self) -> None:
        pass

    def release(self) -> None:
        self.released = True


class _StateCollector:
    name = "replay"

    def __init__(self) -> None:
        self.states: list[dict[str, Any]] = []

    def start(self) -> None:
        pass

    def publish(self, snapshot: TickSnapshot) -> None:
        self.states.append(state_message(snapshot))

    def close(self) -> None:
        pass


# Keys added since recordings began, with the value that flies the law of the time before them:
# a recording made without the key replays what it recorded, not the new default.
LATER_KEYS: dict[tuple[str, str], Any] = {
    ("control", "rate_filter_fade_in_s"): 0.0,   # the rate filter was in from the first tick
    ("control", "sea_state_schedule"): False,    # the designed gains flew in every sea
    ("control", "sea_state_calm_factor"): 1.0,   # no calm-water level: the design flew in calm water
    ("alarms", "heading_monitor_filter_s"): 0.0,  # the heading monitor compared the raw difference
    ("control", "error_filters"): False,         # a quick hull's law took α and α' unfiltered
    ("alarms", "readmit_hold_s"): 0.0,            # a gated-out compass returned at a moment's agreement
    ("alarms", "readmit_filter_s"): 0.0,          # ... of the raw difference
    ("lags", "magnetic_card_s"): 0.0,             # the error filters knew no card lag (they were not there either)
    ("lags", "magnetic_card_compensation"): "off",  # the magnetic heading was taken as the card read it
    ("daemon", "dead_reckoning_s"): 0.0,          # a heading loss held the rudder at once
    ("daemon", "gyro_fault_rewind"): False,        # a gyro dropped left what it had pulled in the estimate
    ("estimator", "bias_drift_deg"): 0.0,         # a compass's drifting innovations only raised its R
}


def recorded_config(config: dict[str, Any]) -> dict[str, Any]:
    """A recorded config with the keys it predates set to their old behaviour (LATER_KEYS)."""
    config = json.loads(json.dumps(config))
    for (section, key), before in LATER_KEYS.items():
        if isinstance(config.get(section), dict) and key not in config[section]:
            log.info("the recording predates %s.%s: replaying with %r, the behaviour it was made with",
                     section, key, before)
            config[section][key] = before
    return config


def _setup_for(recording: Recording, other_config: Path | None) -> tuple[dict[str, Any], dict[str, Any]]:
    """The config and profile to replay with (validated), as plain data."""
    if other_config is None:
        config = parse_config(recorded_config(recording.setup.config), "<recorded config>")
        profile = parse_vessel(recording.setup.vessel, "<recorded vessel profile>")
    else:
        config = load_config(other_config)
        profile = load_vessel(vessel_path(config, other_config))
    return config.model_dump(mode="json", exclude_none=True), profile.model_dump(mode="json", exclude_none=True)


def _offline(config: dict[str, Any], vessel_file: Path, state_dir: Path) -> dict[str, Any]:
    """The config with every driver, output and file the daemon would touch taken out."""
    config = json.loads(json.dumps(config))
    config["vessel"] = str(vessel_file)
    daemon = config["daemon"]
    for key in ("steering_gear", "can", "mavlink", "zenoh", "nmea_output", "control_socket", "record_dir"):
        daemon.pop(key, None)
    daemon["drivers"] = "sim"
    daemon["state_dir"] = str(state_dir)
    for source in daemon.get("nmea", []):  # kept for their declared noise; never started
        source.update(transport="tcp", host="127.0.0.1")
        source.pop("device", None)
    return config


def replay(recording: Recording, other_config: Path | None = None) -> ReplayResult:
    if recording.setup.origin == "sim":
        return _replay_sim(recording, other_config)
    from minorsky.daemon.runtime import Daemon  # the daemon pulls in every backend's settings

    config, vessel = _setup_for(recording, other_config)
    with tempfile.TemporaryDirectory(prefix="minorsky-replay-") as tmp:
        work = Path(tmp)
        (work / "vessel.toml").write_text(dump_toml(vessel), encoding="utf-8")
        config_file = work / "minorsky.toml"
        config_file.write_text(dump_toml(_offline(config, work / "vessel.toml", work / "state")), encoding="utf-8")
        if recording.setup.learned:
            save_learned(work / "state", recording.setup.learned)
        daemon = Daemon(config_file, notifier=SystemdNotifier(None))
    collector = _StateCollector()
    daemon.drivers, daemon.outputs = [], [collector]
    daemon.gear = _ReplayGear(recording.setup.steering)
    now = [0.0]
    daemon.clock = lambda: daemon.epoch + now[0]
    result = ReplayResult(collector.states)
    for tick in recording.ticks:
        for command in recording.commands.get(tick.time, []):
            now[0] = command["at"]
            try:
                reply = {"ok": True, **daemon.command(command["request"])}
            except CommandError as err:
                reply = {"ok": False, "error": str(err)}
            if reply["ok"] != command["reply"]["ok"]:
                result.command_mismatches += 1
                log.warning("replay: %s was %s when recorded, %s now", command["request"],
                            "carried out" if command["reply"]["ok"] else "refused", "carried out" if reply["ok"] else "refused")
        for raw in tick.readings:
            daemon.readings.put(raw)
        now[0] = tick.time
        daemon.last_tick_duration = tick.tick_duration
        daemon.tick(tick.time, tick.dt)
    return result


def _replay_sim(recording: Recording, other_config: Path | None) -> ReplayResult:
    config_data, vessel_data = _setup_for(recording, other_config)
    config, profile = parse_config(config_data), parse_vessel(vessel_data)
    law = recording.setup.law or config.control.law
    loop = ClosedLoop(estimator=assemble.estimator(config, profile),
                      controller=assemble.controller(config, profile, law),
                      reference=assemble.course_reference(config, profile), feedforward=assemble.feedforward(profile),
                      mapper=assemble.reading_mapper(config), steering=recording.setup.steering)
    states = []
    for tick in recording.ticks:
        for command in recording.commands.get(tick.time, []):
            request = command["request"]
            if request["command"] == "engage":
                loop.engage()
            elif request["command"] == "set_heading":
                loop.set_heading(request["heading"])
        readings = {raw.source: raw.value for raw in tick.readings}
        result = loop.tick(tick.time, tick.dt, readings)
        states.append(state_message(sim_snapshot(tick.time, result, loop, tick.dt)))
    return ReplayResult(states)


def _finite(values: list[float | None]) -> list[float]:
    return [v for v in values if v is not None and math.isfinite(v)]


def steering_figures(states: list[dict[str, Any]]) -> dict[str, float | None]:
    """RMS heading error, rudder travel and RMS orders of the engaged ticks (degrees, minutes)."""
    engaged = [s for s in states if s["heading_error"] is not None]
    errors = _finite([s["heading_error"] for s in engaged])
    rates = _finite([s["rudder_order_rate"] for s in engaged])
    angles = _finite([s["rudder_order_angle"] for s in engaged])
    rudder = [(s["time"], s["rudder"]) for s in engaged if s["rudder"] is not None]
    travel = None
    if len(rudder) > 1 and rudder[-1][0] > rudder[0][0]:
        moved = sum(abs(b[1] - a[1]) for a, b in zip(rudder, rudder[1:]))
        travel = math.degrees(moved) / ((rudder[-1][0] - rudder[0][0]) / 60.0)

    def rms_deg(values: list[float]) -> float | None:
        return math.degrees(math.sqrt(sum(v * v for v in values) / len(values))) if values else None

    return {"engaged_ticks": float(len(engaged)), "rms_heading_error_deg": rms_deg(errors),
            "rudder_travel_deg_per_min": travel, "rms_order_rate_deg_s": rms_deg(rates),
            "rms_order_angle_deg": rms_deg(angles)}


@dataclass(slots=True)
class Comparison:
    compared: int                       # ticks present in both
    identical: int                      # of which every state field is equal (bit for bit)
    first_difference: tuple[float, str] | None   # (time, field)
    max_order_difference: float         # rad/s or rad: largest |replayed − recorded| plant-order difference
    recorded: dict[str, float | None]
    replayed: dict[str, float | None]

    @property
    def exact(self) -> bool:
        return self.compared > 0 and self.identical == self.compared


def compare(recorded: list[dict[str, Any]], replayed: list[dict[str, Any]]) -> Comparison:
    """State by state, matched on the tick time (a recording may miss ticks it dropped)."""
    by_time = {s["time"]: s for s in replayed}
    compared = identical = 0
    first: tuple[float, str] | None = None
    worst = 0.0
    for old in recorded:
        new = by_time.get(old["time"])
        if new is None:
            continue
        compared += 1
        differing = [key for key in old if old[key] != new.get(key)]
        if not differing:
            identical += 1
        elif first is None:
            first = (old["time"], differing[0])
        for key in ("rudder_order_rate", "rudder_order_angle"):
            if old[key] is not None and new.get(key) is not None:
                worst = max(worst, abs(old[key] - new[key]))
            elif (old[key] is None) != (new.get(key) is None):
                worst = math.inf
    return Comparison(compared, identical, first, worst, steering_figures(recorded), steering_figures(replayed))
