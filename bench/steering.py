"""Steering-quality benchmark (issue 8): `python bench/steering.py [--quick] [--seeds N] [--workers N]`.

Every controller of `minorsky.daemon.comparison` on the same simulated vessels, scenarios,
estimator and seeds; metrics from `minorsky.daemon.metrics` (via `simulation.run`). Prints a rich
table and writes bench/results/steering.json, steering.png (J / J_LQG) and steering.md.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from dataclasses import dataclass, field
from multiprocessing import Pool
from pathlib import Path
from typing import Any

import numpy as np
from rich.console import Console
from rich.table import Table

from minorsky.daemon import assemble, simulation
from minorsky.daemon.comparison import CONTROLLERS, LABELS, controller_factory, tuning_for
from minorsky.daemon.config import Config, VesselProfile, load_vessel, parse_config
from minorsky.drivers.sim import SimulatedVessel

REPO = Path(__file__).resolve().parents[1]
RESULTS = REPO / "bench" / "results"
VESSELS = ("mariner", "tanker", "frigate", "fast_boat")
METRICS = ("koyama_cost", "rms_heading_error_deg", "rms_wave_yaw_deg", "max_abs_heading_error_deg",
           "rms_rudder_deg", "rudder_travel_deg_per_min", "steady_error_deg", "course_change_overshoot_deg",
           "course_change_settle_s")
STEADY_ERROR_TARGET = 0.1   # deg: "zero" steady error, with the noise of a finite window
OVERSHOOT_TARGET = 1.0      # deg
LQG_RATIO_TARGET = 1.10
# AUTO is engaged 30 s into each run, as an owner engages a running system (its estimator settled,
# the wave-yaw model's first retune at ~18 s); the metrics are those of the engaged samples. The
# engagement at the very first estimate is its own scenario, `startup`.
ENGAGE_TIME_S = 30.0


@dataclass(frozen=True)
class ScenarioSpec:
    name: str
    sim: dict[str, Any]
    lags: dict[str, float] = field(default_factory=dict)
    description: str = ""
    engage_s: float = ENGAGE_TIME_S


_QUIET = {"wind_rudder_deg": 0.0, "course_change_deg": 0.0, "duration_s": 600.0}
SCENARIOS = (
    ScenarioSpec("ss2", {**_QUIET, "sea_state": 2}, description="course keeping, sea state 2"),
    ScenarioSpec("ss4", {**_QUIET, "sea_state": 4}, description="course keeping, sea state 4"),
    ScenarioSpec("ss6", {**_QUIET, "sea_state": 6}, description="course keeping, sea state 6"),
    ScenarioSpec("wind", {**_QUIET, "sea_state": 4, "wind_rudder_deg": 5.0, "wind_step_time_s": 60.0},
                 description="5° weather-helm wind step at 60 s, sea state 4"),
    ScenarioSpec("turn30", {**_QUIET, "sea_state": 4, "course_change_deg": 30.0, "course_change_time_s": 60.0},
                 description="30° course change at 60 s, sea state 4"),
    ScenarioSpec("turn90", {**_QUIET, "sea_state": 4, "course_change_deg": 90.0, "course_change_time_s": 60.0,
                            "duration_s": 900.0}, description="90° course change at 60 s, sea state 4"),
    ScenarioSpec("lags", {**_QUIET, "sea_state": 4, "wind_rudder_deg": 5.0, "wind_step_time_s": 60.0},
                 lags={"heading_s": 1.0, "rate_s": 0.5},
                 description="wind step with T1 = 1 s (gyrocompass latency) and T2 = 0.5 s (α' delayed)"),
    ScenarioSpec("startup", {**_QUIET, "sea_state": 4, "duration_s": 300.0}, engage_s=0.0,
                 description="AUTO engaged at the first estimate (power-on), sea state 4, 300 s"),
)
QUICK = (("mariner", "fast_boat"), ("ss4", "wind", "turn30"))


def scenario_config(vessel: str, spec: ScenarioSpec, seed: int) -> tuple[Config, VesselProfile]:
    """The config of one run; the wave filter is tuned to the sea the vessel meets (all laws alike)."""
    profile = load_vessel(REPO / "config" / "vessels" / f"{vessel}.toml")
    data: dict[str, Any] = {"vessel": vessel, "sim": {**spec.sim, "seed": seed, "engage_time_s": spec.engage_s},
                            "lags": dict(spec.lags)}
    config = parse_config(data)
    waves = SimulatedVessel(assemble.sim_params(config, profile), seed=seed).wave_encounter_frequency
    data["estimator"] = {"wave_frequency_rad_s": min(max(waves, 0.06), 5.0)}
    return parse_config(data), profile


def run_one(job: tuple[str, str, str, int]) -> dict[str, Any]:
    vessel, scenario, controller, seed = job
    spec = next(s for s in SCENARIOS if s.name == scenario)
    config, profile = scenario_config(vessel, spec, seed)
    result = simulation.run(simulation.SimRun(config, profile, law=controller,
                                              controller_factory=controller_factory(controller)))
    summary = {key: result.summary.get(key) for key in METRICS}
    return {"vessel": vessel, "scenario": scenario, "controller": controller, "seed": seed, **summary}


def _mean(values: list[float | None]) -> float | None:
    finite = [v for v in values if v is not None and math.isfinite(v)]
    return float(np.mean(finite)) if finite and len(finite) == len(values) else None


def aggregate(runs: list[dict[str, Any]]) -> dict[str, dict[str, dict[str, Any]]]:
    """{"vessel/scenario": {controller: mean metrics over seeds, plus J / J_LQG}}."""
    cells: dict[str, dict[str, dict[str, Any]]] = {}
    for run in runs:
        cell = cells.setdefault(f"{run['vessel']}/{run['scenario']}", {})
        cell.setdefault(run["controller"], {"runs": []})["runs"].append(run)
    for cell in cells.values():
        for stats in cell.values():
            group = stats.pop("runs")
            for key in METRICS:
                stats[key] = _mean([r[key] for r in group])
            stats["seeds"] = len(group)
        bound = cell.get("lqg", {}).get("koyama_cost")
        for stats in cell.values():
            j = stats["koyama_cost"]
            stats["j_over_lqg"] = j / bound if j is not None and bound else None
    return cells


def target_check(cell_name: str, cell: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """Issue 8's targets for the second class in one vessel/scenario cell."""
    product = cell["second"]
    scenario = cell_name.split("/")[1]
    others = {name: s["koyama_cost"] for name, s in cell.items() if name not in ("second", "lqg")}
    j = product["koyama_cost"]
    checks: dict[str, Any] = {
        "j_within_10pct_of_lqg": product["j_over_lqg"] is not None and product["j_over_lqg"] <= LQG_RATIO_TARGET,
        "j_below_every_baseline": j is not None and all(v is None or j < v for v in others.values()),
        "travel_le_pypilot": (product["rudder_travel_deg_per_min"] or math.inf)
        <= (cell.get("pypilot_basic", {}).get("rudder_travel_deg_per_min") or math.inf),
    }
    if scenario in ("wind", "lags"):
        steady = product["steady_error_deg"]
        checks["zero_steady_error"] = steady is not None and abs(steady) <= STEADY_ERROR_TARGET
    if scenario.startswith("turn"):
        overshoot = product["course_change_overshoot_deg"]
        checks["overshoot_le_1deg"] = overshoot is not None and overshoot <= OVERSHOOT_TARGET
    checks["all"] = all(checks.values())
    return checks


