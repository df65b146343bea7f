"""Telemetry for a ground station (QGroundControl, MAVProxy): a TickOutput on a MAVLink link.

`publish()` runs on the control thread: it copies a few floats into a bounded queue when a
message is due, and returns. The HEARTBEAT is queued from there too, so a stuck control loop
stops the heartbeat and the ground station sees the autopilot go silent. A sender thread encodes
and writes; when the queue is full the oldest entries are dropped and counted. A failed message
is logged and the sender goes on; should the sender thread be gone anyway, `publish()` raises,
and the daemon cuts this output off with the OUTPUT alarm.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from minorsky.drivers.loop_guard import LoopGuard
from minorsky.drivers.mavlink.link import MavlinkLink, mavlink
from minorsky.drivers.mavlink.pwm import PwmCalibration
from minorsky.drivers.worker import WorkerThread

log = logging.getLogger(__name__)

QUEUE_LENGTH = 256
UINT32 = 0xFFFFFFFF
STATUSTEXT_CHARS = 50
CUSTOM_MODES = {"standby": 0, "auto": 1, "track": 2, "follow_up": 3, "non_follow_up": 4}
FAILSAFE_ALARMS = ("no_heading", "steering_failure", "gear_link")
_F = mavlink  # the flags below are long names
ENGAGED_FLAGS = _F.MAV_MODE_FLAG_SAFETY_ARMED | _F.MAV_MODE_FLAG_AUTO_ENABLED | _F.MAV_MODE_FLAG_STABILIZE_ENABLED
MANUAL_FLAGS = _F.MAV_MODE_FLAG_SAFETY_ARMED | _F.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
SENSORS = _F.MAV_SYS_STATUS_SENSOR_3D_GYRO | _F.MAV_SYS_STATUS_SENSOR_3D_MAG | _F.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS


@dataclass(frozen=True, slots=True)
class Heartbeat:
    mode: str
    failsafe: bool
    heading_ok: bool
    rate_ok: bool
    gear_ok: bool
    load: float            # tick duration / period


@dataclass(frozen=True, slots=True)
class Telemetry:
    time: float            # s, daemon time
    heading: float | None  # rad
    rate: float | None     # rad/s
    set_heading: float | None
    reference_heading: float | None
    heading_error: float | None
    rudder: float | None   # rad


@dataclass(frozen=True, slots=True)
class StatusText:
    severity: int
    text: str


def custom_mode(mode: str) -> int:
    return CUSTOM_MODES.get(mode, 0)


class GroundStation:
    """The TickOutput: HEARTBEAT and SYS_STATUS at heartbeat_rate_hz; ATTITUDE, VFR_HUD,
    NAV_CONTROLLER_OUTPUT, NAMED_VALUE_FLOAT HDG_ERR and SERVO_OUTPUT_RAW at telemetry_rate_hz;
    a STATUSTEXT for every alarm raised or cleared."""

    name = "mavlink"

    def __init__(self, link: MavlinkLink, calibration: PwmCalibration, channel: int,
                 telemetry_rate_hz: float, heartbeat_rate_hz: float, speed: float) -> None:
        self.link, self.calibration, self.channel = link, calibration, channel
        self.telemetry_period, self.heartbeat_period = 1.0 / telemetry_rate_hz, 1.0 / heartbeat_rate_hz
        self.speed = speed
        self.autopilot = mavlink.MAV_AUTOPILOT_GENERIC if link.component_id == 1 else mavlink.MAV_AUTOPILOT_INVALID
        self._queue: deque[Heartbeat | Telemetry | StatusText] = deque(maxlen=QUEUE_LENGTH)
        self._wake = threading.Event()
        self._worker = WorkerThread(self._run, "mavlink-gcs", wake=self._wake.set)
        self._next_heartbeat = -math.inf
        self._next_telemetry = -math.inf
        self._statustext_id = 0
        self.dropped = 0
        self.sent = 0
        self.sender_cpu_s = 0.0
        self._guard = LoopGuard("MAVLink ground-station sender")
        self._workers: dict[str, Callable[[], bool]] = {}

    def watch(self, name: str, alive: Callable[[], bool]) -> None:
        """Another MAVLink thread (a link's reader, the request worker) whose death `publish()` reports."""
        self._workers[name] = alive

    # --- TickOutput -----------------------------------------------------------------------------
    def start(self) -> None:
        self._worker.start()

    def close(self) -> None:
        self._worker.stop()

    def publish(self, snapshot: Any) -> None:
        if self._worker.started:   # started (after the drivers, so the watched threads run too)
            if not self._worker.alive:
                raise RuntimeError("the MAVLink ground-station sender thread has stopped")
            for name, alive in self._workers.items():
                if not alive():
                    raise RuntimeError(f"the MAVLink {name} thread has stopped")
        now = snapshot.time
        for event in snapshot.events:
            verb = "ALARM" if event.raised else "cleared"
            source = f" {event.source}" if event.source else ""
            severity = mavlink.MAV_SEVERITY_CRITICAL if event.raised else mavlink.MAV_SEVERITY_INFO
            self._put(StatusText(severity, f"{verb} {event.alarm.value}{source}: {event.reason}"))
        if now >= self._next_heartbeat:
            self._next_heartbeat = max(self._next_heartbeat + self.heartbeat_period, now)
            alarms = snapshot.active_alarms
            self._put(Heartbeat(
                mode=snapshot.mode,
                failsafe=snapshot.heading_source is None or any(a in alarms for a in FAILSAFE_ALARMS),
                heading_ok=snapshot.heading_source is not None, rate_ok="rate_gyro_failure" not in alarms,
                gear_ok="steering_failure" not in alarms and "gear_link" not in alarms,
                load=(snapshot.tick_duration or 0.0) / snapshot.tick_period))
        if now >= self._next_telemetry:
            self._next_telemetry = max(self._next_telemetry + self.telemetry_period, now)
            estimate, control = snapshot.result.estimate, snapshot.result.control_input
            reference = snapshot.result.reference
            self._put(Telemetry(
                time=now, heading=None if estimate is None else estimate.heading,
                rate=None if estimate is None else estimate.rate, set_heading=snapshot.set_heading,
                reference_heading=None if reference is None else reference.heading,
                heading_error=None if control is None else control.heading_error, rudder=snapshot.rudder))

    def say(self, severity: int, text: str) -> None:
        """A STATUSTEXT from any thread (the parameter and command handlers' refusals)."""
        self._put(StatusText(severity, text))

    def _put(self, item: Heartbeat | Telemetry | StatusText) -> None:
        if len(self._queue) == QUEUE_LENGTH:
            self.dropped += 1
        self._queue.append(item)
        self._wake.set()

    # --- the sender thread ----------------------------------------------------------------------
    def _run(self) -> None:
        cpu = time.thread_time()
        while not self._worker.stopping:
            self._wake.wait(0.5)
            self._wake.clear()
            try:
                self.flush()
            except Exception:  # noqa: BLE001 — logged by the guard; the heartbeat must go on
                self._guard.failed("sending")
        self.sender_cpu_s = time.thread_time() - cpu

    def flush(self) -> None:
        while True:
            try:
                item = self._queue.popleft()
            except IndexError:
                return
            for encode in self._messages(item):
                if self.link.send(encode):
                    self.sent += 1

    def _messages(self, item: Heartbeat | Telemetry | StatusText) -> list[Any]:
        if isinstance(item, Heartbeat):
            return [lambda mav: self._heartbeat(mav, item), lambda mav: self._sys_status(mav, item)]
        if isinstance(item, StatusText):
            return self._statustext(item)
        return self._telemetry(item)

    def _heartbeat(self, mav: Any, beat: Heartbeat) -> Any:
        flags = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if beat.mode in ("auto", "track"):
            flags |= ENGAGED_FLAGS
        elif beat.mode in ("follow_up", "non_follow_up"):
            flags |= MANUAL_FLAGS
        if beat.failsafe:
            status = mavlink.MAV_STATE_CRITICAL
        else:
            status = mavlink.MAV_STATE_STANDBY if beat.mode == "standby" else mavlink.MAV_STATE_ACTIVE
        return mav.heartbeat_encode(mavlink.MAV_TYPE_SURFACE_BOAT, self.autopilot, flags, custom_mode(beat.mode), status)

    def _sys_status(self, mav: Any, beat: Heartbeat) -> Any:
        health = ((mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO if beat.rate_ok else 0)
                  | (mavlink.MAV_SYS_STATUS_SENSOR_3D_MAG if beat.heading_ok else 0)
                  | (mavlink.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS if beat.gear_ok else 0))
        load = int(max(0.0, min(1.0, beat.load)) * 1000)
        errors = min(self.link.rejects.count, 65535)
        drops = min(self.dropped, 10000)
        return mav.sys_status_encode(SENSORS, SENSORS, health, load, 0, -1, -1, drops, errors, 0, 0, 0, 0)

    def _telemetry(self, t: Telemetry) -> list[Any]:
        boot_ms = int(t.time * 1000) & UINT32
        time_usec = int(t.time * 1e6) & UINT32   # SERVO_OUTPUT_RAW.time_usec is a uint32: it wraps (71 min)
        messages: list[Any] = []
        if t.heading is not None:
            yaw = math.remainder(t.heading, 2.0 * math.pi)
            rate = t.rate or 0.0
            heading_deg = int(round(math.degrees(t.heading))) % 360
            messages.append(lambda mav: mav.attitude_encode(boot_ms, 0.0, 0.0, yaw, 0.0, 0.0, rate))
            messages.append(lambda mav: mav.vfr_hud_encode(0.0, self.speed, heading_deg, 0, 0.0, 0.0))
        if t.set_heading is not None:
            target = int(round(math.degrees(t.set_heading))) % 360
            nav = target if t.reference_heading is None else int(round(math.degrees(t.reference_heading))) % 360
            messages.append(lambda mav: mav.nav_controller_output_encode(0.0, 0.0, nav, target, 0, 0.0, 0.0, 0.0))
        if t.heading_error is not None:
            error = math.degrees(t.heading_error)
            messages.append(lambda mav: mav.named_value_float_encode(boot_ms, b"HDG_ERR", error))
        if t.rudder is not None:
            servos = [0] * 16
            servos[min(self.channel, 16) - 1] = self.calibration.pwm(t.rudder)
            messages.append(lambda mav: mav.servo_output_raw_encode(time_usec, 0, *servos))
        return messages

    def _statustext(self, item: StatusText) -> list[Any]:
        data = item.text.encode("ascii", errors="replace")
        if len(data) <= STATUSTEXT_CHARS:
            return [lambda mav: mav.statustext_encode(item.severity, data)]
        # MAVLink 2: a longer text goes in 50-byte chunks sharing one id.
        self._statustext_id = self._statustext_id % 65535 + 1
        ident = self._statustext_id
        chunks = [data[i:i + STATUSTEXT_CHARS] for i in range(0, len(data), STATUSTEXT_CHARS)]
        return [lambda mav, c=chunk, n=seq: mav.statustext_encode(item.severity, c, ident, n)
                for seq, chunk in enumerate(chunks)]
