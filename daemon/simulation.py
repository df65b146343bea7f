"""`minorsky sim`: the closed loop on a simulated (or user's) plant, faster than real time."""

from __future__ import annotations

import importlib.util
import logging
import math
import time as wallclock
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from minorsky.daemon import assemble
from minorsky.daemon.closed_loop import ClosedLoop, Controller, Plant
from minorsky.daemon.config import Config, VesselProfile
from minorsky.daemon.metrics import TRUTH_KEYS, Scenario, SteeringTrace, rms, rudder_travel_deg_per_min, summarise
from minorsky.drivers.sim import SimulatedVessel
from minorsky.estimation.angles import wrap_2pi

log = logging.getLogger(__name__)


BUILT_IN_PLANT = "built-in simulated vessel"


class PlantError(Exception):
    """A user's plant file that cannot be loaded or breaks the plant protocol."""


@dataclass(frozen=True, slots=True)
class SimRun:
    """What to run: the config with any command-line overrides already applied."""

    config: Config
    profile: VesselProfile
    law: str = "second"
    plant_file: Path | None = None
    # Another controller on the same loop (benchmarks): called with (config, profile).
    controller_factory: Callable[[Config, VesselProfile], Controller] | None = None
    record: Path | None = None  # --record FILE.mcap: readings, state, commands and truth (daemon/recording.py)


@dataclass(slots=True)
class SimResult:
    summary: dict[str, Any]
    trace: dict[str, np.ndarray] = field(repr=False)


def load_plant(path: Path, seed: int) -> Plant:
    """Import FILE.py and call its make_plant(seed) (DESIGN.md's plant protocol)."""
    if not path.is_file():
        raise PlantError(f"{path}: no such plant file")
    spec = importlib.util.spec_from_file_location(f"minorsky_user_plant_{path.stem}", path)
    if spec is None or spec.loader is None:
        raise PlantError(f"{path}: not a Python file")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    make_plant = getattr(module, "make_plant", None)
    if not callable(make_plant):
        raise PlantError(f"{path}: defines no make_plant(seed)")
    plant = make_plant(seed)
    steering = getattr(plant, "steering", None)
    if steering not in ("rate", "angle"):
        raise PlantError(f"{path}: plant.steering must be 'rate' or 'angle', not {steering!r}")
    for method in ("step", "readings"):
        if not callable(getattr(plant, method, None)):
            raise PlantError(f"{path}: plant has no {method}() method")
    return plant


def _scenario(config: Config) -> Scenario:
    sim = config.sim
    wind = sim.wind_rudder_deg != 0.0 and sim.wind_step_time_s < sim.duration_s
    change = sim.course_change_deg != 0.0 and sim.course_change_time_s < sim.duration_s
    return Scenario(
        wind_step_time=sim.wind_step_time_s if wind else None,
        course_change_time=sim.course_change_time_s if change else None,
        course_change=math.radians(sim.course_change_deg) if change else 0.0,
    )


_CONTROL_COLUMNS = ("reference_heading", "turning", "heading_error", "heading_error_rate", "heading_error_accel",
                    "rudder_order", "m_term", "n_term", "p_term")
_ESTIMATE_COLUMNS = ("estimated_heading", "estimated_rate", "estimated_rate_rate")
_TRUTH_COLUMNS = ("heading_lf", "wave_yaw", "rudder", "rate", "rate_rate")
TRACE_COLUMNS = ("time", *_CONTROL_COLUMNS, *_ESTIMATE_COLUMNS, "rudder_measured", *_TRUTH_COLUMNS)


