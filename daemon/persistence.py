"""Learned values that survive restarts, written atomically (temp file, fsync, rename).

Only what the autopilot learned about the vessel and its sensors is kept (e.g. the rate-gyro
bias); the mode and the set heading never are: the daemon starts in STANDBY after any restart.
"""

from __future__ import annotations

import json
import logging
import math
import os
import tempfile
from pathlib import Path
from typing import Any

log = logging.getLogger(__name__)

STATE_FILE = "learned.json"
VERSION = 1


def save_learned(state_dir: Path, values: dict[str, float]) -> None:
    """Replace the learned values; a crash leaves either the old file or the new one, never half."""
    state_dir.mkdir(parents=True, exist_ok=True)
    payload = {"version": VERSION, "values": {k: v for k, v in values.items() if math.isfinite(v)}}
    _write_atomically(state_dir / STATE_FILE, payload)


def _write_atomically(path: Path, payload: dict[str, Any]) -> None:
    """Temp file, fsync, rename, fsync of the directory: the old file or the new one, never half."""
    fd, temp = tempfile.mkstemp(prefix=f".{path.stem}.", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as handle:
            json.dump(payload, handle, indent=2)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(temp, path)
    except BaseException:
        Path(temp).unlink(missing_ok=True)
        raise
    directory = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(directory)  # the rename itself must reach the disk
    finally:
        os.close(directory)


# What a learned value may be and still be believed (rad/s): a rate gyro's bias is a fraction of a
# degree per second; 0.5 rad/s (29°/s) in the file would have the estimator see a turn that is not there.
PLAUSIBLE = {"gyro_bias": 0.1}


def load_learned(state_dir: Path) -> dict[str, float]:
    """The learned values, or {} when there are none or the file is unusable (logged, not fatal).

    A start-up must never fail on this file: whatever is in it (a flipped bit, a hand edit) is
    either a plausible number or left out with a warning naming the file."""
    path = state_dir / STATE_FILE
    try:
        data: Any = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        return {}
    # ValueError: bad JSON, bad UTF-8, an integer of more than 4300 digits; RecursionError: [[[[...
    except (OSError, ValueError, RecursionError) as err:
        log.warning("%s: cannot read learned values (%s); starting without them", path, err)
        return {}
    if not isinstance(data, dict) or data.get("version") != VERSION or not isinstance(data.get("values"), dict):
        log.warning("%s: not a version-%d learned-values file; starting without them", path, VERSION)
        return {}
    learned: dict[str, float] = {}
    for key, raw in data["values"].items():
        value = _number(raw)
        limit = PLAUSIBLE.get(key, math.inf)
        if value is None or not abs(value) <= limit:
            shown = json.dumps(raw)
            shown = shown if len(shown) <= 40 else f"{shown[:37]}... ({len(shown)} characters)"
            log.warning("%s: learned %s = %s is %s; starting without it", path, key, shown,
                        "not a finite number" if value is None else f"implausible (|value| > {limit:g})")
            continue
        learned[key] = value
    return learned


def _number(raw: Any) -> float | None:
    """A finite float from JSON, or None: not true/false (a bool is an int in Python), not an
    integer too large for a float, not NaN or infinity."""
    if isinstance(raw, bool) or not isinstance(raw, (int, float)):
        return None
    try:
        value = float(raw)
    except OverflowError:
        return None
    return value if math.isfinite(value) else None


# --- the run marker: did the last run end cleanly? --------------------------------------------
RUN_FILE = "running.json"


def mark_running(state_dir: Path, started: str, fault: str | None = None) -> None:
    """Note that a run is under way (and, with `fault`, what ended it); `clear_running` at a clean stop.

    A marker found at the next start says the run before it did not stop cleanly: an internal
    fault (named), a kill (the systemd watchdog, SIGKILL) or a power loss."""
    state_dir.mkdir(parents=True, exist_ok=True)
    payload: dict[str, Any] = {"version": VERSION, "started": started}
    if fault is not None:
        payload["fault"] = fault
    _write_atomically(state_dir / RUN_FILE, payload)


def clear_running(state_dir: Path) -> None:
    """Remove the marker (a clean stop); the directory is fsynced, so a power loss just after
    does not bring it back."""
    path = state_dir / RUN_FILE
    if not path.exists():
        return
    path.unlink(missing_ok=True)
    directory = os.open(state_dir, os.O_RDONLY)
    try:
        os.fsync(directory)
    finally:
        os.close(directory)


def previous_run(state_dir: Path) -> str | None:
    """How the previous run ended, if not cleanly (a sentence for the alarm), else None."""
    path = state_dir / RUN_FILE
    try:
        data: Any = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        return None
    except (OSError, ValueError, RecursionError) as err:
        return f"the previous run did not stop cleanly (its marker {path} is unreadable: {err})"
    if not isinstance(data, dict):
        return f"the previous run did not stop cleanly (its marker {path} is not a record)"
    started = data.get("started") if isinstance(data.get("started"), str) else "an unknown time"
    fault = data.get("fault")
    if isinstance(fault, str) and fault:
        return f"the previous run (started {started[:40]}) ended on an internal fault: {fault[:300]}"
    return (f"the previous run (started {started[:40]}) did not stop cleanly "
            "(killed, the systemd watchdog, or a power loss)")