def _fmt(value: float | None, digits: int = 3) -> str:
    return "–" if value is None else f"{value:.{digits}g}"


def print_table(console: Console, cells: dict[str, dict[str, dict[str, Any]]]) -> None:
    table = Table(title="Steering quality (mean over seeds; J = mean(α² + 0.1·δ²), deg²)")
    for column in ("cell", "controller", "J", "J/J_LQG", "rms α_lf °", "wave yaw °", "max |α| °",
                   "rms δ °", "travel °/min", "steady °", "overshoot °", "settle s"):
        table.add_column(column, justify="right" if column not in ("cell", "controller") else "left")
    for cell_name, cell in cells.items():
        for index, name in enumerate(c for c in CONTROLLERS if c in cell):
            s = cell[name]
            style = "bold" if name == "second" else ("dim" if name == "lqg" else None)
            table.add_row(cell_name if index == 0 else "", name, _fmt(s["koyama_cost"]),
                          _fmt(s["j_over_lqg"]), _fmt(s["rms_heading_error_deg"]), _fmt(s["rms_wave_yaw_deg"]),
                          _fmt(s["max_abs_heading_error_deg"]), _fmt(s["rms_rudder_deg"]),
                          _fmt(s["rudder_travel_deg_per_min"]), _fmt(s["steady_error_deg"], 2),
                          _fmt(s["course_change_overshoot_deg"], 2), _fmt(s["course_change_settle_s"]), style=style)
        table.add_section()
    console.print(table)


