"""`minorsky` command line: sim, check.

Exit codes: 0 done; 1 the check or the run failed; 2 bad input (config, vessel, plant, options).
"""

from __future__ import annotations

import argparse
import importlib
import json
import logging
import math
import sys
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn
from rich.table import Table

from minorsky.daemon import assemble
from minorsky.daemon.controller import FirstClassController, SecondClassController
from minorsky.daemon.emulate import add_parser as add_emulate
from minorsky.daemon.recording import RecordingError
from minorsky.daemon.config import (
    Config,
    ConfigError,
    VesselProfile,
    find_config,
    load_config,
    load_vessel,
    parse_config,
    vessel_path,
)
from minorsky.daemon.stability import (
    HurwitzMargins,
    UnstableGainsError,
    check_gains_or_raise,
    first_class_margins,
    second_class_margins,
)

log = logging.getLogger("minorsky")

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2

# Sub-commands living beside their subject: `watch` and Zenoh `ctl` (daemon/telemetry/cli.py),
# `replay` and `plot` of recordings (daemon/replay_cli.py).
EXTRA_COMMANDS = ("minorsky.daemon.telemetry.cli", "minorsky.daemon.replay_cli")


def _load(args: argparse.Namespace, overrides: dict[str, Any] | None = None) -> tuple[Path, Config, VesselProfile]:
    path = find_config(args.config)
    config = load_config(path)
    if overrides:
        # Re-validate with the overrides so a command-line value obeys the same ranges as the file.
        data = config.model_dump()
        data["sim"].update(overrides)
        config = parse_config(data, f"{path} (with command-line options)")
    if getattr(args, "vessel", None):
        given = args.vessel
        profile_path = Path(given) if ("/" in given or given.endswith(".toml")) else path.parent / "vessels" / f"{given}.toml"
    else:
        profile_path = vessel_path(config, path)
    return path, config, load_vessel(profile_path)


def output_problem(path: Path) -> str | None:
    """Why `path` cannot be written, or None. Asked before a run so that an output that cannot be
    written is said at once, not after the run (whose result would be lost). Opened for append, so
    an existing file is left as it is; a file this created is removed again."""
    existed = path.exists()
    try:
        with open(path, "ab"):
            pass
    except OSError as err:
        return err.strerror or str(err)
    if not existed:
        path.unlink(missing_ok=True)
    return None


def _unwritable(command: str, outputs: list[str | None]) -> bool:
    """Print "cannot write PATH: reason" for the first output that cannot be written."""
    for given in outputs:
        if given is not None and (reason := output_problem(Path(given))) is not None:
            print(f"minorsky {command}: cannot write {given}: {reason}", file=sys.stderr)
            return True
    return False


def _margins_table(title: str, margins: HurwitzMargins) -> Table:
    table = Table(title=title)
    table.add_column("condition")
    table.add_column("expression")
    table.add_column("value", justify="right")
    table.add_column("holds")
    for condition in margins.conditions:
        table.add_row(condition.name, condition.expression, f"{condition.value:.6g}",
                      "[green]yes[/green]" if condition.satisfied else "[red]NO[/red]")
    return table


def _build_as_run(args: argparse.Namespace, path: Path, config: Config, profile: VesselProfile, law: str,
                  flown: SecondClassController | FirstClassController) -> None:
    """Build everything `run` builds (estimator, course reference, reading mapper, loop), so that
    `check` cannot call valid a file the daemon refuses. Raises ConfigError; a stability failure is
    left to the margin tables."""
    if args.vessel is None and law == config.control.law:
        from minorsky.daemon.runtime import build  # what `run` and a SIGHUP reload build, from the file itself

        try:
            build(path)
        except UnstableGainsError:
            pass  # the tables below show which condition fails
        return
    # --vessel or --controller: not what `run` flies, so build the same parts from what was given.
    from minorsky.daemon.closed_loop import ClosedLoop

    ClosedLoop(estimator=assemble.estimator(config, profile),
               controller=flown,
               reference=assemble.course_reference(config, profile),
               feedforward=assemble.feedforward(profile),
               mapper=assemble.reading_mapper(config),
               steering=profile.rudder.steering)


