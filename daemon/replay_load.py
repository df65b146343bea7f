"""Loading a flight recording for `minorsky replay` and `minorsky plot`: one run, one config, a
selection in daemon time, and what is missing from it (see docs/recording.md, "Replay").

A directory of rotated files may hold several runs (each daemon start has its own run id and its
tick times restart at 0): more than one is refused unless one is chosen. A SIGHUP reload inside
the selection is refused: replay runs one config. Replay holds the selection in memory (~5 kB a
tick), so a selection longer than `MAX_SELECTION_S` is refused unless forced.
"""

from __future__ import annotations

import json
import logging
import struct
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path
from typing import Any

from mcap.exceptions import McapError
from zstandard import ZstdError

from minorsky.daemon.recorder import FILE_GLOB, _name_key
from minorsky.daemon.recording import RecordedSetup, load_schema
from minorsky.daemon.recording_file import ReadStatus, read_header, read_messages
from minorsky.daemon.recording_readings import DecodedTick, decode_batch

log = logging.getLogger(__name__)

MAX_SELECTION_S = 6 * 3600.0  # ~2 GB of replay at 20 Hz; longer only with --force
# What a damaged or foreign file raises while read and decoded (lz4.frame raises RuntimeError).
_BAD_FILE_ERRORS = (McapError, ZstdError, json.JSONDecodeError, UnicodeDecodeError, KeyError, IndexError,
                    TypeError, ValueError, AttributeError, EOFError, struct.error, RuntimeError)


class ReplayError(Exception):
    """A recording that cannot be replayed (unreadable, no config in it, no ticks, several runs, ...)."""


@dataclass(frozen=True, slots=True)
class Selection:
    """Which part of a recording to load: daemon times (s, inclusive) and a run id."""

    start: float | None = None   # --from
    end: float | None = None     # --to
    run: str | None = None       # --run
    force: bool = False          # --force: longer than MAX_SELECTION_S

    def holds(self, time: float) -> bool:
        return (self.start is None or time >= self.start) and (self.end is None or time <= self.end)


@dataclass(slots=True)
class Recording:
    setup: RecordedSetup
    ticks: list[DecodedTick]
    commands: dict[float, list[dict[str, Any]]]   # tick time → the commands run before that tick
    states: list[dict[str, Any]]
    alarms: list[dict[str, Any]]
    truth: list[dict[str, Any]]
    modes: list[dict[str, Any]]
    truncated: list[Path] = field(default_factory=list)  # files that end short of their footer
    missing_ticks: int = 0      # ticks of the run inside the selection the recording does not hold
    from_start: bool = True     # the selection starts at the run's first tick (else replay starts cold)
    headerless: list[Path] = field(default_factory=list)  # files cut before their header: skipped (also truncated)


def recording_files(path: Path) -> list[Path]:
    """One file, or every recorder file (`minorsky-*.mcap`) of a directory (a rotated recording) in
    recording order; other .mcap files there (a `replay --out`, another tool's) are not part of it."""
    if path.is_dir():
        files = sorted(path.glob(FILE_GLOB), key=_name_key)
        if not files:
            others = " (other .mcap files there: give one of them as FILE)" if any(path.glob("*.mcap")) else ""
            raise ReplayError(f"{path}: no {FILE_GLOB} recording files in this directory{others}")
        return files
    if not path.is_file():
        raise ReplayError(f"{path}: no such file")
    return [path]


@cache
def _schema_versions() -> dict[str, int]:
    return {topic: load_schema(topic)["properties"]["schema_version"]["const"]
            for topic in ("state", "readings", "commands", "mode", "alarms", "truth", "config")}


def _bad(file: Path, err: BaseException) -> ReplayError:
    return ReplayError(f"{file}: not a readable minorsky recording ({type(err).__name__}: {err})")


def _runs(files: list[Path]) -> tuple[dict[str, list[Path]], list[Path]]:
    """The files by run id, and the files cut before their header was complete (a crash right after
    the file was opened): they hold nothing to replay, and no run id to count as a run of their own."""
    runs: dict[str, list[Path]] = {}
    headerless: list[Path] = []
    for file in files:
        try:
            header = read_header(file)
        except _BAD_FILE_ERRORS as err:
            raise _bad(file, err) from None
        if "minorsky" not in header.metadata and _cut_short(file):
            log.info("%s: cut before its header (a crash as the file was started): skipped", file)
            headerless.append(file)
            continue
        runs.setdefault(header.metadata.get("minorsky", {}).get("run", ""), []).append(file)
    return runs, headerless


def _cut_short(file: Path) -> bool:
    """Whether the file stops short of its footer (read through; only asked of a file without our header)."""
    status = ReadStatus()
    try:
        for _ in read_messages(file, status):
            pass
    except _BAD_FILE_ERRORS as err:
        raise _bad(file, err) from None
    return status.truncated


