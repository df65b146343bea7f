"""The daemon in real time: systemd notify, commands, course change, safe stop, reload, persistence.

The long test runs `minorsky run` as a process for ≥ 30 s, owning NOTIFY_SOCKET (a real unix
datagram socket); the others run the Daemon in this process so they can look inside it.
"""

from __future__ import annotations

import json
import logging
import math
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from minorsky.daemon.commands import send_command
from minorsky.daemon.persistence import STATE_FILE, load_learned, save_learned
from minorsky.daemon.replay import load_recording
from minorsky.daemon.runtime import Daemon, Mode

from conftest import CONFIG_DIR, wait_for

FAST_BOAT = CONFIG_DIR / "vessels" / "fast_boat.toml"


def write_config(directory: Path, daemon_extra: str = "", vessel: Path = FAST_BOAT) -> Path:
    path = directory / "minorsky.toml"
    path.write_text(f'''vessel = "{vessel}"
[control]
turn_rate_deg_s = 3.0
[estimator]
wave_frequency_rad_s = 2.0
[sim]
sea_state = 1
wind_rudder_deg = 0.0
[daemon]
control_socket = "{directory / 'ctl.sock'}"
state_dir = "{directory / 'state'}"
status_interval_s = 0.5
{daemon_extra}
''', encoding="utf-8")
    return path


class RecordingNotifier:
    """Stands in for systemd in-process: records what the daemon says and when."""

    def __init__(self, watchdog_interval: float | None = 0.2) -> None:
        self.messages: list[tuple[float, str]] = []
        self._interval = watchdog_interval

    def _say(self, text: str) -> bool:
        self.messages.append((time.monotonic(), text))
        return True

    def watchdog_interval(self) -> float | None:
        return self._interval

    def ready(self, status: str | None = None) -> bool:
        return self._say("READY=1")

    def watchdog(self) -> bool:
        return self._say("WATCHDOG=1")

    def status(self, text: str) -> bool:
        return self._say(f"STATUS={text}")

    def stopping(self, status: str | None = None) -> bool:
        return self._say("STOPPING=1")

    def reloading(self, status: str | None = None) -> bool:
        return self._say("RELOADING=1")

    def times(self, text: str) -> list[float]:
        return [t for t, message in self.messages if message == text]


def ready_to_engage(daemon: Daemon) -> bool:
    return daemon.heading_valid() and daemon.rate_valid() and daemon.assembly.loop.estimator.estimate() is not None


