"""`minorsky run`: the daemon. A fixed-rate control tick on the monotonic clock, scheduled by
deadline; drivers on their own threads hand readings through one queue; modes, safe states,
signals (SIGTERM stops safely, SIGHUP reloads only a config that validates whole), systemd notify.
"""

from __future__ import annotations

import logging
import math
import queue
import signal
import threading
import time
from datetime import datetime, timezone
from dataclasses import dataclass
from enum import Enum
from pathlib import Path
from typing import Any

from minorsky.daemon import assemble, helm, steering_modes
from minorsky.daemon.helm import CommandError, Mode
from minorsky.daemon.alarms import AlarmEvent, AlarmId
from minorsky.daemon.backends import make_drivers
from minorsky.daemon.closed_loop import ClosedLoop, TickResult
from minorsky.daemon.commands import CommandServer, PendingCommand
from minorsky.daemon.config import Config, ConfigError, VesselProfile, load_config, load_vessel, vessel_path
from minorsky.daemon.estimator_history import EstimatorHistory
from minorsky.daemon.notify import SystemdNotifier
from minorsky.daemon.persistence import clear_running, load_learned, mark_running, previous_run, save_learned
from minorsky.daemon.recorder import FlightRecorder
from minorsky.daemon.recording import TickRecording, new_run_id, open_recorder, recorded_setup
from minorsky.daemon.snapshot import AutopilotLimits, TickSnapshot
from minorsky.daemon.sources import ReadingMapper
from minorsky.daemon.stability import UnstableGainsError, check_gains_or_raise
from minorsky.daemon.gyro_check import PERSISTENCE_S, WINDOW_S
from minorsky.daemon.supervision import RATE_SOURCE, Supervisor, alarm_limits
from minorsky.daemon.timing import LoopTiming
from minorsky.drivers.nmea0183.output import AlarmState, NmeaOutput, autopilot_sentences
from minorsky.daemon.track import RadioTrack
from minorsky.drivers.base import RawReading
from minorsky.estimation.health import DISAGREES, FROZEN_VALUE
from minorsky.estimation.readings import Measures, Reading

log = logging.getLogger(__name__)
# A gyro found to disagree with the compass went wrong about this long before the verdict: the
# mismatch must stand past its limit for PERSISTENCE_S, and it spans a window of WINDOW_S.
GYRO_CHECK_EVIDENCE_S = PERSISTENCE_S + WINDOW_S

TIME_QUANTUM_S = 0.001  # daemon times on a 1 ms grid: intervals repeat, so the filter's
                        # discretisation cache hits instead of an expm per reading
LEARNED_SAVE_INTERVAL_S = 600.0
STALL_SOURCE = "control_loop"  # the watchdog alarm's source when the loop-watchdog thread reports a stall
# [daemon] keys read once, at start (drivers, links, the recorder, source supervision): a reload
# cannot swap them. The same for the source-health keys of [alarms].
RESTART_SECTIONS = ("drivers", "steering_gear", "nmea", "nmea_output", "can", "mavlink", "zenoh", "control_socket",
                    "state_dir", "record_dir", "record_file_mb", "record_budget_mb", "record_flush_s", "record_file_s",
                    "record_state_s", "heading_sources", "heading_timeout_s", "rate_timeout_s")
RESTART_ALARM_KEYS = ("frozen_time_s", "max_consecutive_rejects", "recovery_time_s", "readmit_filter_s",
                      "readmit_hold_s")
RESTART_SOURCE = "restart"   # the watchdog alarm's source for a previous run that did not stop cleanly
STATUS_LOG_EVERY = 10  # status intervals between status lines in the log (journal)
RECORDER_CLOSE_TIMEOUT_S = 10.0  # at shutdown: room for the footer and a slow fsync


class GyroStanding(Enum):
    """The rate gyro's standing with the daemon, tick to tick."""

    VALID = "valid"
    DROPPED = "dropped"        # not valid: silent, stuck, flagged — or never yet valid
    DISAGREED = "disagreed"    # dropped for disagreeing with the compass: its bias is in doubt when it is back


@dataclass(slots=True)
class Assembly:
    """Everything built from one validated config, so that SIGHUP can swap it whole or not at all."""

    config_path: Path
    config: Config
    profile: VesselProfile
    loop: ClosedLoop
    mapper: ReadingMapper


