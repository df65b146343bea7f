"""Is the rate horizon right for steady course keeping? `python bench/horizon_model.py [--check]`

For each filtered hull (not the fast boat, which has no rate filter) and sea state 2/4/6, the
stationary J and rudder travel predicted by `daemon.comparison.noise_model` (the linear closed
loop with the sensors' noise, the Gauss–Markov torque, the waves and the steady-state estimator)
for a range of fixed rate horizons and for the designed one. `--check` also simulates the product
(3 seeds) and prints its J over 200–600 s, after the engage transient, beside the prediction.
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.table import Table

sys.path.insert(0, str(Path(__file__).resolve().parent))  # bench/steering.py, a sibling script

import steering  # noqa: E402

from minorsky.daemon import assemble, lqr, simulation  # noqa: E402
from minorsky.daemon.comparison import controller_factory  # noqa: E402
from minorsky.daemon.noise_model import NoisyShip, compass_std_with, predict_course_keeping  # noqa: E402
from minorsky.drivers.sim import SimulatedVessel  # noqa: E402

HULLS = ("mariner", "tanker", "frigate")
SEAS = ("ss2", "ss4", "ss6")
HORIZONS = (2.5, 4.0, 6.0, 9.0, 14.0, 20.0, 28.0, 40.0)
STATIONARY_FROM_S = 200.0


def ship_for(vessel: str, scenario: str, seed: int = 1) -> tuple[NoisyShip, float, float, float]:
    """(ship, designed horizon s, its rate filter s, ω0) for one bench cell."""
    spec = next(s for s in steering.SCENARIOS if s.name == scenario)
    config, profile = steering.scenario_config(vessel, spec, seed)
    params = assemble.sim_params(config, profile)
    simulated = SimulatedVessel(params, seed=seed)
    settings = assemble.estimator(config, profile).settings
    est = config.estimator
    omega = settings.wave_frequency
    hull, gear, sensors = profile.vessel, params.gear, params.sensors
    # The learned σ_w: wave_yaw_margin × the RMS wave yaw, never below wave_yaw_deg.
    model_sigma = max(math.radians(est.wave_yaw_deg), est.wave_yaw_margin * simulated.wave_yaw_rms)
    ship = NoisyShip(
        K=hull.nomoto_K, T=hull.nomoto_T, n1=hull.norrbin_n1, wave_frequency=omega,
        wave_yaw_true=simulated.wave_yaw_rms, wave_yaw_model=model_sigma, wave_damping_model=settings.wave_damping,
        torque_std=params.disturbances.gauss_markov_std, torque_time=params.disturbances.gauss_markov_time_constant,
        compass_std=compass_std_with(sensors.gyrocompass.noise_std, sensors.gyrocompass.resolution),
        compass_hz=sensors.gyrocompass.rate_hz, gyro_std=sensors.rate_gyro.noise_std, gyro_hz=sensors.rate_gyro.rate_hz,
        rudder_sensor_std=sensors.rudder_angle.noise_std, rudder_sensor_hz=sensors.rudder_angle.rate_hz,
        est_compass_std=settings.heading_std, est_gyro_std=settings.rate_std,
        yaw_accel_psd=settings.yaw_accel_noise, disturbance_psd=settings.disturbance_noise,
    )
    design, rate_filter = lqr.design_for(hull.nomoto_K, hull.nomoto_T, hull.norrbin_n1, max_angle=gear.max_angle,
                                         max_rate=gear.max_rate, wave_frequency=omega)
    return ship, math.sqrt(design.rate_weight / design.rudder_weight), rate_filter, omega


def gains_for(ship: NoisyShip, horizon: float):
    return lqr.koyama_lqr(ship.K, ship.T, ship.n1, rate_weight=0.1 * horizon * horizon).minorsky_gains


def simulated_stationary_cost(vessel: str, scenario: str, seeds: tuple[int, ...] = (1, 2, 3), *,
                              duration_s: float | None = None, sim: dict | None = None, control: dict | None = None,
                              since_s: float = STATIONARY_FROM_S) -> float:
    """The product's J after `since_s` (mean over seeds), as the bench runs it; `sim` and `control`
    override the scenario's keys. With the default Gauss–Markov torque (300 s) a 600 s window's J
    varies by seed more than the sensors' noise does: over 2400 s the tanker in SS2 gives
    0.029–0.045 deg² for seeds 1–4."""
    costs = []
    for seed in seeds:
        spec = next(s for s in steering.SCENARIOS if s.name == scenario)
        spec = replace(spec, sim={**spec.sim, **(sim or {}), **({"duration_s": duration_s} if duration_s else {})})
        config, profile = steering.scenario_config(vessel, spec, seed)
        if control:
            config = config.model_copy(update={"control": config.control.model_copy(update=control)})
        trace = simulation.run(simulation.SimRun(config, profile, law="second",
                                                 controller_factory=controller_factory("second"))).trace
        late = ~np.isnan(trace["reference_heading"]) & (trace["time"] >= since_s)
        error = np.degrees(np.remainder(trace["heading_lf"] - trace["reference_heading"] + math.pi, 2 * math.pi) - math.pi)
        costs.append(float(np.mean(error[late] ** 2 + 0.1 * np.degrees(trace["rudder"][late]) ** 2)))
    return float(np.mean(costs))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="also simulate the product (3 seeds per cell)")
    args = parser.parse_args(argv)
    table = Table(title="Predicted stationary J (deg²) / travel (°/min) against the rate horizon (s)")
    table.add_column("cell")
    for horizon in HORIZONS:
        table.add_column(f"{horizon:g} s", justify="right")
    table.add_column("designed", justify="right")
    if args.check:
        table.add_column(f"simulated, t ≥ {STATIONARY_FROM_S:g} s", justify="right")
    for vessel in HULLS:
        for sea in SEAS:
            ship, designed, rate_filter, _ = ship_for(vessel, sea)
            cells = [predict_course_keeping(ship, gains_for(ship, h), rate_filter) for h in HORIZONS]
            best = min(range(len(cells)), key=lambda i: cells[i].koyama_cost)
            row = [f"{'[bold]' if i == best else ''}{c.koyama_cost:.4f} / {c.travel:.1f}" for i, c in enumerate(cells)]
            own = predict_course_keeping(ship, gains_for(ship, designed), rate_filter)
            row.append(f"{designed:.1f} s: {own.koyama_cost:.4f} / {own.travel:.1f}")
            if args.check:
                row.append(f"{simulated_stationary_cost(vessel, sea):.4f}")
            table.add_row(f"{vessel}/{sea}", *row)
    Console().print(table)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
