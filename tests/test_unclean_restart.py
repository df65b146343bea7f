"""A run that does not stop cleanly is alarmed at the next start (daemon/persistence.py run marker).

An internal fault ends the process (systemd restarts the daemon, in STANDBY); a kill or a power
loss ends it without a word. Either way the next start raises the watchdog alarm (source
"restart"), naming the fault when it is known, until the helm is taken out of STANDBY. A clean
stop leaves no marker and no alarm; an unreadable marker still says the run did not stop
cleanly; an unwritable state directory is logged and the helm runs on.
"""

from __future__ import annotations

import logging
import time
from pathlib import Path

import pytest

from minorsky.daemon.alarms import AlarmId
from minorsky.daemon.persistence import RUN_FILE, clear_running, mark_running, previous_run
from minorsky.daemon.runtime import RESTART_SOURCE, Daemon, Mode

from conftest import wait_for
from test_daemon import RecordingNotifier, ready_to_engage, write_config


def _restart_alarm(daemon: Daemon) -> str | None:
    event = daemon.supervisor.alarms.active_events.get((AlarmId.WATCHDOG, RESTART_SOURCE))
    return None if event is None else event.reason


def test_the_marker_says_how_the_previous_run_ended(tmp_path: Path) -> None:
    assert previous_run(tmp_path) is None                               # no marker: a clean stop
    mark_running(tmp_path, "2026-12-13T01:00:00+00:00")
    assert "did not stop cleanly" in previous_run(tmp_path) and "01:00:00" in previous_run(tmp_path)
    mark_running(tmp_path, "2026-12-13T01:00:00+00:00", fault="ValueError: non-finite rudder rate order")
    assert "internal fault: ValueError: non-finite rudder rate order" in previous_run(tmp_path)
    assert [p.name for p in tmp_path.iterdir()] == [RUN_FILE]           # no temp file left behind
    (tmp_path / RUN_FILE).write_text("{half a reco")                    # a power loss mid-write
    assert "unreadable" in previous_run(tmp_path)
    clear_running(tmp_path)
    clear_running(tmp_path)                                             # twice is fine
    assert previous_run(tmp_path) is None


def test_a_clean_stop_leaves_no_marker_and_the_next_start_no_alarm(tmp_path: Path) -> None:
    config = write_config(tmp_path)
    first = Daemon(config, notifier=RecordingNotifier(), duration=0.5)
    marked = []
    real_tick = first.tick

    def tick(now: float, dt: float):
        marked.append((tmp_path / "state" / RUN_FILE).exists())
        return real_tick(now, dt)

    first.tick = tick  # type: ignore[method-assign]
    first.run()
    assert marked and all(marked)                                       # marked while it ran
    assert not (tmp_path / "state" / RUN_FILE).exists()
    daemon = Daemon(config, notifier=RecordingNotifier(), duration=0.5)
    daemon.run()
    assert _restart_alarm(daemon) is None
    assert all(e.alarm is not AlarmId.WATCHDOG for e in daemon.supervisor.events)


def test_an_internal_fault_is_alarmed_at_the_next_start_until_the_helm_is_taken(tmp_path: Path) -> None:
    config = write_config(tmp_path)
    crashing = Daemon(config, notifier=RecordingNotifier(), duration=5.0)
    real_tick = crashing.tick
    ticks = {"n": 0}

    def tick(now: float, dt: float):
        ticks["n"] += 1
        if ticks["n"] == 10:
            raise ZeroDivisionError("float division by zero")          # a bug in the control path
        return real_tick(now, dt)

    crashing.tick = tick  # type: ignore[method-assign]
    with pytest.raises(ZeroDivisionError):
        crashing.run()
    assert crashing.gear.released                                       # the helm was handed back
    daemon = Daemon(config, notifier=RecordingNotifier(), duration=20.0)
    seen: dict[str, object] = {}

    def actions() -> None:
        wait_for(lambda: _restart_alarm(daemon) is not None, 5)
        seen["reason"] = _restart_alarm(daemon)
        seen["mode"] = daemon.mode
        seen["marked"] = (tmp_path / "state" / RUN_FILE).exists()   # this run is marked while it runs
        wait_for(lambda: ready_to_engage(daemon), 10)
        time.sleep(3.0)
        seen["still_up_in_standby"] = _restart_alarm(daemon) is not None and daemon.mode is Mode.STANDBY
        daemon.command({"command": "engage"})
        wait_for(lambda: _restart_alarm(daemon) is None, 5)
        seen["cleared"] = _restart_alarm(daemon) is None
        daemon.request_stop()

    import threading
    worker = threading.Thread(target=actions, daemon=True)
    worker.start()
    daemon.run()
    worker.join(timeout=5)
    assert "internal fault: ZeroDivisionError: float division by zero" in str(seen["reason"])
    assert seen["mode"] is Mode.STANDBY and seen["marked"] is True
    assert seen["still_up_in_standby"] is True and seen["cleared"] is True
    assert not (tmp_path / "state" / RUN_FILE).exists()                 # this run stopped cleanly


def test_a_fault_at_the_stop_is_named_at_the_next_start(tmp_path: Path) -> None:
    config = write_config(tmp_path)
    daemon = Daemon(config, notifier=RecordingNotifier(), duration=0.5)

    def failing_release() -> None:
        raise OSError("gear link gone")

    daemon.gear.release = failing_release  # type: ignore[method-assign]
    with pytest.raises(OSError):
        daemon.run()
    assert "at the stop: OSError: gear link gone" in previous_run(tmp_path / "state")


def test_a_run_killed_without_a_word_is_alarmed_too_and_an_unwritable_state_dir_is_not_fatal(
        tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    config = write_config(tmp_path)
    mark_running(tmp_path / "state", "2026-12-13T00:00:00+00:00")      # what a SIGKILL leaves behind
    daemon = Daemon(config, notifier=RecordingNotifier(), duration=0.5)
    daemon.run()
    raised = [e for e in daemon.supervisor.events if e.alarm is AlarmId.WATCHDOG and e.raised]
    assert raised and "did not stop cleanly" in raised[0].reason
    state = tmp_path / "state"
    state.chmod(0o500)                                                  # read-only: the marker cannot be written
    try:
        with caplog.at_level(logging.ERROR, logger="minorsky.daemon.runtime"):
            started = time.monotonic()
            Daemon(config, notifier=RecordingNotifier(), duration=0.5).run()
        assert time.monotonic() - started < 10.0
    finally:
        state.chmod(0o700)
    import os
    if os.geteuid() != 0:                                               # root writes anyway
        assert "cannot write the run marker" in caplog.text
