"""A kill -9 as a file is started: the header is on disk at once, and a file cut before its header
(0 bytes) is skipped and reported, not counted as a run of its own."""

from __future__ import annotations

import signal
import subprocess
import sys
from pathlib import Path

import pytest

from minorsky.daemon.cli import main as cli_main
from minorsky.daemon.recording_file import read_header
from minorsky.daemon.replay import ReplayError, load_recording

from test_recorder_loading import _setup, _write

CHILD = """
import os, signal, sys, time
from pathlib import Path
from minorsky.daemon.recorder import FileHeader, FlightRecorder
header = FileHeader(metadata={"minorsky": {"run": "run-a"}})
rec = FlightRecorder(Path(sys.argv[1]), flush_interval_s=60.0, header=header)
rec.record("state", 0.0, {"i": 0})
while rec.current_path is None or rec.stats.files == 0:
    time.sleep(0.01)
time.sleep(0.2)
print("opened", flush=True)
time.sleep(60)
"""


def test_a_kill_9_right_after_a_file_is_started_leaves_its_header(tmp_path: Path) -> None:
    child = subprocess.Popen([sys.executable, "-c", CHILD, str(tmp_path)], stdout=subprocess.PIPE, text=True)
    try:
        assert child.stdout is not None and child.stdout.readline().strip() == "opened"
    finally:
        child.send_signal(signal.SIGKILL)
        child.wait(5)
    (path,) = tmp_path.glob("minorsky-*.mcap")
    # Before: 0 bytes until the first flush (record_flush_s later), so no run id to replay by.
    assert path.stat().st_size > 0
    assert read_header(path).metadata["minorsky"]["run"] == "run-a"


def test_a_file_cut_before_its_header_is_skipped_not_a_second_run(tmp_path: Path,
                                                                 capsys: pytest.CaptureFixture[str]) -> None:
    _write(tmp_path / "minorsky-20260101-000000-0.mcap", _setup("run-a"), range(0, 40))
    empty = tmp_path / "minorsky-20260101-010000-1.mcap"
    empty.write_bytes(b"")  # a recorder killed as it opened the file (or an older version's)
    recording = load_recording(tmp_path)  # before: "holds 2 runs"
    assert len(recording.ticks) == 40
    assert recording.headerless == [empty] and empty in recording.truncated
    cli_main(["replay", str(tmp_path)])  # these files hold no states to compare: exit 2, see test_replay_messages
    assert "minorsky-20260101-010000-1.mcap holds nothing" in capsys.readouterr().out.replace("\n", " ")


def test_only_a_headerless_file_is_bad_input_naming_it(tmp_path: Path) -> None:
    empty = tmp_path / "minorsky-20260101-010000-1.mcap"
    empty.write_bytes(b"\x89MCAP0\r\n")  # the magic, then nothing
    with pytest.raises(ReplayError, match="nothing to replay.*minorsky-20260101-010000-1.mcap.*before the recording header"):
        load_recording(empty)