def write_chart(cells: dict[str, dict[str, dict[str, Any]]], path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = [c for c in CONTROLLERS if c != "lqg"]
    labels = list(cells)
    width = 0.8 / len(names)
    fig, ax = plt.subplots(figsize=(max(10.0, 0.55 * len(labels)), 5.5))
    x = np.arange(len(labels))
    for k, name in enumerate(names):
        ratios = [cells[c].get(name, {}).get("j_over_lqg") or np.nan for c in labels]
        ax.bar(x + (k - (len(names) - 1) / 2) * width, ratios, width, label=LABELS[name])
    ax.axhline(1.0, color="black", linewidth=0.8)
    ax.axhline(LQG_RATIO_TARGET, color="red", linestyle="--", linewidth=0.8, label="target 1.10 × LQG")
    ax.set_yscale("log")
    ax.set_ylabel("J / J_LQG (log)")
    ax.set_xticks(x, labels, rotation=60, ha="right", fontsize=8)
    ax.legend(fontsize=8, ncol=3)
    ax.set_title("Koyama cost relative to the LQG optimum, per vessel/scenario")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_markdown(cells: dict[str, Any], checks: dict[str, Any], meta: dict[str, Any], path: Path) -> None:
    lines = ["# Steering benchmark results", "",
             f"Generated by `python bench/steering.py{' --quick' if meta['quick'] else ''}` "
             f"({meta['runs']} runs, seeds {meta['seeds']}, {meta['wall_s']:.0f} s wall). "
             "J = mean(α² + 0.1·δ²) in deg² over the course-keeping samples; means over seeds. AUTO is "
             f"engaged {ENGAGE_TIME_S:g} s into each run, except `startup` (at the first estimate).", "",
             "![J relative to LQG](steering.png)", "",
             "| cell | controller | J | J/J_LQG | rms α_lf ° | max abs α ° | rms δ ° | travel °/min | steady ° | overshoot ° | settle s |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for cell_name, cell in cells.items():
        for name in (c for c in CONTROLLERS if c in cell):
            s = cell[name]
            lines.append(f"| {cell_name} | {LABELS[name]} | {_fmt(s['koyama_cost'])} | {_fmt(s['j_over_lqg'])} | "
                         f"{_fmt(s['rms_heading_error_deg'])} | {_fmt(s['max_abs_heading_error_deg'])} | "
                         f"{_fmt(s['rms_rudder_deg'])} | {_fmt(s['rudder_travel_deg_per_min'])} | "
                         f"{_fmt(s['steady_error_deg'], 2)} | {_fmt(s['course_change_overshoot_deg'], 2)} | "
                         f"{_fmt(s['course_change_settle_s'])} |")
    lines += ["", "## Issue 8 targets for the second class", "",
              "| cell | ≤ 1.10 × LQG | below every baseline | travel ≤ pypilot | steady ≤ 0.1° | overshoot ≤ 1° |",
              "|---|---|---|---|---|---|"]
    mark = {True: "yes", False: "**no**", None: "–"}
    for cell_name, check in checks.items():
        lines.append(f"| {cell_name} | {mark[check['j_within_10pct_of_lqg']]} | {mark[check['j_below_every_baseline']]} | "
                     f"{mark[check['travel_le_pypilot']]} | {mark[check.get('zero_steady_error')]} | "
                     f"{mark[check.get('overshoot_le_1deg')]} |")
    met = sum(c["all"] for c in checks.values())
    lines += ["", f"All targets met in {met} of {len(checks)} cells.", ""]
    path.write_text("\n".join(lines), encoding="utf-8")


def _subset(text: str, known: tuple[str, ...], kind: str, parser: argparse.ArgumentParser) -> tuple[str, ...]:
    names = tuple(name.strip() for name in text.split(",") if name.strip())
    unknown = [name for name in names if name not in known]
    if unknown or not names:
        parser.error(f"unknown {kind} {', '.join(unknown) or '(none given)'}; known: {', '.join(known)}")
    return names


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="mariner and fast boat, ss4/wind/turn30, 1 seed")
    parser.add_argument("--seeds", type=int, default=None, help="seeds per scenario (default 3, quick 1)")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", type=Path, default=RESULTS)
    parser.add_argument("--vessels", help=f"comma-separated subset of {','.join(VESSELS)}")
    parser.add_argument("--scenarios", help=f"comma-separated subset of {','.join(s.name for s in SCENARIOS)}")
    args = parser.parse_args()
    vessels, scenarios = QUICK if args.quick else (VESSELS, tuple(s.name for s in SCENARIOS))
    if args.vessels:
        vessels = _subset(args.vessels, VESSELS, "vessel", parser)
    if args.scenarios:
        scenarios = _subset(args.scenarios, tuple(s.name for s in SCENARIOS), "scenario", parser)
    seeds = list(range(1, (args.seeds or (1 if args.quick else 3)) + 1))
    jobs = [(v, s, c, seed) for v in vessels for s in scenarios for c in CONTROLLERS for seed in seeds]
    console = Console(width=170)
    started = time.perf_counter()
    with Pool(args.workers) as pool:
        runs = list(pool.imap_unordered(run_one, jobs, chunksize=2))
    runs.sort(key=lambda r: (vessels.index(r["vessel"]), scenarios.index(r["scenario"]),
                             list(CONTROLLERS).index(r["controller"]), r["seed"]))
    wall = time.perf_counter() - started
    cells = aggregate(runs)
    checks = {name: target_check(name, cell) for name, cell in cells.items()}
    print_table(console, cells)
    met = sum(c["all"] for c in checks.values())
    console.print(f"second class meets every issue-8 target in {met} of {len(checks)} cells; "
                  f"{len(runs)} runs in {wall:.0f} s")
    args.out.mkdir(parents=True, exist_ok=True)
    tunings = {}
    for vessel in vessels:
        config, profile = scenario_config(vessel, SCENARIOS[1], 1)
        tunings[vessel] = {"omega_rad_s": tuning_for(config, profile).omega,
                           "second": assemble.gains(config, profile, "second").__repr__(),
                           "second_rate_filter_s": assemble.rate_filter(config, profile),
                           **tuning_for(config, profile).describe()}
    meta = {"quick": args.quick, "seeds": seeds, "runs": len(runs), "wall_s": wall,
            "scenarios": {s.name: s.description for s in SCENARIOS if s.name in scenarios}}
    (args.out / "steering.json").write_text(json.dumps(
        {"meta": meta, "tunings_ss4": tunings, "cells": cells, "targets": checks, "runs": runs}, indent=1),
        encoding="utf-8")
    write_chart(cells, args.out / "steering.png")
    write_markdown(cells, checks, meta, args.out / "steering.md")
    console.print(f"wrote {args.out / 'steering.json'}, steering.png, steering.md")


if __name__ == "__main__":
    main()