def cmd_check(args: argparse.Namespace) -> int:
    path, config, profile = _load(args)
    console = Console()
    law = args.controller or config.control.law
    A, B = assemble.minorsky_form(profile)
    flown = assemble.controller(config, profile, law)
    _build_as_run(args, path, config, profile, law, flown)
    gains = flown.gains   # what is flown: designed gains carry p += n·T2
    lags = assemble.lags(config)
    console.print(f"[bold]{path}[/bold]: valid. Vessel: {profile.vessel.name} "
                  f"(A = T/K = {A:.4g} s², B = n1/K = {B:.4g} s); {law} class.")
    if config.control.gains:
        source = "config [control.gains]"
    elif law == "second" and config.control.design == "lqr":
        source = f"LQR of Koyama's cost on the Nomoto model, λ = {config.control.rudder_weight}"
    else:
        source = "pole placement on the Nomoto model"
    if config.control.gains is None and config.lags.rate_s > 0.0:
        source += f", p + n·T2 for the {config.lags.rate_s:g} s rate lag"
    console.print(f"Gains ({source}): m = {gains.m:.6g}, n = {gains.n:.6g}, p = {gains.p:.6g}")
    if law == "first":
        tables = [("First class (no lags)", first_class_margins(A, B, gains))]
    else:
        tables = [
            ("Second class, no lags", second_class_margins(A, B, gains)),
            (f"Second class, lags T1 = {lags.heading} s, T2 = {lags.rate} s, T3 = {lags.accel} s",
             second_class_margins(A, B, gains, lags)),
        ]
        tau = assemble.rate_filter(config, profile)
        if tau > 0.0:  # the filter adds a lag on the rudder: the loop the daemon flies is the quartic
            fade = config.control.rate_filter_fade_in_s
            title = f"Second class, lags as above, rate filter τ = {tau:.4g} s"
            if fade > 0.0:  # both ends of the fade-in hold, so every τ between does (stability.check_gains_or_raise)
                title += f" (fading in over {fade:g} s after an engage, from the loop above)"
            tables.append((title, second_class_margins(A, B, gains, lags, tau)))
        filters = flown.error_filters   # as flown: shortened for the configured lags if they need it
        if filters != (0.0, 0.0):  # low-passes on α and α' (a quick hull): the loop the daemon flies is the quintic
            fade = config.control.rate_filter_fade_in_s
            title = f"Second class, lags as above, error filters τ_α = {filters[0]:.4g} s, τ_r = {filters[1]:.4g} s"
            if fade > 0.0:  # checked along the fade-in too (stability.check_gains_or_raise)
                title += f" (fading in over {fade:g} s after an engage)"
            tables.append((title, second_class_margins(A, B, gains, lags, 0.0, filters)))
    failed = False
    for title, margins in tables:
        console.print(_margins_table(title, margins))
        failed |= not margins.stable
    schedule = getattr(flown, "schedule", None)
    if schedule is not None and not failed:
        wanted = int(math.floor((config.control.sea_state_max_factor - 1.0) / assemble.SEA_STATE_STEP + 1e-9))
        longer = schedule.factors[schedule.design_level + 1:]
        levels = ", ".join(f"{f:g}" for f in longer) or "none"
        console.print(f"Sea-state schedule: above a wave-model RMS yaw of {math.degrees(schedule.reference):g}°, "
                      f"rate horizon × {levels} (each gain set checked with the lags, the filter and its fade-in)")
        if schedule.calm_below is not None:
            console.print(f"Sea-state schedule: calm water (wave-model RMS yaw ≤ {math.degrees(schedule.calm_below):.3g}°), "
                          f"rate horizon × {schedule.factors[0]:g}, checked likewise")
        if len(longer) < wanted:
            console.print(f"[yellow]Sea-state schedule: {wanted - len(longer)} longer horizon(s) up to "
                          f"× {config.control.sea_state_max_factor:g} left out: they fail a stability condition.[/yellow]")
    if failed:
        console.print("[red]Unstable: the autopilot refuses to engage with these gains.[/red]")
        return EXIT_FAILED
    console.print("[green]All stability conditions hold.[/green]")
    return EXIT_OK