def _select_run(path: Path, files: list[Path], selection: Selection) -> tuple[list[Path], list[Path]]:
    """The files of the one run to load, and the headerless files skipped."""
    runs, headerless = _runs(files)
    if not runs:
        raise ReplayError(f"{path}: nothing to replay: {', '.join(f.name for f in headerless)} "
                          f"{'ends' if len(headerless) == 1 else 'end'} before the recording header "
                          "(cut by a crash as the file was started)")
    if selection.run is not None:
        if selection.run not in runs:
            raise ReplayError(f"{path}: no run {selection.run!r}; runs: {_list(runs)}")
        return runs[selection.run], headerless
    if len(runs) > 1:
        raise ReplayError(f"{path} holds {len(runs)} runs (tick times restart with each): choose one with "
                          f"--run ID; runs: {_list(runs)}")
    return next(iter(runs.values())), headerless


def _list(runs: dict[str, list[Path]]) -> str:
    return "; ".join(f"{run or '(no id)'}: {len(files)} files from {files[0].name}" for run, files in runs.items())


class _Loader:
    def __init__(self, path: Path, selection: Selection) -> None:
        self.path, self.selection = path, selection
        self.setups: dict[int, tuple[RecordedSetup, Path]] = {}  # generation → setup, the file it was first in
        self.ticks: list[DecodedTick] = []
        self.commands: dict[float, list[dict[str, Any]]] = {}
        self.topics: dict[str, list[dict[str, Any]]] = {"state": [], "alarms": [], "truth": [], "mode": []}
        self.truncated: list[Path] = []
        self.headerless: list[Path] = []

    def file(self, file: Path) -> None:
        status = ReadStatus()
        try:
            for topic, _, payload in read_messages(file, status):
                self._message(file, topic, payload)
        except _BAD_FILE_ERRORS as err:
            raise _bad(file, err) from None
        if status.truncated:
            self.truncated.append(file)

    def _message(self, file: Path, topic: str, payload: dict[str, Any]) -> None:
        known = _schema_versions().get(topic)
        if known is not None and payload.get("schema_version") != known:
            raise ReplayError(f"{file}: {topic} messages of schema version {payload.get('schema_version')!r}; "
                              f"this program reads version {known}")
        if topic == "config":
            self._setup(file, RecordedSetup.from_json(payload))
        elif topic == "readings":
            for tick in decode_batch(payload):
                if self.selection.holds(tick.time):
                    self.ticks.append(tick)
            self._check_span()
        elif topic == "commands":
            if self.selection.holds(payload["time"]):
                self.commands.setdefault(payload["time"], []).append(payload)
        elif topic in self.topics and self.selection.holds(payload["time"]):
            self.topics[topic].append(payload)

    def _setup(self, file: Path, setup: RecordedSetup) -> None:
        seen = self.setups.get(setup.generation)
        if seen is None:
            self.setups[setup.generation] = (setup, file)
        elif seen[0] != setup:
            raise ReplayError(f"{file}: its recorded setup differs from that in {seen[1].name} (run "
                              f"{setup.run or '(no id)'}, config generation {setup.generation}): not one recording")

    def _check_span(self) -> None:
        if self.selection.force or len(self.ticks) < 2:
            return
        span = self.ticks[-1].time - self.ticks[0].time
        if span > MAX_SELECTION_S:
            raise ReplayError(f"{self.path}: the selection is longer than {MAX_SELECTION_S / 3600:.0f} h and replay "
                              "holds it in memory (~5 kB a tick): choose a part with --from S --to S (daemon time, "
                              "s) or give --force")

    def recording(self) -> Recording:
        if not self.setups:
            raise ReplayError(f"{self.path}: no config message in the recording (not a minorsky recording?)")
        if not self.ticks:
            raise ReplayError(f"{self.path}: no recorded ticks" + ("" if self.selection == Selection()
                                                                   else " in the selection"))
        self.ticks.sort(key=lambda tick: tick.time)  # one run: in order already; stable if not
        first, last = self.ticks[0].time, self.ticks[-1].time
        setups = sorted((s for s, _ in self.setups.values()), key=lambda s: s.generation)
        for setup in setups:
            if first < setup.since <= last:
                raise ReplayError(f"{self.path}: reload at t={setup.since:.3f} s (SIGHUP, config generation "
                                  f"{setup.generation}) inside the selection, and replay runs one config: "
                                  f"replay --to {setup.since - setup.tick_period:.3f} or --from {setup.since:.3f}")
        in_force = [s for s in setups if s.since <= first] or setups[:1]
        numbers = [tick.number for tick in self.ticks if tick.number is not None]
        missing = sum(max(0, b - a - 1) for a, b in zip(numbers, numbers[1:]))
        return Recording(in_force[-1], self.ticks, self.commands, self.topics["state"], self.topics["alarms"],
                         self.topics["truth"], self.topics["mode"], self.truncated, missing,
                         from_start=not numbers or numbers[0] == 0, headerless=self.headerless)


def load_recording(path: Path, selection: Selection | None = None) -> Recording:
    """Raises ReplayError, naming the file, for anything that is not one replayable recording."""
    selection = selection or Selection()
    loader = _Loader(path, selection)
    files, headerless = _select_run(path, recording_files(path), selection)
    loader.truncated.extend(headerless)  # cut files, like the others; said apart in what replay prints
    loader.headerless.extend(headerless)
    for file in files:
        loader.file(file)
    return loader.recording()