def test_daemon_in_real_time_with_systemd_notify(tmp_path: Path) -> None:
    config = write_config(tmp_path)
    notify_path = tmp_path / "notify.sock"
    listener = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    listener.bind(str(notify_path))
    listener.settimeout(0.2)
    env = dict(os.environ, NOTIFY_SOCKET=str(notify_path), WATCHDOG_USEC="1000000")
    process = subprocess.Popen([sys.executable, "-m", "minorsky.daemon.cli", "run", "--config", str(config)],
                               env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    env["WATCHDOG_PID"] = str(process.pid)
    messages: list[tuple[float, str]] = []
    stop_listening = threading.Event()

    def listen() -> None:
        while not stop_listening.is_set():
            try:
                data = listener.recv(4096)
            except TimeoutError:
                continue
            messages.extend((time.monotonic(), line) for line in data.decode().splitlines())

    thread = threading.Thread(target=listen, daemon=True)
    thread.start()
    ctl = tmp_path / "ctl.sock"
    started = time.monotonic()
    try:
        wait_for(lambda: any(m == "READY=1" for _, m in messages), 20.0)
        wait_for(ctl.exists, 5.0)
        status = wait_for(lambda: (s := send_command(ctl, {"command": "status"}))["heading_deg"] is not None and s, 10)
        assert status["mode"] == "standby" and status["gear_released"]  # STANDBY after any (re)start
        time.sleep(2.0)
        engaged = send_command(ctl, {"command": "engage"})
        assert engaged["ok"] and engaged["mode"] == "auto"
        time.sleep(3.0)
        set_heading = send_command(ctl, {"command": "status"})["set_heading_deg"]
        target = (set_heading + 30.0) % 360.0
        assert send_command(ctl, {"command": "heading", "degrees": target})["ok"]
        # Sample the heading through the turn and after it: no overshoot beyond 2°.
        past_target = []
        turn_started = time.monotonic()
        while time.monotonic() - turn_started < 20.0:
            s = send_command(ctl, {"command": "status"})
            past_target.append(((s["heading_deg"] - target + 180.0) % 360.0) - 180.0)
            time.sleep(0.2)
        assert max(past_target) <= 2.0
        assert abs(past_target[-1]) < 1.5  # and she got there
        assert min(past_target) < -20.0    # (the samples did cover the turn)
        standby = send_command(ctl, {"command": "standby"})
        assert standby["mode"] == "standby" and standby["gear_released"]
        assert send_command(ctl, {"command": "heading", "degrees": 10.0})["ok"] is False  # only in AUTO
        while time.monotonic() - started < 32.0:
            time.sleep(0.5)
        process.send_signal(signal.SIGTERM)
        output, _ = process.communicate(timeout=15)
    finally:
        if process.poll() is None:
            process.kill()
        stop_listening.set()
        thread.join()
        listener.close()
    assert process.returncode == 0, output
    texts = [m for _, m in messages]
    assert texts.index("READY=1") < texts.index("STOPPING=1")
    assert any(m.startswith("STATUS=AUTO heading") for m in texts)
    pings = [t for t, m in messages if m == "WATCHDOG=1"]
    gaps = [b - a for a, b in zip(pings, pings[1:])]
    assert len(pings) > 40 and max(gaps) < 1.0  # half of WATCHDOG_USEC, never the whole of it
    assert "loop:" in output and (tmp_path / "state" / STATE_FILE).exists()


def run_in_process(daemon: Daemon, actions, timeout: float = 30.0) -> None:
    """Run the daemon in the main thread (signal handlers need it) while `actions` runs beside it."""
    failure: list[BaseException] = []

    def act() -> None:
        try:
            actions()
        except BaseException as err:  # re-raised in the test thread below
            failure.append(err)
        finally:
            daemon.request_stop()

    helper = threading.Thread(target=act, daemon=True)
    helper.start()
    watchdog = threading.Timer(timeout, daemon.request_stop)
    watchdog.start()
    try:
        assert daemon.run() == 0
    finally:
        watchdog.cancel()
        helper.join(5.0)
    if failure:
        raise failure[0]


def test_stuck_control_loop_stops_watchdog_pings(tmp_path: Path) -> None:
    notifier = RecordingNotifier(watchdog_interval=0.1)
    daemon = Daemon(write_config(tmp_path), notifier=notifier)
    stuck = threading.Event()
    release = threading.Event()
    real_tick = daemon.tick

    def tick(now: float, dt: float):
        if stuck.is_set():
            release.wait(10.0)  # the loop hangs here, as a deadlocked tick would
            stuck.clear()
        return real_tick(now, dt)

    daemon.tick = tick  # type: ignore[method-assign]
    window: dict[str, float] = {}

    def actions() -> None:
        wait_for(lambda: ready_to_engage(daemon), 10)
        daemon.command({"command": "engage"})  # (a test shortcut: commands normally run on the loop)
        time.sleep(0.5)
        window["stuck"] = time.monotonic()
        stuck.set()
        time.sleep(1.5)
        window["released"] = time.monotonic()
        release.set()
        time.sleep(3.0)  # the alarm clears after its clear_delay (2 s) of good ticks

    run_in_process(daemon, actions)
    pings = notifier.times("WATCHDOG=1")
    before = [t for t in pings if t < window["stuck"]]
    during = [t for t in pings if window["stuck"] + 0.2 < t < window["released"]]
    after = [t for t in pings if t > window["released"]]
    assert len(before) >= 5 and during == [] and len(after) >= 3
    assert daemon.gear.watchdog_stops >= 1  # meanwhile the gear stopped itself for want of orders
    watchdog = [e for e in daemon.supervisor.events if e.alarm.value == "watchdog"]
    assert [e.raised for e in watchdog] == [True, False]  # raised during the stall, cleared after
    # Raised through the monitor (so status, telemetry and recording carry it), naming the stall.
    assert watchdog[0].source == "control_loop" and "no control tick" in watchdog[0].reason
    assert "resumed" in watchdog[1].reason


def test_sigterm_holds_and_releases_the_gear(tmp_path: Path) -> None:
    notifier = RecordingNotifier()
    daemon = Daemon(write_config(tmp_path), notifier=notifier)

    def actions() -> None:
        wait_for(lambda: ready_to_engage(daemon), 10)
        assert daemon.command({"command": "engage"})["mode"] == "auto"
        assert daemon.command({"command": "adjust", "degrees": 20.0})["turning"] in (True, False)
        time.sleep(1.0)
        os.kill(os.getpid(), signal.SIGTERM)

    run_in_process(daemon, actions)
    assert daemon.gear.released and daemon.gear._order is None
    assert notifier.times("STOPPING=1")
    assert signal.getsignal(signal.SIGTERM) is not None  # handlers put back as they were


def test_engage_refused_without_heading(tmp_path: Path) -> None:
    daemon = Daemon(write_config(tmp_path), notifier=RecordingNotifier())
    with pytest.raises(Exception, match="no valid heading"):
        daemon.command({"command": "engage"})
    assert daemon.mode is Mode.STANDBY


def test_sighup_reload_applies_only_a_valid_config(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    config = write_config(tmp_path)
    daemon = Daemon(config, notifier=RecordingNotifier())
    rates: dict[str, float] = {}

    def actions() -> None:
        time.sleep(0.5)
        rates["before"] = daemon.assembly.loop.reference.max_turn_rate
        config.write_text(config.read_text().replace("turn_rate_deg_s = 3.0", "turn_rate_deg_s = 3.0\nturn_rat = 2"))
        os.kill(os.getpid(), signal.SIGHUP)
        time.sleep(0.5)
        rates["after_bad"] = daemon.assembly.loop.reference.max_turn_rate
        config.write_text(config.read_text().replace("turn_rate_deg_s = 3.0\nturn_rat = 2", "turn_rate_deg_s = 1.0"))
        os.kill(os.getpid(), signal.SIGHUP)
        time.sleep(0.5)
        rates["after_good"] = daemon.assembly.loop.reference.max_turn_rate

    with caplog.at_level(logging.ERROR, logger="minorsky.daemon.runtime"):
        run_in_process(daemon, actions)
    assert rates["after_bad"] == rates["before"]
    assert any("reload refused" in r.message and "control.turn_rat" in r.message for r in caplog.records)
    assert rates["after_good"] == pytest.approx(math.radians(1.0))


def test_no_heading_holds_then_midships(tmp_path: Path) -> None:
    config = write_config(tmp_path, daemon_extra="midships_after_s = 2.0\ndead_reckoning_s = 0.0",
                          vessel=CONFIG_DIR / "vessels" / "mariner.toml")
    daemon = Daemon(config, notifier=RecordingNotifier())
    orders: list[tuple[float, float]] = []
    real_order = daemon.gear.order

    def record(value: float) -> None:
        orders.append((time.monotonic(), value))
        real_order(value)

    daemon.gear.order = record  # type: ignore[method-assign]
    lost: dict[str, float] = {}

    def actions() -> None:
        wait_for(lambda: ready_to_engage(daemon), 10)
        daemon.command({"command": "follow_up", "rudder_degrees": 10.0})
        wait_for(lambda: (daemon.assembly.loop.rudder_angle or 0.0) > math.radians(8), 15)
        daemon.command({"command": "engage"})
        time.sleep(0.3)
        # The gyrocompass dies: it goes quiet.
        daemon.gear.silenced.add("gyrocompass")
        lost["time"] = time.monotonic()
        wait_for(lambda: daemon.no_heading_since is not None, 5)
        time.sleep(3.5)

    run_in_process(daemon, actions)
    timeout = daemon.assembly.config.daemon.heading_timeout_s
    holding = [v for t, v in orders if lost["time"] + timeout + 0.2 < t < lost["time"] + timeout + 1.8]
    midships = [v for t, v in orders if t > lost["time"] + timeout + 2.3]
    assert holding and all(v == 0.0 for v in holding)   # hold: no rudder movement ordered
    assert midships and all(v < 0.0 for v in midships)  # then back toward midships from +10°


def test_learned_values_atomic_round_trip(tmp_path: Path) -> None:
    save_learned(tmp_path, {"gyro_bias": 0.0012, "bad": math.nan})
    assert load_learned(tmp_path) == {"gyro_bias": 0.0012}
    assert [p.name for p in tmp_path.iterdir()] == [STATE_FILE]  # no temp file left behind
    (tmp_path / STATE_FILE).write_text("{not json")
    assert load_learned(tmp_path) == {}
    (tmp_path / STATE_FILE).write_text(json.dumps({"version": 99, "values": {}}))
    assert load_learned(tmp_path) == {}


def test_learned_bias_seeds_the_next_run(tmp_path: Path) -> None:
    config = write_config(tmp_path)
    save_learned(tmp_path / "state", {"gyro_bias": 0.004})
    daemon = Daemon(config, notifier=RecordingNotifier())
    assert daemon.assembly.loop.estimator.settings.initial_gyro_bias == 0.004


def failover_config(directory: Path) -> Path:
    return write_config(directory, daemon_extra='heading_sources = ["gyrocompass", "magnetic"]\n[sim.magnetic]\nenabled = true\n'
                        'noise_deg = 0.3\nlag_s = 0.5\n[alarms]\nstartup_time_s = 3.0')


def true_alpha_deg(daemon: Daemon) -> float:
    truth = daemon.gear.vessel.truth()
    set_heading = daemon.assembly.loop.set_heading_value
    return math.degrees(math.remainder(truth.heading_lf - set_heading, 2 * math.pi))


def test_fault_free_run_raises_no_alarm_and_failover_keeps_the_course(tmp_path: Path) -> None:
    daemon = Daemon(failover_config(tmp_path), notifier=RecordingNotifier())
    seen: dict[str, object] = {}
    alphas: list[float] = []

    def actions() -> None:
        wait_for(lambda: ready_to_engage(daemon) and daemon.heading_valid(), 10)
        daemon.command({"command": "engage"})
        time.sleep(8.0)
        seen["alarms_before"] = list(daemon.supervisor.events)
        seen["source_before"] = daemon.supervisor.selected
        daemon.gear.silenced.add("gyrocompass")  # the gyrocompass dies
        until = time.monotonic() + 8.0
        while time.monotonic() < until:
            alphas.append(true_alpha_deg(daemon))
            time.sleep(0.05)
        seen["source_after"] = daemon.supervisor.selected
        seen["mode"] = daemon.mode

    run_in_process(daemon, actions)
    assert seen["alarms_before"] == []  # nothing raised in a fault-free run, engaged
    assert seen["source_before"] == "gyrocompass" and seen["source_after"] == "magnetic"
    raised = [e for e in daemon.supervisor.events if e.raised]
    assert [(e.alarm.value, e.source) for e in raised] == [("heading_source_failure", "gyrocompass")]
    assert "timeout" in raised[0].reason
    assert seen["mode"] is Mode.AUTO and max(abs(a) for a in alphas) <= 2.0


def test_gear_wired_the_wrong_way_raises_steering_failure(tmp_path: Path) -> None:
    daemon = Daemon(write_config(tmp_path, vessel=CONFIG_DIR / "vessels" / "mariner.toml"), notifier=RecordingNotifier())

    def actions() -> None:
        wait_for(lambda: ready_to_engage(daemon), 10)
        daemon.gear.reversed_wiring = True
        daemon.command({"command": "engage"})
        daemon.command({"command": "adjust", "degrees": 20.0})  # asks for starboard rudder at once
        wait_for(lambda: any(e.alarm.value == "steering_failure" for e in daemon.supervisor.events), 15)

    run_in_process(daemon, actions)
    failure = next(e for e in daemon.supervisor.events if e.alarm.value == "steering_failure")
    assert failure.raised and "wrong direction" in failure.reason


def test_ctl_reaches_a_running_daemon(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from minorsky.daemon.cli import main

    daemon = Daemon(write_config(tmp_path), notifier=RecordingNotifier())
    codes: dict[str, int] = {}
    socket_path = str(tmp_path / "ctl.sock")

    def actions() -> None:
        wait_for(lambda: ready_to_engage(daemon), 10)
        codes["engage"] = main(["ctl", "--socket", socket_path, "engage"])
        codes["adjust"] = main(["ctl", "--socket", socket_path, "adjust", "-10"])
        codes["bad"] = main(["ctl", "--socket", socket_path, "heading", "north"])
        codes["track"] = main(["ctl", "--socket", socket_path, "track", "90"])  # no radio compass here

    run_in_process(daemon, actions)
    assert codes == {"engage": 0, "adjust": 0, "bad": 2, "track": 1}
    out = capsys.readouterr()
    assert '"mode": "auto"' in out.out and "no radio bearing" in out.out and "not a number" in out.err


def test_daemon_records_its_voyage_in_mcap(tmp_path: Path) -> None:
    from minorsky.daemon.recorder import read_messages

    record_dir = tmp_path / "log"
    daemon = Daemon(write_config(tmp_path, daemon_extra=f'record_dir = "{record_dir}"'), notifier=RecordingNotifier())

    def actions() -> None:
        wait_for(lambda: ready_to_engage(daemon), 10)
        daemon.command({"command": "engage"})
        time.sleep(2.0)

    run_in_process(daemon, actions)
    files = sorted(record_dir.glob("*.mcap"))
    assert len(files) == 1
    messages = list(read_messages(files[0]))
    topics = {topic for topic, _, _ in messages}
    assert {"state", "readings"} <= topics
    states = [payload for topic, _, payload in messages if topic == "state"]
    assert len(load_recording(record_dir).ticks) >= 40  # every tick, ~20 Hz (the full state every 10 s)
    assert states[-1]["mode"] == "auto" and states[-1]["m_term"] is not None
    # The last recorded state is the one the daemon had when it stopped: nothing lost on a clean stop.
    assert states[-1]["set_heading"] == pytest.approx(daemon.assembly.loop.set_heading_value)
    assert daemon.recorder.stats.dropped == 0


def test_a_full_disk_stops_recording_with_an_alarm_never_steering(tmp_path: Path, monkeypatch) -> None:
    import errno

    import minorsky.daemon.recorder as recorder_module

    def no_space(path):
        raise OSError(errno.ENOSPC, "No space left on device", str(path))

    monkeypatch.setattr(recorder_module, "_open_stream", no_space)
    daemon = Daemon(write_config(tmp_path, daemon_extra=f'record_dir = "{tmp_path / "log"}"'), notifier=RecordingNotifier())
    seen: dict[str, object] = {}

    def actions() -> None:
        wait_for(lambda: ready_to_engage(daemon), 10)
        daemon.command({"command": "engage"})
        ticks = daemon.timing.ticks
        time.sleep(1.5)
        seen["ticks"] = daemon.timing.ticks - ticks
        seen["mode"] = daemon.mode.value

    run_in_process(daemon, actions)
    alarms = [e for e in daemon.supervisor.events if e.alarm.value == "recorder"]
    assert len(alarms) == 1 and alarms[0].raised and "No space left" in alarms[0].reason
    assert seen["mode"] == "auto" and seen["ticks"] >= 25  # steering went on at ~20 Hz