def _summary_table(summary: dict[str, Any]) -> Table:
    where = f"sea state {summary['sea_state']}" if summary["plant"] == simulation_plant_name() else summary["plant"]
    table = Table(title=f"{summary['vessel']}, {where}, {summary['controller']} class, seed {summary['seed']}")
    table.add_column("metric")
    table.add_column("value", justify="right")
    rows = [
        ("RMS heading error, low-frequency (°)", "rms_heading_error_deg"),
        ("RMS wave-frequency yaw (°)", "rms_wave_yaw_deg"),
        ("max |α| (°)", "max_abs_heading_error_deg"),
        ("RMS rudder (°)", "rms_rudder_deg"),
        ("rudder travel (°/min)", "rudder_travel_deg_per_min"),
        ("Koyama cost J = mean(α² + 0.1·δ²) (deg²)", "koyama_cost"),
        ("steady error after the wind step (°)", "steady_error_deg"),
        ("course-change overshoot (°)", "course_change_overshoot_deg"),
        ("course-change settling time (s)", "course_change_settle_s"),
        ("simulated seconds per wall second", "realtime_factor"),
    ]
    for label, key in rows:
        value = summary.get(key)
        table.add_row(label, "—" if value is None else f"{value:.3f}")
    return table


def simulation_plant_name() -> str:
    from minorsky.daemon.simulation import BUILT_IN_PLANT

    return BUILT_IN_PLANT


