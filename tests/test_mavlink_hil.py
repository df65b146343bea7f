"""Closed loop through an emulated flight controller (a subprocess, MAVLink on UDP loopback):
the daemon reads the EKF heading and rate from ATTITUDE, steers with DO_SET_ACTUATOR, and holds
the Mariner in sea state 3 for 60 s (the issue's figure; the whole test stays under 80 s); a
flight controller that stops answering raises the gear-link alarm and the orders stop.
"""

from __future__ import annotations

import json
import math
import queue
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from minorsky.daemon.runtime import Daemon

from conftest import CONFIG_DIR
from test_daemon import RecordingNotifier, ready_to_engage, run_in_process, wait_for, write_config

HOLD_S = 60.0
STARTUP_S = 10.0        # the emulator's first line; readiness is a few seconds after (startup_time_s 3)
READY_S = 10.0


def angle_gear_mariner(directory: Path) -> Path:
    text = (CONFIG_DIR / "vessels" / "mariner.toml").read_text(encoding="utf-8")
    path = directory / "mariner_angle.toml"
    path.write_text(text.replace('steering = "rate"', 'steering = "angle"'), encoding="utf-8")
    return path


class EmulatedFC:
    """`minorsky emulate flight-controller` as a process; its truth lines collected as they come."""

    def __init__(self, config: Path, *extra: str) -> None:
        self._stderr = tempfile.TemporaryFile(mode="w+")   # a file, not a pipe: it never fills and blocks
        self.process = subprocess.Popen(
            [sys.executable, "-m", "minorsky.daemon.emulate", "flight-controller", "--config", str(config),
             "--port", "0", "--truth-hz", "10", *extra],
            stdout=subprocess.PIPE, stderr=self._stderr, text=True)
        self.truth: list[tuple[float, dict]] = []   # (our monotonic time, the line)
        self.summary: dict | None = None
        self._first: queue.Queue[str] = queue.Queue()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        try:   # read on the reader thread: a hung emulator fails the test instead of hanging it
            first = self._first.get(timeout=STARTUP_S).split()
        except queue.Empty:
            errors = self.errors()
            self.close()
            raise AssertionError(f"the emulated flight controller said nothing in {STARTUP_S} s: {errors}") from None
        if first[:1] != ["udp"]:
            self.close()
            raise AssertionError(f"unexpected first line from the emulator: {first}")
        self.port = int(first[1].rpartition(":")[2])

    def _read(self) -> None:
        assert self.process.stdout is not None
        self._first.put(self.process.stdout.readline())
        for line in self.process.stdout:
            record = json.loads(line)
            if "summary" in record:
                self.summary = record
            else:
                self.truth.append((time.monotonic(), record))

    def errors(self) -> str:
        self._stderr.seek(0)
        return self._stderr.read()[-2000:]

    def close(self) -> None:
        self.process.terminate()
        try:
            self.process.wait(10)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait(5)
        self._reader.join(5)
        self._stderr.close()


def fc_config(directory: Path, port: int | None = None) -> Path:
    mavlink = "" if port is None else (
        f'[daemon.mavlink]\nlink = "udpout:127.0.0.1:{port}"\ncomponent_id = 191\nflight_controller = true\n'
        "[daemon.mavlink.rudder]\nmethod = \"actuator\"\n")
    extra = 'drivers = "hardware"\nsteering_gear = "mavlink"\n' if port is not None else ""
    config = write_config(directory, daemon_extra=extra + mavlink + "[alarms]\nstartup_time_s = 3.0",
                          vessel=angle_gear_mariner(directory))
    config.write_text(config.read_text().replace("sea_state = 1", "sea_state = 3")
                      .replace("wave_frequency_rad_s = 2.0", "wave_frequency_rad_s = 1.1"))
    return config


def start(directory: Path, *extra: str) -> tuple[EmulatedFC, Daemon]:
    fc = EmulatedFC(fc_config(directory), *extra)   # the emulator reads the vessel and sea from this config
    try:
        daemon = Daemon(fc_config(directory, fc.port), notifier=RecordingNotifier())
    except BaseException:
        fc.close()
        raise
    return fc, daemon


def test_closed_loop_through_the_emulated_flight_controller(tmp_path: Path) -> None:
    began = time.monotonic()
    fc, daemon = start(tmp_path)
    window: dict[str, float] = {}

    def actions() -> None:
        wait_for(lambda: ready_to_engage(daemon), READY_S, step=0.05)
        daemon.command({"command": "engage"})
        window["set"] = daemon.assembly.loop.set_heading_value
        window["start"] = time.monotonic()
        time.sleep(HOLD_S)
        window["end"] = time.monotonic()

    try:
        run_in_process(daemon, actions, timeout=HOLD_S + READY_S + 5.0)
    finally:
        fc.close()
    elapsed = time.monotonic() - began
    held = [math.degrees(math.remainder(line["heading_lf"] - window["set"], 2 * math.pi))
            for stamp, line in fc.truth if window["start"] <= stamp <= window["end"]]
    rms = math.sqrt(sum(a * a for a in held) / len(held))
    print(f"RMS heading error {rms:.3f}° over {len(held)} truth samples in a {elapsed:.1f} s test; fc {fc.summary}")
    assert len(held) >= 0.8 * 10 * HOLD_S
    assert rms <= 1.0, rms
    assert fc.summary is not None and fc.summary["summary"]["actuator"] >= 10 * HOLD_S  # ≥ 10 Hz orders
    assert not [e for e in daemon.supervisor.events if e.raised and e.alarm.value == "gear_link"]


def test_a_silent_flight_controller_raises_an_alarm_and_orders_stop(tmp_path: Path) -> None:
    fc, daemon = start(tmp_path, "--stop-answering-after", "12")
    seen: dict[str, int] = {}

    def actions() -> None:
        wait_for(lambda: ready_to_engage(daemon), READY_S, step=0.05)
        daemon.command({"command": "engage"})
        wait_for(lambda: any(e.raised and e.source == "flight_controller" for e in daemon.supervisor.events), 15)
        seen["sent_at_alarm"] = daemon.gear.sent
        time.sleep(2.0)
        seen["sent_later"] = daemon.gear.sent

    try:
        run_in_process(daemon, actions, timeout=40.0)
    finally:
        fc.close()
    raised = [e for e in daemon.supervisor.events if e.raised and e.alarm.value == "gear_link"]
    # The unacknowledged rudder orders (1 s) are noticed before the silence (fc_timeout_s, 2 s).
    assert [e.source for e in raised] == ["rudder_output", "flight_controller"]
    assert seen["sent_at_alarm"] > 0
    assert seen["sent_later"] == seen["sent_at_alarm"]  # not one order more while it is silent