def run(spec: SimRun, progress: Callable[[float], None] | None = None) -> SimResult:
    """Run the scenario of `spec.config.sim`; `progress(simulated_seconds)` is called now and then."""
    config, profile = spec.config, spec.profile
    seed = config.sim.seed
    if spec.plant_file is not None:
        plant = load_plant(spec.plant_file, seed)
        truth_source = None
    else:
        vessel = SimulatedVessel(assemble.sim_params(config, profile), seed=seed, dt_hint=1.0 / config.control.rate_hz)
        plant, truth_source = vessel, vessel
    loop = ClosedLoop(
        estimator=assemble.estimator(config, profile),
        controller=(spec.controller_factory(config, profile) if spec.controller_factory is not None
                    else assemble.controller(config, profile, spec.law)),
        reference=assemble.course_reference(config, profile),
        feedforward=assemble.feedforward(profile),
        mapper=assemble.reading_mapper(config),
        steering=plant.steering,
    )
    scenario = _scenario(config)
    dt = 1.0 / config.control.rate_hz
    ticks = int(round(config.sim.duration_s / dt))
    course_change_tick = None if scenario.course_change_time is None else int(round(scenario.course_change_time / dt))
    course_target = None
    progress_every = max(1, ticks // 200)
    no_control = (math.nan,) * (len(_CONTROL_COLUMNS))
    no_estimate = (math.nan,) * len(_ESTIMATE_COLUMNS)
    no_truth = (math.nan,) * len(_TRUTH_COLUMNS)
    rows: list[tuple[float, ...]] = []
    record = rows.append  # one tuple a tick: far cheaper than numpy scalar stores in the hot loop
    recording = None
    if spec.record is not None:
        from minorsky.daemon.recording import SimRecording, recorded_setup

        recording = SimRecording(spec.record, recorded_setup("sim", config, profile, plant.steering, law=spec.law))
    engage_tick = int(round(config.sim.engage_time_s / dt))
    started = wallclock.perf_counter()
    for k in range(ticks):
        now = k * dt
        if k == engage_tick:
            loop.engage()
            if recording is not None:
                recording.command(now, {"command": "engage"})
        if k == course_change_tick:
            set_heading = loop.reference_target()
            if set_heading is not None:
                course_target = wrap_2pi(set_heading + scenario.course_change)
                loop.set_heading(course_target)
                if recording is not None:
                    recording.command(now, {"command": "set_heading", "heading": course_target})
        raw = plant.readings()
        result = loop.tick(now, dt, raw)
        plant.step(dt, result.plant_order)
        if recording is not None:
            recording.tick(now, dt, raw, result, loop, None if truth_source is None else truth_source.truth())
        reference, control_input, order, estimate = result.reference, result.control_input, result.order, result.estimate
        control = no_control if reference is None else (
            reference.heading, reference.turning, control_input.heading_error, control_input.heading_error_rate,
            control_input.heading_error_accel, order.angle, order.m_term, order.n_term, order.p_term)
        estimated = no_estimate if estimate is None else (estimate.heading, estimate.rate, estimate.rate_rate)
        if truth_source is None:
            true = no_truth
        else:
            truth = truth_source.truth()
            true = (truth.heading_lf, truth.wave_yaw, truth.rudder, truth.rate, truth.rate_rate)
        measured = math.nan if loop.rudder_angle is None else loop.rudder_angle
        record((now, *control, *estimated, measured, *true))
        if progress is not None and k % progress_every == 0:
            progress(now)
    wall = wallclock.perf_counter() - started
    if recording is not None:
        recording.close()
    close = getattr(plant, "close", None)
    if callable(close):
        close()
    if progress is not None:
        progress(config.sim.duration_s)
    table = np.array(rows, dtype=float).reshape(len(rows), len(TRACE_COLUMNS))
    trace = {name: table[:, column] for column, name in enumerate(TRACE_COLUMNS)}
    summary = _summary(config, spec, trace, scenario, course_target, wall, truth_source is not None)
    summary["rejected_readings"] = dict(loop.estimator.rejected)
    summary["downweighted_readings"] = dict(loop.estimator.downweighted)
    summary["bias_relearned"] = dict(loop.estimator.bias_relearned)
    return SimResult(summary=summary, trace=trace)


def _summary(config: Config, spec: SimRun, trace: dict[str, np.ndarray], scenario: Scenario,
             course_target: float | None, wall: float, has_truth: bool) -> dict[str, Any]:
    duration = config.sim.duration_s
    summary: dict[str, Any] = {
        "seed": config.sim.seed,
        "duration_s": duration,
        "realtime_factor": duration / wall if wall > 0 else None,
        "vessel": spec.profile.vessel.name,
        "controller": spec.law,
        "sea_state": config.sim.sea_state,
        "plant": str(spec.plant_file) if spec.plant_file else BUILT_IN_PLANT,
    }
    engaged = ~np.isnan(trace["reference_heading"])
    if not np.any(engaged):
        raise PlantError("the autopilot never engaged: the plant gave no heading reading")
    if has_truth:
        steering = SteeringTrace(
            time=trace["time"][engaged],
            reference_heading=trace["reference_heading"][engaged],
            turning=trace["turning"][engaged].astype(bool),
            heading_lf=trace["heading_lf"][engaged],
            wave_yaw=trace["wave_yaw"][engaged],
            rudder=trace["rudder"][engaged],
        )
        summary.update(summarise(steering, Scenario(
            wind_step_time=scenario.wind_step_time,
            course_change_time=scenario.course_change_time,
            course_change=scenario.course_change,
            course_target=course_target,
        )))
    else:
        summary.update({key: None for key in TRUTH_KEYS})
        measured = trace["rudder_measured"][engaged]
        ok = ~np.isnan(measured)
        summary["rms_rudder_deg"] = rms(np.degrees(measured[ok])) if np.any(ok) else None
        summary["rudder_travel_deg_per_min"] = (
            rudder_travel_deg_per_min(trace["time"][engaged][ok], measured[ok]) if np.sum(ok) > 1 else None
        )
    summary["rms_estimated_heading_error_deg"] = rms(np.degrees(trace["heading_error"][engaged]))
    return summary
