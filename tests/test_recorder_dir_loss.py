"""The recording directory removed or renamed away under a running recorder: detected at the next
flush, what was written is kept, the alarm path is taken, and recording goes on in a new file."""

from __future__ import annotations

import shutil
import time
from pathlib import Path

from minorsky.daemon.recorder import FlightRecorder
from minorsky.daemon.recording_file import ReadStatus, read_messages

FLUSH_S = 0.1


def _record(rec: FlightRecorder, numbers: range) -> None:
    for i in numbers:
        rec.record("state", i * 0.05, {"schema_version": 1, "time": i * 0.05, "i": i})


def _wait_for(condition, timeout: float = 5.0) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.02)


def _numbers(files: list[Path]) -> list[int]:
    numbers: list[int] = []
    for file in files:
        numbers += [payload["i"] for topic, _, payload in read_messages(file) if topic == "state"]
    return sorted(numbers)


def test_a_removed_directory_is_recreated_with_what_was_written(tmp_path: Path) -> None:
    directory = tmp_path / "log"
    errors: list[str] = []
    rec = FlightRecorder(directory, flush_interval_s=FLUSH_S, on_error=errors.append)
    _record(rec, range(0, 50))
    _wait_for(lambda: rec.stats.written == 50)
    time.sleep(3 * FLUSH_S)  # the first 50 are flushed to the file that is about to go
    first = rec.current_path
    shutil.rmtree(directory)  # a log clean-up, an operator's rm -r
    _record(rec, range(50, 100))
    # Before: no error, no alarm, and 50..99 (up to an hour at sea) written to an unlinked inode.
    _wait_for(lambda: errors)
    assert directory.is_dir()
    _record(rec, range(100, 150))
    rec.close(timeout=5.0)
    assert len(errors) == 1
    assert str(directory) in errors[0] and "removed" in errors[0]
    assert rec.error is None  # recording went on: it did not stop
    files = sorted(directory.glob("minorsky-*.mcap"))
    assert first in files and rec.current_path != first and len(files) == 2
    assert _numbers(files) == list(range(150))  # nothing lost, nothing twice
    for file in files:  # both complete, with their footer
        status = ReadStatus()
        list(read_messages(file, status))
        assert not status.truncated


def test_a_renamed_directory_keeps_the_file_and_recording_goes_on_in_a_new_one(tmp_path: Path) -> None:
    directory, moved = tmp_path / "log", tmp_path / "log.old"
    errors: list[str] = []
    rec = FlightRecorder(directory, flush_interval_s=FLUSH_S, on_error=errors.append)
    _record(rec, range(0, 30))
    _wait_for(lambda: rec.stats.written == 30)
    directory.rename(moved)
    _record(rec, range(30, 60))
    _wait_for(lambda: errors)
    _record(rec, range(60, 90))
    rec.close(timeout=5.0)
    assert "moved" in errors[0] and str(directory) in errors[0]
    (old,) = moved.glob("*.mcap")
    status = ReadStatus()
    list(read_messages(old, status))
    assert not status.truncated  # finished (footer) where it now is
    new = sorted(directory.glob("minorsky-*.mcap"))
    assert len(new) == 1
    assert _numbers([old, *new]) == list(range(90))


def test_a_single_file_removed_is_copied_back_and_recording_stops(tmp_path: Path) -> None:
    # sim --record / replay --out: one file only, so a new file there would replace the copy.
    path = tmp_path / "out" / "run.mcap"
    errors: list[str] = []
    rec = FlightRecorder(path.parent, single_file=path, flush_interval_s=FLUSH_S, on_error=errors.append, block=True)
    _record(rec, range(0, 40))
    _wait_for(lambda: rec.stats.written == 40)
    shutil.rmtree(path.parent)
    _record(rec, range(40, 60))
    _wait_for(lambda: errors)
    rec.close(timeout=5.0)
    assert rec.error is not None and str(path) in rec.error
    assert path.is_file()
    got = _numbers([path])
    assert got == list(range(len(got))) and len(got) >= 40


def test_an_intact_directory_raises_nothing(tmp_path: Path) -> None:
    errors: list[str] = []
    rec = FlightRecorder(tmp_path, flush_interval_s=FLUSH_S, on_error=errors.append)
    for start in range(0, 100, 20):
        _record(rec, range(start, start + 20))
        time.sleep(FLUSH_S)
    rec.close(timeout=5.0)
    assert errors == [] and rec.error is None and rec.stats.files == 1
