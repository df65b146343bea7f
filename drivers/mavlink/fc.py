"""The flight controller as a source of readings, and the watch on its silence.

ATTITUDE.yaw is the EKF's true heading (a gyrocompass-like source by default), yawspeed the rate
of turn, GLOBAL_POSITION_INT.hdg a second heading, and the servo output read back through the
PWM calibration the rudder angle. Each reading is stamped when it arrived, on the daemon's clock.
A heading field beyond its range (hdg > 35999 cdeg, other than 65535 "unknown") gives no reading
and is counted in `rejected["out_of_range"]`: wrapped, it would be a believable wrong heading.
"""

from __future__ import annotations

import logging
import math
import time
from collections import Counter
from collections.abc import Callable
from typing import Any

from minorsky.drivers.base import RawReading, ReadingSink
from minorsky.drivers.loop_guard import RejectLog
from minorsky.drivers.mavlink.link import MavlinkLink
from minorsky.drivers.mavlink.pwm import PwmCalibration
from minorsky.drivers.mavlink.settings import MavlinkSection

log = logging.getLogger(__name__)

UNKNOWN_HDG = 65535
MAX_HDG = 35999     # cdeg: GLOBAL_POSITION_INT.hdg is 0…359.99°


class FlightControllerWatch:
    """No HEARTBEAT or ATTITUDE from the flight controller for `timeout` s: the link is lost.

    Times are on the injected clock (the daemon's); the watch is idle until `start()`."""

    def __init__(self, timeout: float, on_change: Callable[[bool, str], None],
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.timeout = timeout
        self.on_change = on_change          # (lost, reason)
        self.clock = clock
        self.last_heard: float | None = None
        self.lost = False
        self.losses = 0

    def start(self) -> None:
        """The grace period (one timeout) starts when the link does, not when the backend was built."""
        self.last_heard = self.clock()

    def heard(self, now: float | None = None) -> None:
        self.last_heard = self.clock() if now is None else now

    def check(self, now: float) -> None:
        if self.last_heard is None:
            return  # not started yet
        silent = now - self.last_heard
        if not self.lost and silent > self.timeout:
            self.lost = True
            self.losses += 1
            log.error("flight controller silent for %.1f s", silent)
            self.on_change(True, f"no HEARTBEAT or ATTITUDE from the flight controller for {silent:.1f} s")
        elif self.lost and silent <= self.timeout:
            self.lost = False
            log.warning("flight controller answering again")
            self.on_change(False, "the flight controller answers again")


class MavlinkDriver:
    """The Driver of a MAVLink backend: runs its links; publishes the flight controller's readings."""

    name = "mavlink"

    def __init__(self, links: list[MavlinkLink], section: MavlinkSection, calibration: PwmCalibration,
                 watch: FlightControllerWatch | None, clock: Callable[[], float], epoch: float,
                 starts: list[Any] | None = None) -> None:
        self.links, self.section, self.calibration = links, section, calibration
        self.watch, self.clock, self.epoch = watch, clock, epoch
        self.starts = starts or []          # threads started and stopped with the links (the gear's sender)
        self.sink: ReadingSink | None = None
        self.published: Counter[str] = Counter()
        self.rejected: Counter[str] = Counter()
        self._rejects = RejectLog("MAVLink flight controller", log)
        self.target = (section.fc_system, section.fc_component_id)
        if section.flight_controller:
            fc = links[0]
            for kind in ("ATTITUDE", "GLOBAL_POSITION_INT", "SERVO_OUTPUT_RAW", "ACTUATOR_OUTPUT_STATUS", "HEARTBEAT"):
                fc.on(kind, self._on_message)
            if watch is not None:
                fc.on_idle(watch.check)

    def start(self, sink: ReadingSink) -> None:
        self.sink = sink
        if self.watch is not None:
            self.watch.start()
        for link in self.links:
            link.start()
        for part in self.starts:
            part.start()

    def stop(self) -> None:
        for part in self.starts:
            part.stop()
        for link in self.links:
            link.stop()

    def _put(self, key: str, value: float) -> None:
        if self.sink is None or not math.isfinite(value):
            return
        self.sink.put(RawReading(key, value, self.clock() - self.epoch))
        self.published[key] += 1

    def _on_message(self, message: Any) -> None:
        if (message.get_srcSystem(), message.get_srcComponent()) != self.target:
            return
        kind = message.get_type()
        section = self.section
        if kind in ("HEARTBEAT", "ATTITUDE") and self.watch is not None:
            self.watch.heard()
        if kind == "ATTITUDE":
            if section.attitude_heading is not None:
                self._put(section.attitude_heading, message.yaw % (2.0 * math.pi))
            if section.rate_gyro:
                self._put("rate_gyro", message.yawspeed)
        elif kind == "GLOBAL_POSITION_INT":
            if section.position_heading is not None and message.hdg != UNKNOWN_HDG:
                if message.hdg > MAX_HDG:
                    self.rejected["out_of_range"] += 1
                    self._rejects.rejected("out of range", f"GLOBAL_POSITION_INT.hdg {message.hdg} cdeg")
                else:
                    self._put(section.position_heading, math.radians(message.hdg / 100.0))
        elif kind == "SERVO_OUTPUT_RAW" and section.rudder.feedback == "servo_output_raw":
            self._rudder(self._servo_pwm(message))
        elif kind == "ACTUATOR_OUTPUT_STATUS" and section.rudder.feedback == "actuator_output_status":
            index = section.rudder.channel - 1
            if message.active & (1 << index):
                self._rudder(float(message.actuator[index]))

    def _servo_pwm(self, message: Any) -> float | None:
        channel = self.section.rudder.channel
        if channel > 16 or message.port != 0:  # port 0 carries servos 1–16
            return None
        return float(getattr(message, f"servo{channel}_raw"))

    def _rudder(self, pwm: float | None) -> None:
        angle = None if pwm is None else self.calibration.angle(pwm)
        if angle is not None:
            self._put("rudder_angle", angle)