def running_config(fresh: Config, running: Config) -> Config:
    """`fresh` with what applies only after a restart as it runs in `running`: the estimator, the
    simulator, the daemon's RESTART_SECTIONS and the alarms' RESTART_ALARM_KEYS."""
    return fresh.model_copy(update={
        "estimator": running.estimator, "sim": running.sim,
        "daemon": fresh.daemon.model_copy(update={key: getattr(running.daemon, key) for key in RESTART_SECTIONS}),
        "alarms": fresh.alarms.model_copy(update={key: getattr(running.alarms, key) for key in RESTART_ALARM_KEYS}),
    })


def build(config_path: Path, learned: dict[str, float] | None = None, running: Config | None = None) -> Assembly:
    """Load, validate and assemble; raises ConfigError or UnstableGainsError and builds nothing else.

    With `running` (a reload) what applies only after a restart is taken from it before anything
    is designed (`running_config`): the gains and the sea-state schedule are designed for the
    estimator that keeps running (its wave frequency, its learned σ_w and floor), not for one the
    file names but nothing runs."""
    config = load_config(config_path)
    if running is not None:
        config = running_config(config, running)
    profile = load_vessel(vessel_path(config, config_path))
    law = config.control.law
    A, B = assemble.minorsky_form(profile)
    controller = assemble.controller(config, profile, law)
    # Check what is flown: a designed second-class law carries the lag compensation (p += n·T2)
    # and its rate or error filters; the first class has none.
    rate_filter = getattr(controller, "rate_filter", 0.0) if law == "second" else 0.0
    fade_in = getattr(controller, "rate_filter_fade_in", 0.0) > 0.0
    check_gains_or_raise(A, B, controller.gains, assemble.lags(config), law, rate_filter, fade_in=fade_in,
                         error_filters=getattr(controller, "error_filters", (0.0, 0.0)))
    estimator = assemble.estimator(config, profile, initial_gyro_bias=(learned or {}).get("gyro_bias", 0.0))
    loop = ClosedLoop(
        estimator=estimator,
        controller=controller,
        reference=assemble.course_reference(config, profile),
        feedforward=assemble.feedforward(profile),
        mapper=assemble.reading_mapper(config),
        steering=profile.rudder.steering,
    )
    return Assembly(config_path, config, profile, loop, loop.mapper)