def cmd_sim(args: argparse.Namespace) -> int:
    from minorsky.daemon import simulation  # the sim pulls numpy-heavy modules; keep `check` light

    overrides = {key: value for key, value in
                 (("sea_state", args.sea_state), ("duration_s", args.duration), ("seed", args.seed)) if value is not None}
    if args.plant and not args.vessel:
        print("minorsky sim: --plant has no vessel profile to tune the controller from; "
              "give --vessel FILE (system identification does not exist yet)", file=sys.stderr)
        return EXIT_BAD_INPUT
    _, config, profile = _load(args, overrides)
    if _unwritable("sim", [args.summary, args.plot]):
        return EXIT_BAD_INPUT
    spec = simulation.SimRun(config=config, profile=profile, law=args.controller or config.control.law,
                             plant_file=Path(args.plant) if args.plant else None,
                             record=Path(args.record) if args.record else None)
    try:
        A, B = assemble.minorsky_form(profile)
        flown = assemble.controller(config, profile, spec.law)
        gains = flown.gains
        check_gains_or_raise(A, B, gains, assemble.lags(config), spec.law,
                             rate_filter=assemble.rate_filter(config, profile) if spec.law == "second" else 0.0,
                             fade_in=spec.law == "second" and config.control.rate_filter_fade_in_s > 0.0,
                             error_filters=getattr(flown, "error_filters", (0.0, 0.0)))
    except UnstableGainsError as err:
        print(f"minorsky sim: refusing to engage: {err}", file=sys.stderr)
        return EXIT_FAILED
    console = Console(stderr=True)
    try:
        if args.no_progress:
            result = simulation.run(spec)
        else:
            with Progress(TextColumn("simulating"), BarColumn(), TextColumn("{task.completed:.0f}/{task.total:.0f} s"),
                          TimeRemainingColumn(), console=console, transient=True) as bar:
                task = bar.add_task("sim", total=config.sim.duration_s)
                result = simulation.run(spec, progress=lambda t: bar.update(task, completed=t))
    except (simulation.PlantError, RecordingError) as err:
        print(f"minorsky sim: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    Console().print(_summary_table(result.summary))
    written = EXIT_OK
    if args.summary:
        try:
            Path(args.summary).write_text(json.dumps(_json_safe(result.summary), indent=2) + "\n", encoding="utf-8")
        except OSError as err:  # writable before the run, not now (a full disk): the table above has it
            print(f"minorsky sim: cannot write {args.summary}: {err.strerror or err}", file=sys.stderr)
            written = EXIT_BAD_INPUT
    if args.plot:
        from minorsky.daemon.plot import plot_run

        try:
            plot_run(result.trace, Path(args.plot), title=f"{profile.vessel.name}, sea state {config.sim.sea_state}")
        except OSError as err:
            print(f"minorsky sim: cannot write {args.plot}: {err.strerror or err}", file=sys.stderr)
            written = EXIT_BAD_INPUT
    return written


def cmd_run(args: argparse.Namespace) -> int:
    from minorsky.daemon.runtime import Daemon

    path = find_config(args.config)
    return Daemon(path, duration=args.duration).run()


def cmd_ctl(args: argparse.Namespace) -> int:
    from minorsky.daemon.commands import send_command

    if (args.socket is None) == (args.zenoh is None):
        print("minorsky ctl: give one of --socket PATH (this computer) or --zenoh ENDPOINT (over Zenoh)", file=sys.stderr)
        return EXIT_BAD_INPUT
    values = args.value or []
    request: dict[str, Any] = {"command": args.action.replace("-", "_")}
    if args.action in ("heading", "adjust", "follow-up", "track"):
        if len(values) != 1:
            print(f"minorsky ctl: {args.action} needs one value in degrees", file=sys.stderr)
            return EXIT_BAD_INPUT
        try:
            value = float(values[0])
        except ValueError:
            print(f"minorsky ctl: {values[0]!r} is not a number of degrees", file=sys.stderr)
            return EXIT_BAD_INPUT
        key = {"follow-up": "rudder_degrees", "track": "bearing_degrees"}.get(args.action, "degrees")
        request[key] = value
    elif args.action == "jog":
        request["side"] = values[0] if values else None
    elif args.action == "mode":
        mode = values[0].replace("-", "_") if values else ""
        argument = {"track": "bearing_degrees", "follow_up": "rudder_degrees"}.get(mode)
        try:
            if len(values) != (2 if argument else 1):
                raise ValueError
            request = {"command": "mode", "mode": mode} | ({argument: float(values[1])} if argument else {})
        except ValueError:
            print("minorsky ctl: mode takes standby | auto | track BEARING | follow-up RUDDER", file=sys.stderr)
            return EXIT_BAD_INPUT
        if args.socket is not None:  # the local socket speaks the helm's own commands
            helm_name = {"standby": "standby", "auto": "engage"}.get(mode, mode)
            request = {"command": helm_name} | ({argument: request[argument]} if argument else {})
    elif args.action == "gains":
        try:
            pairs = [value.split("=", 1) for value in values]
            request.update({key.strip(): float(number) for key, number in pairs})
        except ValueError:
            print(f"minorsky ctl: gains takes m=VALUE n=VALUE p=VALUE (any of them), not {' '.join(values)!r}",
                  file=sys.stderr)
            return EXIT_BAD_INPUT
        if not values or set(request) - {"command", "m", "n", "p"}:
            print("minorsky ctl: gains takes m=VALUE n=VALUE p=VALUE (any of them)", file=sys.stderr)
            return EXIT_BAD_INPUT
    if args.zenoh is not None:
        import zenoh

        from minorsky.daemon.telemetry.cli import zenoh_command

        try:
            reply = zenoh_command(args, request)
        except (ValueError, OSError) as err:
            print(f"minorsky ctl: {err}", file=sys.stderr)
            return EXIT_BAD_INPUT
        except zenoh.ZError as err:
            print(f"minorsky ctl: cannot reach the daemon over Zenoh at {args.zenoh}: {err}", file=sys.stderr)
            return EXIT_FAILED
    else:
        try:
            reply = send_command(Path(args.socket), request)
        except OSError as err:
            print(f"minorsky ctl: cannot reach the daemon at {args.socket}: {err}", file=sys.stderr)
            return EXIT_FAILED
    try:
        print(json.dumps(reply, indent=2))
    except BrokenPipeError:  # `minorsky ctl status | head`: the reader left, the command still ran
        pass
    return EXIT_OK if reply.get("ok") else EXIT_FAILED


def _json_safe(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {key: _json_safe(item) for key, item in value.items()}
    return value


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="minorsky", description="Autopilot for ships and boats (Minorsky, 1922).")
    parser.add_argument("-v", "--verbose", action="store_true", help="log at INFO level")
    commands = parser.add_subparsers(dest="command", required=True)

    sim = commands.add_parser("sim", help="closed loop on the simulated vessel, faster than real time")
    sim.add_argument("--config", help="config file (default: config/default.toml)")
    sim.add_argument("--vessel", help="vessel profile file (or a name in vessels/ beside the config)")
    sim.add_argument("--plant", help="a Python file defining make_plant(seed) (DESIGN.md's plant protocol)")
    sim.add_argument("--sea-state", type=int, help="WMO sea state 0–7")
    sim.add_argument("--duration", type=float, help="simulated seconds")
    sim.add_argument("--seed", type=int, help="seed of every random stream")
    sim.add_argument("--controller", choices=("second", "first"), help="Minorsky's class of control")
    sim.add_argument("--summary", metavar="FILE.json", help="write the run summary as JSON")
    sim.add_argument("--plot", metavar="FILE.png", help="plot heading, set heading, rudder, α', α''")
    sim.add_argument("--record", metavar="FILE.mcap",
                     help="record readings, state, commands and the truth (MCAP; minorsky replay/plot read it)")
    sim.add_argument("--no-progress", action="store_true", help="no progress bar")
    sim.set_defaults(handler=cmd_sim)

    run = commands.add_parser("run", help="the daemon (systemd Type=notify); starts in STANDBY")
    run.add_argument("--config", help="config file (default: config/default.toml, then /etc/minorsky/minorsky.toml)")
    run.add_argument("--duration", type=float, help="stop after this many seconds (demos and tests)")
    run.set_defaults(handler=cmd_run)

    ctl = commands.add_parser("ctl", help="command a running daemon over its local socket or over Zenoh")
    ctl.add_argument("--socket", help="the daemon's [daemon] control_socket")
    ctl.add_argument("--zenoh", metavar="ENDPOINT", help="over Zenoh instead, e.g. tcp/127.0.0.1:7447")
    from minorsky.daemon.telemetry.cli import add_login_arguments

    add_login_arguments(ctl)  # --vessel, --user, --password-file, --secret-file (Zenoh only)
    ctl.add_argument("action", choices=("status", "engage", "standby", "heading", "adjust", "track", "follow-up", "jog",
                                        "mode", "gains"))
    ctl.add_argument("value", nargs="*",
                     help="degrees (heading, adjust ±, track bearing, follow-up rudder), port/starboard (jog), "
                          "standby|auto|track B|follow-up R (mode), m= n= p= (gains)")
    ctl.set_defaults(handler=cmd_ctl)

    add_emulate(commands)  # minorsky emulate gyrocompass|compass|rate-gyro|radio-compass|rudder-sensor|...
    for module_name in EXTRA_COMMANDS:  # each module adds its own sub-commands with add_parser(commands)
        importlib.import_module(module_name).add_parser(commands)

    check = commands.add_parser("check", help="validate the config and print the stability conditions")
    check.add_argument("--config", help="config file (default: config/default.toml)")
    check.add_argument("--vessel", help="vessel profile file (or a name in vessels/ beside the config)")
    check.add_argument("--controller", choices=("second", "first"), help="Minorsky's class of control")
    check.set_defaults(handler=cmd_check)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    # The daemon logs its status lines at INFO (to the journal); the other commands stay quiet.
    logging.basicConfig(level=logging.INFO if args.verbose or args.command == "run" else logging.WARNING,
                        format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    try:
        return args.handler(args)
    except ConfigError as err:
        print(f"minorsky {args.command}: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except UnstableGainsError as err:
        print(f"minorsky {args.command}: the gain design fails the stability conditions: {err}", file=sys.stderr)
        return EXIT_FAILED


if __name__ == "__main__":
    sys.exit(main())
