"""`minorsky replay FILE.mcap [--config OTHER.toml]` and `minorsky plot FILE.mcap --out FILE.png`.

FILE may be one recording file or a directory of rotated files (`/var/lib/minorsky/log`).
Exit codes: 0 reproduced (or, with --config or from mid-run, compared); 1 the replay does not
reproduce the recording; 2 bad input (no such file, not a minorsky recording, an unknown format,
several runs and no --run, a reload in the selection, a selection over the bound, an unwritable --out,
no state messages to check against).
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import sys
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.table import Table

log = logging.getLogger(__name__)

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2

_FIGURES = (
    ("RMS heading error α (°)", "rms_heading_error_deg"),
    ("rudder travel (°/min)", "rudder_travel_deg_per_min"),
    ("RMS rudder rate order (°/s)", "rms_order_rate_deg_s"),
    ("RMS rudder angle order (°)", "rms_order_angle_deg"),
    ("engaged ticks", "engaged_ticks"),
)


def _figure(value: float | None) -> str:
    return "—" if value is None or not math.isfinite(value) else f"{value:.4g}"


def _selection(args: argparse.Namespace) -> Any:
    from minorsky.daemon.replay import Selection

    return Selection(start=args.start, end=args.end, run=args.run, force=args.force)


def _incomplete(recording: Any) -> list[str]:
    """What the recording lacks, in words (empty: nothing known to be missing)."""
    notes = [f"{file.name} holds nothing: it ends before its header (cut by a crash as it was started), skipped"
             if file in recording.headerless else
             f"{file.name} ends short of its footer (cut by a crash, or still being written)"
             for file in recording.truncated]
    if recording.missing_ticks:
        notes.append(f"{recording.missing_ticks} ticks of the run are missing (dropped or lost)")
    if not recording.from_start:
        notes.append(f"the selection starts at t = {recording.ticks[0].time:.3f} s, not at the run's first tick: "
                     "the estimator starts cold, so the states need not match")
    return notes


def _unwritable(command: str, out: str | None) -> bool:
    """Said before the recording is loaded and replayed, which may take minutes."""
    from minorsky.daemon.cli import output_problem

    if out is None or (reason := output_problem(Path(out))) is None:
        return False
    print(f"minorsky {command}: cannot write {out}: {reason}", file=sys.stderr)
    return True


def cmd_replay(args: argparse.Namespace) -> int:
    from minorsky.daemon.recording import code_digest
    from minorsky.daemon.replay import ReplayError, compare, load_recording, replay

    if _unwritable("replay", args.out):
        return EXIT_BAD_INPUT
    try:
        recording = load_recording(Path(args.file), _selection(args))
    except ReplayError as err:
        print(f"minorsky replay: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    other = Path(args.config) if args.config else None
    result = replay(recording, other)
    comparison = compare(recording.states, result.states)
    if args.out:
        error = _write_states(Path(args.out), recording, result.states)
        if error is not None:
            print(f"minorsky replay: {error}", file=sys.stderr)
            return EXIT_BAD_INPUT
    code_matches = recording.setup.code == code_digest() if recording.setup.code else None
    reproduced = comparison.exact and result.command_mismatches == 0
    # With another config, or from the middle of a run, a difference is the answer, not a failure.
    comparing = other is not None or not recording.from_start
    # Without a `state` channel (filtered out, say) there is nothing to check: not "0 states differ".
    stateless = not recording.states
    notes = _incomplete(recording)
    if args.json:
        print(json.dumps({"ticks": len(recording.ticks), "compared": comparison.compared,
                          "identical": comparison.identical, "exact": comparison.exact,
                          "first_difference": comparison.first_difference,
                          "max_order_difference": None if math.isinf(comparison.max_order_difference)
                          else comparison.max_order_difference,
                          "command_mismatches": result.command_mismatches, "run": recording.setup.run,
                          "code_matches": code_matches, "from_start": recording.from_start,
                          "truncated_files": [str(f) for f in recording.truncated],
                          "headerless_files": [str(f) for f in recording.headerless],
                          "missing_ticks": recording.missing_ticks, "recorded_states": len(recording.states),
                          "recorded": comparison.recorded, "replayed": comparison.replayed}))
        if comparing:
            return EXIT_OK
        return EXIT_BAD_INPUT if stateless else EXIT_OK if reproduced else EXIT_FAILED
    console = Console()
    console.print(f"{args.file}: {len(recording.ticks)} ticks replayed ({recording.setup.origin} recording, "
                  f"{recording.ticks[-1].time - recording.ticks[0].time:.1f} s); "
                  f"{comparison.compared} recorded states compared.")
    if code_matches is False:
        console.print(f"[yellow]Recorded by other code ({recording.setup.code}, this is {code_digest()}): "
                      "the replay need not reproduce it.[/yellow]")
    for note in notes:
        console.print(f"[yellow]Incomplete: {note}.[/yellow]")
    if stateless:
        console.print("[yellow]The recording holds no state messages (no `state` channel: filtered out?), "
                      + ("so its column of the table is empty.[/yellow]" if comparing
                         else "so there is nothing to check the replay against.[/yellow]"))
        if not comparing:
            return EXIT_BAD_INPUT
    if not comparing:
        if reproduced:
            console.print("[green]Reproduced bit for bit: every recorded estimate and order is identical"
                          + (" (in what the recording holds)" if notes else "") + ".[/green]")
            return EXIT_OK
        where = comparison.first_difference
        console.print(f"[red]Not reproduced: {comparison.compared - comparison.identical} states differ"
                      + (f", first at t = {where[0]:.3f} s in {where[1]}" if where else "")
                      + f"; {result.command_mismatches} commands answered differently.[/red]")
        return EXIT_FAILED
    title = (f"the recorded inputs under {other} (open loop: the recorded rudder)" if other is not None
             else "the recorded inputs from mid-run (cold start)")
    table = Table(title=title)
    table.add_column("figure")
    table.add_column("recorded", justify="right")
    table.add_column(str(other or "replayed"), justify="right")
    for label, key in _FIGURES:
        table.add_row(label, _figure(comparison.recorded[key]), _figure(comparison.replayed[key]))
    table.add_row("largest |order difference| (° or °/s)", "", _figure(math.degrees(comparison.max_order_difference)))
    table.add_row("states identical", "", f"{comparison.identical} / {comparison.compared}")
    console.print(table)
    return EXIT_OK


def _write_states(out: Path, recording: Any, states: list[dict[str, Any]]) -> str | None:
    """Every tick's replayed state (the daemon records it only now and then) for Foxglove; the error
    (naming the file), if any."""
    from minorsky.daemon.recorder import FlightRecorder
    from minorsky.daemon.recording import file_header, load_schema

    recorder = FlightRecorder(out.parent, single_file=out, block=True, flush_interval_s=10.0,
                              header=file_header(recording.setup))
    for topic in ("config", "state", "alarms", "mode"):
        recorder.register_topic(topic, load_schema(topic))
    for state in states:
        recorder.record("state", state["time"], state)
    for topic, messages in (("alarms", recording.alarms), ("mode", recording.modes)):
        for message in messages:
            recorder.record(topic, message["time"], message)
    recorder.close(timeout=60.0)
    if recorder.error is None and recorder.stats.written < recorder.stats.recorded:
        return f"cannot write {out}: the writer did not finish in 60 s"
    return recorder.error


def cmd_plot(args: argparse.Namespace) -> int:
    from minorsky.daemon.recording_plot import plot_recording
    from minorsky.daemon.replay import ReplayError, load_recording

    if _unwritable("plot", args.out):
        return EXIT_BAD_INPUT
    try:
        recording = load_recording(Path(args.file), _selection(args))
    except ReplayError as err:
        print(f"minorsky plot: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        plot_recording(recording, Path(args.out), title=args.title or Path(args.file).name)
    except OSError as err:  # writable when asked above, not now (a full disk)
        print(f"minorsky plot: cannot write {args.out}: {err.strerror or err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    return EXIT_OK


def add_parser(commands: Any) -> None:
    """Add this module's sub-commands to `minorsky`."""
    replay = commands.add_parser("replay", help="replay a flight recording through the estimator and controller")
    replay.add_argument("file", metavar="FILE.mcap", help="a recording, or a directory of rotated recordings")
    replay.add_argument("--config", help="replay under this config instead of the recorded one, and compare")
    replay.add_argument("--json", action="store_true", help="print the comparison as one JSON object instead")
    replay.add_argument("--out", metavar="STATES.mcap", help="write every tick's replayed state (for Foxglove)")
    _add_selection(replay)
    replay.set_defaults(handler=cmd_replay)

    plot = commands.add_parser("plot", help="plot a flight recording: heading, set heading, rudder, alarms")
    plot.add_argument("file", metavar="FILE.mcap", help="a recording, or a directory of rotated recordings")
    plot.add_argument("--out", required=True, metavar="FILE.png", help="the picture to write")
    plot.add_argument("--title", help="title (default: the file name)")
    _add_selection(plot)
    plot.set_defaults(handler=cmd_plot)


def _add_selection(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--run", metavar="ID", help="the run to load from a directory holding several (listed if so)")
    parser.add_argument("--from", dest="start", type=float, metavar="S",
                        help="first tick time to load (daemon time, s)")
    parser.add_argument("--to", dest="end", type=float, metavar="S", help="last tick time to load (daemon time, s)")
    parser.add_argument("--force", action="store_true",
                        help="load a selection longer than 6 h (replay_load.MAX_SELECTION_S; it is held in memory)")
