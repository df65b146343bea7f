"""What replay says when the recording cannot show it reproduced: no state messages to compare;
and the recorder's error naming the directory when not even the first file could be opened."""

from __future__ import annotations

import json
import time
from pathlib import Path

import pytest

from minorsky.daemon.cli import main as cli_main
from minorsky.daemon.recorder import FlightRecorder

from test_recorder_loading import _setup, _write


def test_a_recording_without_states_says_so_and_is_not_reproduced(tmp_path: Path,
                                                                   capsys: pytest.CaptureFixture[str]) -> None:
    path = _write(tmp_path / "r.mcap", _setup("run-a"), range(0, 40))  # readings only, no `state` channel
    assert cli_main(["replay", str(path)]) == 2
    out = capsys.readouterr().out.replace("\n", " ")
    assert "no state messages" in out
    assert "Not reproduced: 0 states differ" not in out  # before: as if the replay had differed
    assert cli_main(["replay", str(path), "--json"]) == 2
    report = json.loads(capsys.readouterr().out)
    assert report["recorded_states"] == 0 and report["exact"] is False


def test_a_directory_that_cannot_be_created_is_named_in_the_error(tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    errors: list[str] = []
    rec = FlightRecorder(blocker / "log", flush_interval_s=0.05, on_error=errors.append)
    rec.record("state", 0.0, {"i": 0})
    deadline = time.monotonic() + 5.0
    while not errors and time.monotonic() < deadline:
        time.sleep(0.02)
    rec.close()
    # Before: "cannot write None: ..." (no file was open yet).
    assert errors and "None" not in errors[0] and str(blocker / "log") in errors[0]
