"""The recorder's own files: the disk budget and a directory replay touch only minorsky-*.mcap,
not a user's .mcap kept in the same directory."""

from __future__ import annotations

import os
import time
from pathlib import Path

import pytest

from minorsky.daemon.recorder import FlightRecorder
from minorsky.daemon.replay import ReplayError, load_recording
from minorsky.daemon.replay_load import recording_files

from test_recorder_loading import _setup, _write


def test_the_budget_removes_only_the_recorders_own_files(tmp_path: Path) -> None:
    foreign = tmp_path / "states-of-the-grounding.mcap"  # a replay --out kept beside the log
    foreign.write_bytes(b"\x89MCAP0\r\n" + os.urandom(200_000))
    day_ago = time.time() - 86400
    os.utime(foreign, (day_ago, day_ago))  # the oldest file there: the first the budget used to remove
    rec = FlightRecorder(tmp_path, max_file_bytes=50_000, disk_budget_bytes=150_000, flush_interval_s=0.05)
    for i in range(2000):
        rec.record("state", i * 0.05, {"i": i, "pad": os.urandom(60).hex()})
        if i % 100 == 0:
            time.sleep(0.06)
    rec.close(timeout=5.0)
    assert foreign.exists()
    assert rec.stats.deleted > 0  # the budget did work, on our files
    own = sum(p.stat().st_size for p in tmp_path.glob("minorsky-*.mcap"))
    assert own <= 150_000 + 60_000  # within the budget, give or take the file being written


def test_a_directory_replay_ignores_other_mcap_files(tmp_path: Path) -> None:
    _write(tmp_path / "minorsky-20260101-000000-0.mcap", _setup("run-a"), range(0, 40))
    _write(tmp_path / "replayed-states.mcap", _setup("run-b"), range(0, 40))  # e.g. a replay --out
    assert recording_files(tmp_path) == [tmp_path / "minorsky-20260101-000000-0.mcap"]
    assert load_recording(tmp_path).setup.run == "run-a"  # before: "2 runs"


def test_a_directory_with_only_other_mcap_files_says_so(tmp_path: Path) -> None:
    _write(tmp_path / "states.mcap", _setup("run-a"), range(0, 10))
    with pytest.raises(ReplayError, match="no minorsky-\\*.mcap recording files.*give one of them"):
        load_recording(tmp_path)