class Daemon:
    def __init__(self, config_path: Path, notifier: SystemdNotifier | None = None,
                 duration: float | None = None) -> None:
        self.config_path = config_path
        self.notifier = notifier or SystemdNotifier.from_environment()
        self.duration = duration
        self.clock = time.monotonic
        state_dir = load_config(config_path).daemon.state_dir
        self.state_dir = Path(state_dir) if state_dir else None
        learned = load_learned(self.state_dir) if self.state_dir else {}
        self.assembly = build(config_path, learned)
        # Discretise once for every interval the loop will see (1 ms grid up to two ticks), so
        # no tick pays for a matrix exponential at sea.
        period_ms = int(1000.0 / self.assembly.config.control.rate_hz)
        for interval_ms in range(1, 2 * period_ms + 1):
            self.assembly.loop.estimator.discrete_step(interval_ms * TIME_QUANTUM_S)
        self.readings: queue.SimpleQueue[RawReading] = queue.SimpleQueue()
        self.mode = Mode.STANDBY
        self.last_seen: dict[str, float] = {}
        self.invalid: dict[str, int] = {}
        self.follow_up_angle = 0.0
        self.jog: tuple[float, float] | None = None  # (direction ±1, until)
        # A rate gear held this tick for want of a fresh rudder angle (the reason), and whether
        # the steering failure it raises is up (steering_modes.report_rudder_feedback).
        self.rudder_feedback_missing: str | None = None
        self.rudder_feedback_alarm = False
        # With no valid heading (steering_modes.steer_auto): since when, and what the helm does
        # (steering_modes: dead reckoning, trim, holding, midships) since when.
        self.no_heading_since: float | None = None
        self.no_heading_action: str | None = None
        self.no_heading_action_since: float | None = None
        self.no_heading_trim: float | None = None  # rad, −δ̂_d when it was lost: the rudder to go straight with
        self.track: RadioTrack | None = None
        self.radio: tuple[float, float] | None = None  # (time, relative bearing) of the latest radio reading
        self.last_result: TickResult | None = None
        self._stop_requested = False
        self._reload_requested = False
        self._restart_alarm = False   # the previous run's unclean end is alarmed (_report_previous_run)
        config = self.assembly.config
        self.supervisor = Supervisor(config, self.assembly.profile)
        self.estimator_history = EstimatorHistory.for_frozen_time(config.alarms.frozen_time_s)
        self._gyro_standing = GyroStanding.DROPPED
        self._drift_taken_back = -math.inf  # the latest found drift's time the estimate was taken back for
        self.last_tick_duration: float | None = None
        self.last_tick_end = self.clock()
        self._stall_watch: threading.Thread | None = None
        self.timing = LoopTiming(1.0 / config.control.rate_hz)
        self.epoch = self.clock()
        # One queue for every command path (the local socket, Zenoh, MAVLink): all run on the control thread.
        self.command_queue: queue.SimpleQueue[PendingCommand] = queue.SimpleQueue()
        built = make_drivers(config, self.assembly.profile, self.epoch, self.clock, self.command_queue,
                             self.supervisor.alarms.report)
        self.drivers, self.gear, self.outputs = built.drivers, built.gear, built.outputs
        self.recorder: FlightRecorder | None = None
        self.recording: TickRecording | None = None  # what the recorder gets each tick (daemon/recording.py)
        self.run_id = new_run_id()  # in every file's header: replay keeps this start's files apart from others'
        self._learned = dict(learned)  # what the estimator started from, for the header after a reload
        self._reloads = 0
        if config.daemon.record_dir:
            setup = recorded_setup("daemon", config, self.assembly.profile, self.gear.steering, learned,
                                   run=self.run_id)
            self.recorder = open_recorder(config, setup, on_error=self._recording_failed)
            self.recording = TickRecording(self.recorder, state_interval=config.daemon.record_state_s)
        output = config.daemon.nmea_output
        self.nmea_output = None if output is None else NmeaOutput(
            host=output.host, port=output.port, serial_port=output.serial_device, baud=output.baud)
        socket_path = config.daemon.control_socket
        self.commands = CommandServer(Path(socket_path), self.command_queue) if socket_path else None

    # --- lifecycle -------------------------------------------------------------------------
    def _install_signal_handlers(self) -> None:
        def stop(signum: int, _frame: Any) -> None:
            log.info("signal %s: stopping", signal.Signals(signum).name)
            self._stop_requested = True

        def reload(_signum: int, _frame: Any) -> None:
            self._reload_requested = True

        self._previous_handlers = {
            signum: signal.signal(signum, handler)
            for signum, handler in ((signal.SIGTERM, stop), (signal.SIGINT, stop), (signal.SIGHUP, reload))
        }

    def request_stop(self) -> None:
        self._stop_requested = True

    def run(self) -> int:
        self._install_signal_handlers()
        for driver in self.drivers:
            driver.start(self.readings)
        if self.commands is not None:
            self.commands.start()
        for output in self.outputs:
            output.start()
        self._report_previous_run()
        self._stall_watch = threading.Thread(target=self._watch_for_stalls, name="loop-watchdog", daemon=True)
        self._stall_watch.start()
        self.notifier.ready()
        self.notifier.status("STANDBY")
        log.info("minorsky running in STANDBY: %s, %s", self.config_path, self.assembly.profile.vessel.name)
        started = datetime.now(timezone.utc).isoformat(timespec="seconds")
        self._mark_run(started)
        clean = False
        try:
            self._loop()
            clean = True
        except Exception as err:
            # The process ends with it (systemd restarts the daemon, in STANDBY); the marker tells
            # the next start what happened, so the owner gets an alarm rather than a silent STANDBY.
            self._mark_run(started, fault=f"{type(err).__name__}: {err}")
            raise
        finally:
            try:
                self._shutdown()
            except Exception as err:
                if clean:
                    self._mark_run(started, fault=f"at the stop: {type(err).__name__}: {err}")
                    clean = False
                raise
            finally:
                for signum, handler in self._previous_handlers.items():
                    signal.signal(signum, handler)
                if clean and self.state_dir is not None:
                    try:
                        clear_running(self.state_dir)
                    except OSError as err:
                        log.error("cannot remove the run marker in %s: %s", self.state_dir, err)
        return 0

    def _mark_run(self, started: str, fault: str | None = None) -> None:
        """The run marker in state_dir (persistence.mark_running); an unwritable disk is logged, never fatal."""
        if self.state_dir is None:
            return
        try:
            mark_running(self.state_dir, started, fault)
        except OSError as err:
            log.error("cannot write the run marker in %s: %s", self.state_dir, err)

    def _report_previous_run(self) -> None:
        """A run that did not stop cleanly before this one raises the watchdog alarm (source
        "restart") until the helm is next taken out of STANDBY: the autopilot dropped out."""
        if self.state_dir is None:
            return
        previous = previous_run(self.state_dir)
        if previous is not None:
            log.error("%s; started in STANDBY", previous)
            self.supervisor.alarms.report(AlarmId.WATCHDOG, RESTART_SOURCE, True, f"{previous}; started in STANDBY")
            self._restart_alarm = True

    def _loop(self) -> None:
        period = self.timing.period
        watchdog = self.notifier.watchdog_interval()
        next_watchdog = next_status = next_log = next_save = next_output = deadline = self.clock()
        started = deadline
        while not self._stop_requested:
            time.sleep(max(0.0, deadline - self.clock()))
            tick_start = self.clock()
            if self._reload_requested:
                self._reload_requested = False
                self.reload()
            self._serve_commands()
            self.tick(_quantised(tick_start - self.epoch), period)
            finished = self.clock()
            self.last_tick_end = finished
            self.last_tick_duration = finished - tick_start
            if self.timing.record(finished - tick_start, tick_start - deadline):
                log.warning("control tick overran: %.1f ms > %.1f ms", 1e3 * (finished - tick_start), 1e3 * period)
            # The watchdog is pinged from the loop itself, so a stuck loop gets restarted.
            if watchdog is not None and finished >= next_watchdog:
                self.notifier.watchdog()
                next_watchdog = finished + watchdog
            if self.nmea_output is not None and finished >= next_output:
                self._publish_nmea()
                next_output = finished + 1.0 / self.assembly.config.daemon.nmea_output.rate_hz
            if finished >= next_status:
                line = self.status_line()
                self.notifier.status(line)
                interval = self.assembly.config.daemon.status_interval_s
                if finished >= next_log:
                    log.info("%s", line)
                    next_log = finished + STATUS_LOG_EVERY * interval
                next_status = finished + interval
            if self.state_dir is not None and finished >= next_save + LEARNED_SAVE_INTERVAL_S:
                self._save_learned()
                next_save = finished
            if self.duration is not None and finished - started >= self.duration:
                break
            deadline += period
            if deadline < finished:  # missed ticks are skipped, keeping the phase
                deadline += period * math.ceil((finished - deadline) / period)

    def _watch_for_stalls(self) -> None:
        """The watchdog alarm: a stuck loop cannot raise its own, so this thread does.

        (systemd restarts the daemon too, since the loop's WATCHDOG pings stop.)"""
        stalled_since: float | None = None
        while not self._stop_requested:
            timeout = self.supervisor.alarms.limits.watchdog_timeout  # a reload may change it
            time.sleep(min(0.25, timeout / 4))
            now = self.clock()
            silent = now - self.last_tick_end
            # Logged at once from here (the stalled loop can log nothing); the alarm itself is
            # reported to the monitor, which raises it on the first tick that runs again, so the
            # status, telemetry and the recording show it, and clears it once this thread sees
            # the ticks resume.
            if silent > timeout and stalled_since is None:
                stalled_since = self.last_tick_end
                reason = f"no control tick for {silent:.1f} s (limit {timeout:g} s)"
                log.error("ALARM watchdog: %s", reason)
                self.supervisor.alarms.report(AlarmId.WATCHDOG, STALL_SOURCE, True, reason)
            elif (silent <= timeout and stalled_since is not None
                  and self.supervisor.alarms.is_raised(AlarmId.WATCHDOG, STALL_SOURCE)):
                # (Cleared only once a tick has raised it: else a stall that ended between a
                # tick's alarm evaluation and this check would never be shown.)
                reason = f"control ticks resumed after {self.last_tick_end - stalled_since:.1f} s"
                log.warning("watchdog: %s", reason)
                self.supervisor.alarms.report(AlarmId.WATCHDOG, STALL_SOURCE, False, reason)
                stalled_since = None

    def _recording_failed(self, reason: str) -> None:
        """From the recorder's thread: recording stops or is interrupted; steering goes on."""
        stopped = self.recorder is None or self.recorder.error is not None  # None: it failed while opening
        # Not every failure stops it: a recording directory removed under it is re-made, and
        # recording goes on in a new file. That is its own alarm (source "interrupted"), so a
        # later real stop raises a fresh one with its own reason rather than hiding behind it.
        if stopped:
            self.supervisor.alarms.report(AlarmId.RECORDER, None, True, f"recording stopped: {reason}")
        else:
            self.supervisor.alarms.report(AlarmId.RECORDER, "interrupted", True,
                                          f"recording interrupted, goes on in a new file: {reason}")

    def _record_tick(self, snapshot: TickSnapshot) -> None:
        if self.recording is None:
            return  # stopped after an error
        try:
            self.recording.tick(snapshot)  # inputs, state, commands, mode, alarms: what replay needs
        except Exception as err:  # noqa: BLE001 — a recording bug must not end the control loop
            log.exception("flight recording failed on the control tick and is stopped; steering goes on")
            self.recording = None
            if self.recorder is not None:
                self.recorder.close(timeout=0.0)  # the writer finishes the file on its own thread
            self.supervisor.alarms.report(AlarmId.RECORDER, None, True, f"recording stopped: {err!r}")

    def snapshot(self, now: float, result: TickResult, events: list[AlarmEvent]) -> TickSnapshot:
        loop, profile = self.assembly.loop, self.assembly.profile
        return TickSnapshot(
            time=now, mode=self.mode.value, heading_source=self.supervisor.selected,
            set_heading=loop.set_heading_value, rudder=loop.rudder_angle, result=result, events=tuple(events),
            active_alarms={alarm.value: event.reason for alarm, event in self.supervisor.alarms.active.items()},
            sources=dict(self.supervisor.statuses),
            limits=AutopilotLimits(math.radians(profile.rudder.max_deg), math.radians(profile.rudder.rate_deg_s),
                                   self.supervisor.alarms.limits.off_heading_limit),
            tick_duration=self.last_tick_duration, tick_period=self.timing.period,
            gear_released=bool(getattr(self.gear, "released", False)))

    def _publish(self, snapshot: TickSnapshot) -> None:
        for output in list(self.outputs):
            try:
                output.publish(snapshot)
            except Exception:  # noqa: BLE001 — a broken output must not take the helm with it
                log.exception("output %s failed and is stopped; steering goes on", output.name)
                self.outputs.remove(output)
                self.supervisor.alarms.report(AlarmId.OUTPUT, output.name, True, f"output {output.name} failed")

    def _publish_nmea(self) -> None:
        """The autopilot for a chartplotter; `publish` never blocks the tick (a slow client is dropped)."""
        assert self.nmea_output is not None
        if self.nmea_output.died:
            # Its sender thread ended: cut it off with the OUTPUT alarm, as a failing tick output is.
            log.error("NMEA 0183 output: the sender thread has ended; the output is stopped, steering goes on")
            self.supervisor.alarms.report(AlarmId.OUTPUT, "nmea0183", True, "NMEA 0183 output's sender thread has ended")
            self.nmea_output.close()
            self.nmea_output = None
            return
        loop = self.assembly.loop
        estimate = loop.estimator.estimate()
        if estimate is None:
            return
        active = self.supervisor.alarms.active
        alarms = [AlarmState(alarm.value, event.reason) for alarm, event in active.items()]
        limits = self.supervisor.alarms.limits
        for line in autopilot_sentences(
                heading=estimate.heading, rate=estimate.rate, rudder=loop.rudder_angle, mode=self.mode.value,
                set_heading=loop.set_heading_value, rudder_limit=math.radians(self.assembly.profile.rudder.max_deg),
                off_heading_limit=limits.off_heading_limit, off_heading=AlarmId.OFF_HEADING in active, alarms=alarms):
            self.nmea_output.publish(line)

    def _shutdown(self) -> None:
        self._stop_requested = True  # also ends the loop watchdog when the run ended by its duration
        if self._stall_watch is not None:
            self._stall_watch.join(timeout=1.0)
        try:
            self._stop_helm_and_links()
        finally:
            self._close_recording()

    def _stop_helm_and_links(self) -> None:
        # Hold, then release: the rudder stays where it is and the gear is free for the helmsman.
        self.gear.hold()
        self.gear.release()
        self.notifier.stopping()
        for driver in self.drivers:
            driver.stop()
        if self.commands is not None:
            self.commands.stop()
        for output in self.outputs:
            output.close()
        if self.nmea_output is not None:
            self.nmea_output.close()
        if self.state_dir is not None:
            self._save_learned()
        stats = self.timing.stats()
        if stats is not None:
            log.info("loop: %d ticks, %d overruns, tick p50 %.2f ms p99 %.2f ms max %.2f ms, jitter p99 %.2f ms",
                     stats.ticks, stats.overruns, 1e3 * stats.duration_p50, 1e3 * stats.duration_p99,
                     1e3 * stats.duration_max, 1e3 * stats.jitter_p99)

    def _close_recording(self) -> None:
        """The last of the recording and the file's footer, whatever the other shutdown steps did."""
        try:
            if self.recording is not None:
                self.recording.flush()  # the unfinished batch of readings, the last tick's state
        finally:
            if self.recorder is not None:
                self.recorder.close(timeout=RECORDER_CLOSE_TIMEOUT_S)  # nothing recorded is lost on a clean stop

    def _save_learned(self) -> None:
        assert self.state_dir is not None
        estimate = self.assembly.loop.estimator.estimate()
        if estimate is None:
            return
        try:
            save_learned(self.state_dir, {"gyro_bias": estimate.gyro_bias})
        except OSError as err:  # a full or read-only disk must never stop the steering
            log.error("cannot save learned values in %s: %s", self.state_dir, err)

    def _reload_build(self, running: Config | None, context: str) -> Assembly | None:
        """build() for a reload, or None with the reason logged: the running config stays."""
        try:
            return build(self.config_path, running=running)
        except (ConfigError, UnstableGainsError) as err:
            log.error("reload refused, keeping the running config: %s%s", context, err)
        except Exception:  # noqa: BLE001 — a reload must never stop the helm; logged with its traceback
            log.exception("reload refused, keeping the running config: building %s %sfailed", self.config_path, context)
        return None

    def reload(self) -> None:
        """SIGHUP: apply the new config only if all of it validates, both as the next start will
        build it and with what applies only after a restart as it runs now; otherwise keep the old one."""
        self.notifier.reloading()
        old = self.assembly
        # As the next start will build it (a reload must not accept a file the daemon cannot start
        # with), then with what changes only at a restart as it runs now.
        as_next_start = self._reload_build(None, "")
        fresh = None if as_next_start is None else self._reload_build(
            old.config, "with the running estimator and drivers (they change only at a restart) ")
        if as_next_start is None or fresh is None:
            self.notifier.ready()
            return
        on_file = as_next_start.config
        changed = [f"daemon.{key}" for key in RESTART_SECTIONS
                   if getattr(old.config.daemon, key) != getattr(on_file.daemon, key)]
        changed += [f"alarms.{key}" for key in RESTART_ALARM_KEYS
                    if getattr(old.config.alarms, key) != getattr(on_file.alarms, key)]
        changed += [section for section in ("estimator", "sim")
                    if getattr(old.config, section) != getattr(on_file, section)]
        if changed:
            # Drivers, links, the recorder and the estimator keep running as they are, and the new
            # gains were designed for them (build's `running`).
            log.warning("reload: %s changed and apply only after a restart", ", ".join(changed))
        # fresh.config is the one that now runs: the new one, with what applies only after a
        # restart as it was; the recording and the status name it, so a replay flies what flew.
        # Keep what the running estimator knows and the set heading; take the new gains and limits.
        fresh.loop.estimator = old.loop.estimator
        fresh.loop.rudder_angle = old.loop.rudder_angle
        fresh.loop.ordered_angle = old.loop.ordered_angle
        fresh.loop.heading_source = old.loop.heading_source
        old_card, new_card = old.mapper.card, fresh.mapper.card
        if old_card is not None and new_card is not None and old_card.time_constant == new_card.time_constant:
            # The card's lagged rate carries on: started afresh, the magnetic heading would jump by τ·L(r).
            fresh.mapper.card = old_card   # fresh.loop.mapper is the same mapper
        self.assembly = fresh
        # Source health and active alarms carry on; new alarm limits apply from now.
        self.supervisor.alarms.limits = alarm_limits(fresh.config)
        self.supervisor.card_lag = fresh.config.lags.magnetic_card_s
        if self.mode in (Mode.AUTO, Mode.TRACK) and old.loop.set_heading_value is not None:
            fresh.loop.engage(old.loop.set_heading_value)
        self.timing.period = 1.0 / fresh.config.control.rate_hz
        if self.recording is not None:
            # Recorded before the next tick, and the header of every later file: replay sees the reload.
            self._reloads += 1
            self.recording.reloaded(recorded_setup("daemon", fresh.config, fresh.profile, self.gear.steering,
                                                   self._learned, run=self.run_id, generation=self._reloads))
        log.info("reloaded %s", self.config_path)
        self.notifier.ready()

    # --- the tick --------------------------------------------------------------------------
    def _drain(self, now: float) -> list[Reading]:
        mapped: list[Reading] = []
        mapper = self.assembly.mapper
        while True:
            try:
                raw = self.readings.get_nowait()
            except queue.Empty:
                break
            raw = RawReading(raw.source, raw.value, _quantised(min(raw.time, now)), raw.valid)
            reading = mapper.map_one(raw.source, raw.value, raw.time) if raw.valid else None
            if raw.valid and mapper.impossible(raw.source, raw.value):
                # Refused by the mapper: the source's health counts it as an invalid reading, so
                # an instrument that keeps sending nonsense is failed over like a flagged one.
                raw = RawReading(raw.source, raw.value, raw.time, False)
            if not raw.valid:
                self.invalid[raw.source] = self.invalid.get(raw.source, 0) + 1
            if self.recording is not None:
                self.recording.drained(raw, reading)  # as drained: replay feeds exactly these
            self.supervisor.observe(raw, reading)
            if raw.source == "radio_bearing" and raw.valid and math.isfinite(raw.value):
                self.radio = (raw.time, raw.value)
            if reading is not None:
                mapped.append(reading)
        mapped.sort(key=lambda r: r.time)
        return mapped

    def heading_valid(self, now: float | None = None) -> bool:
        """A healthy heading source is selected (as of the last tick)."""
        return self.supervisor.selected is not None

    def _take_back_a_frozen_compass(self, lost: str, now: float) -> None:
        """The last heading source is lost for a frozen value: the estimate it pulled meanwhile is
        taken back to before the frozen run (daemon/estimator_history.py), for the dead reckoning."""
        status = self.supervisor.statuses.get(lost)
        since = self.supervisor.health[lost].unchanged_since
        if status is None or status.reason != FROZEN_VALUE or since is None:
            return  # silent, flagged invalid or gated out: its readings did not reach the estimate
        if self.assembly.config.daemon.dead_reckoning_s <= 0.0:
            return  # no dead reckoning to steer by it (and recordings from before both replay as made)
        self.estimator_history.rewind(self.assembly.loop.estimator, since, now)

    def _take_back_a_gyro_drift(self, now: float) -> None:
        """The estimator found a step in the gyro's bias this tick: it is taken back to before the step
        with the bias moved as found, and given the readings since (the rudder the law wound on against
        the gyro's turn is then known at once for what it does)."""
        found = self.assembly.loop.estimator.drift_found
        if found is None or found.time <= self._drift_taken_back:
            return
        self._drift_taken_back = found.time
        self.estimator_history.rewind(self.assembly.loop.estimator, found.since, now, without=None,
                                      bias_correction=found.correction)

    def _take_back_a_faulty_gyro(self, now: float) -> None:
        """The rate gyro is dropped for a frozen value or for disagreeing with the compass: what it
        pulled meanwhile (the rate, the disturbance it was balanced by, the heading) is taken back
        to before it went wrong, and the compass and rudder readings since are given again."""
        status = self.supervisor.statuses.get(RATE_SOURCE)
        if status is None or not self.assembly.config.daemon.gyro_fault_rewind:
            return
        if status.reason == FROZEN_VALUE:
            since = self.supervisor.health[RATE_SOURCE].unchanged_since
        elif status.reason == DISAGREES and status.since is not None:
            since = status.since - GYRO_CHECK_EVIDENCE_S
        else:
            return  # silent or flagged invalid: its readings did not reach the estimate
        if since is not None:
            self.estimator_history.rewind(self.assembly.loop.estimator, since, now, without=Measures.RATE)

    def orders_the_law(self) -> bool:
        """The gear is given the law's order this tick: a valid heading, or dead reckoning on the rate gyro."""
        return self.no_heading_since is None or self.no_heading_action == steering_modes.DEAD_RECKONING

    def rate_valid(self, now: float | None = None) -> bool:
        return self.supervisor.rate_valid()

    def radio_fresh(self, now: float) -> bool:
        return self.radio is not None and now - self.radio[0] <= self.assembly.config.daemon.radio_timeout_s

    def tick(self, now: float, dt: float) -> TickResult:
        loop = self.assembly.loop
        readings = self._drain(now)
        previous = self.supervisor.selected
        selected = self.supervisor.select(now, loop.estimator.estimate())
        if selected != previous:
            # A fail-over or hand-back: the new source's next reading is the reference, if it lies within
            # the heading monitor's limit of the estimate (a change through no source at all: none).
            loop.estimator.take_next(selected if previous is not None else None,
                                     self.supervisor.alarms.limits.heading_monitor_limit)
            if selected is None and previous is not None:
                self._take_back_a_frozen_compass(previous, now)
        # Steer by one heading source, the highest-priority healthy one; the others are watched
        # (heading monitor) but do not pull the estimate — except while the estimator rejects the
        # steering source's readings by a wide margin (a jump): then the other listed healthy ones are heard, so the
        # estimator can tell a faulty jump (the others still fit: it keeps rejecting, and health
        # fails it over) from a real one (nothing else fits: it re-acquires). A rate gyro found
        # unhealthy (stuck, silent, flagged invalid) stops feeding it: the compass alone still
        # gives α, α', α''.
        supervisor = self.supervisor
        rate_valid = supervisor.rate_valid()
        if rate_valid:
            if self._gyro_standing is GyroStanding.DISAGREED:
                loop.estimator.doubt_bias()  # readmitted: its bias may have stepped (that may be why it disagreed)
            self._gyro_standing = GyroStanding.VALID
        elif self._gyro_standing is GyroStanding.VALID:
            self._take_back_a_faulty_gyro(now)
            # Only a gyro dropped for disagreeing has its bias in doubt when it is back: one silent for
            # a few seconds kept its bias (doubted, it erred by up to 0.9°/s after a 3 s silence: review).
            status = supervisor.statuses.get(RATE_SOURCE)
            disagreed = status is not None and status.reason == DISAGREES
            self._gyro_standing = GyroStanding.DISAGREED if disagreed else GyroStanding.DROPPED
        card = supervisor.card = loop.mapper.card
        if card is not None:
            # The card's lag is taken out with the gyro only while its health trusts it (from the next
            # reading on); the comparisons of a magnetic heading follow what the mapper gave them.
            card.trust_rate(rate_valid)
            supervisor.card_compensated = card.active(now)
        disputed = supervisor.disputed(selected)
        healthy = [name for name in supervisor.priorities
                   if name in supervisor.statuses and supervisor.statuses[name].healthy]
        # With two compasses that could refute each other the estimator keeps one gate, the soft one
        # (every reading past it rejected, as before the soft zone): the dispute and fail-over below
        # were built on that, and three reviews of softer rules each found a case where a jump or a
        # faulty witness took the helm, or a healthy compass was failed over in a heavy sea — also
        # with the soft zone left to the rate gyro alone (docs/steering-benchmark.md, seventh
        # session). A lone compass gets the soft zone: nobody could refute it.
        loop.estimator.one_gate = len(healthy) >= 2
        readings = [r for r in readings
                    if (r.measures is not Measures.HEADING or r.source == selected
                        or (disputed and r.source in supervisor.priorities and supervisor.statuses[r.source].healthy))
                    and (r.measures is not Measures.RATE or rate_valid)]
        result = loop.tick_readings(now, dt, readings)
        self.estimator_history.record(now, loop.estimator, readings)
        self._take_back_a_gyro_drift(now)
        self.last_result = result
        steering_modes.steer(self, now, result)
        if (self._restart_alarm and self.mode is not Mode.STANDBY
                and self.supervisor.alarms.is_raised(AlarmId.WATCHDOG, RESTART_SOURCE)):
            self.supervisor.alarms.report(AlarmId.WATCHDOG, RESTART_SOURCE, False, f"taken out of STANDBY ({self.mode.value})")
            self._restart_alarm = False
        steering = self.mode in (Mode.AUTO, Mode.TRACK)
        events = self.supervisor.after_tick(now, result, engaged=steering,
                                            orders_gear=steering and self.orders_the_law(),
                                            rudder_angle=loop.rudder_angle, tick_duration=self.last_tick_duration,
                                            tick_period=self.timing.period)
        if self.mode in (Mode.AUTO, Mode.TRACK) and any(
                e.raised and e.alarm is AlarmId.STEERING_FAILURE for e in events):
            # The rudder does not follow (reversed wiring, a stalled or stuck gear): ordering more
            # makes it worse. Stop ordering, release the gear to the helmsman; the alarm stays up.
            log.error("steering failure while engaged: STANDBY, gear released")
            helm.carry_out(self, {"command": "standby"})
        if self.recorder is not None or self.outputs:
            snapshot = self.snapshot(now, result, events)
            if self.recorder is not None:
                self._record_tick(snapshot)
            self._publish(snapshot)
        return result

    # --- commands --------------------------------------------------------------------------
    def _serve_commands(self) -> None:
        while True:
            try:
                pending: PendingCommand = self.command_queue.get_nowait()
            except queue.Empty:
                return
            at = self.clock() - self.epoch  # what the command sees as now (replay needs it)
            try:
                reply = {"ok": True, **self.command(pending.request)}
            except CommandError as err:
                reply = {"ok": False, "error": str(err)}
            except Exception as err:  # noqa: BLE001 — a bug in one command must not stop the helm
                log.exception("command %r failed", pending.request)
                reply = {"ok": False, "error": f"internal error: {type(err).__name__}: {err}"}
            pending.answer(reply)
            if self.recording is not None:
                self.recording.command(at, pending.request, reply)

    def command(self, request: dict[str, Any]) -> dict[str, Any]:
        """Carry out one command (on the control thread); raises CommandError with the reason."""
        return helm.carry_out(self, request)

    def status(self) -> dict[str, Any]:
        return helm.status(self)

    def status_line(self) -> str:
        return helm.status_line(self)


def _quantised(seconds: float) -> float:
    return round(seconds / TIME_QUANTUM_S) * TIME_QUANTUM_S
