"""Two details of the daemon's lifecycle: the loop watchdog ends with a run that ends by its
duration (it used to raise a watchdog alarm after the run), and the RECORDER alarm says whether
recording stopped or goes on in a new file."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

from minorsky.daemon.alarms import AlarmId
from minorsky.daemon.runtime import Daemon

from fake_clock_rig import Rig, write_config


def test_the_loop_watchdog_ends_with_a_run_of_fixed_duration(tmp_path: Path) -> None:
    daemon = Daemon(write_config(tmp_path), duration=0.5)
    assert daemon.run() == 0
    assert daemon._stall_watch is not None and not daemon._stall_watch.is_alive()


def test_the_recorder_alarm_says_whether_recording_goes_on(tmp_path: Path) -> None:
    rig = Rig(write_config(tmp_path))
    daemon = rig.daemon
    daemon.recorder = SimpleNamespace(error=None)  # the recorder re-made its directory and goes on
    daemon._recording_failed("recording file x was removed while recording")
    rig.step(0.1)
    assert "goes on in a new file" in daemon.supervisor.alarms.active[AlarmId.RECORDER].reason
    daemon.recorder = SimpleNamespace(error="disk full")
    daemon._recording_failed("disk full")
    rig.step(0.1)
    # A later real stop is an alarm of its own, with its own reason (not hidden behind the first).
    events = daemon.supervisor.alarms.active_events
    assert events[(AlarmId.RECORDER, None)].reason.startswith("recording stopped: disk full")
    assert "goes on in a new file" in events[(AlarmId.RECORDER, "interrupted")].reason


class DeadNmeaOutput:
    died = True
    closed = False

    def close(self) -> None:
        self.closed = True

    def publish(self, line: str) -> bool:  # pragma: no cover — must not be called
        raise AssertionError("published to a dead output")


def test_a_dead_nmea_output_is_cut_off_with_the_output_alarm(tmp_path: Path) -> None:
    rig = Rig(write_config(tmp_path))
    rig.step(5.0)
    dead = DeadNmeaOutput()
    rig.daemon.nmea_output = dead
    rig.daemon._publish_nmea()
    assert dead.closed and rig.daemon.nmea_output is None
    rig.step(0.1)
    assert "nmea0183" in rig.daemon.supervisor.alarms.active[AlarmId.OUTPUT].reason.lower() or \
        rig.daemon.supervisor.alarms.active[AlarmId.OUTPUT].source == "nmea0183"
