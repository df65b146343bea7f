"""An emulated flight controller on UDP loopback, driven by the simulated vessel in real time.

It takes rudder orders as a real one would — MAV_CMD_DO_SET_ACTUATOR (−1..1, answered with
COMMAND_ACK) or RC_CHANNELS_OVERRIDE (PWM through the same calibration; an override not renewed
for RC_OVERRIDE_TIMEOUT_S falls back to midships, as ArduPilot's RC_OVERRIDE_TIME) — into the
vessel's gear, and reports its EKF attitude (the vessel's gyrocompass and rate gyro samples) as
ATTITUDE, its servo output as SERVO_OUTPUT_RAW, and HEARTBEAT as an ArduPilot boat.
"""

from __future__ import annotations

import logging
import math
import time
from collections import Counter
from dataclasses import dataclass
from typing import Any

from minorsky.drivers.mavlink.link import MavlinkLink, mavlink
from minorsky.drivers.mavlink.pwm import PwmCalibration
from minorsky.drivers.nmea0183.emulator import RealTimeVessel
from minorsky.drivers.worker import WorkerThread

log = logging.getLogger(__name__)

RC_OVERRIDE_TIMEOUT_S = 1.0
STEP_HZ = 50.0


@dataclass(frozen=True, slots=True)
class EmulatorSettings:
    attitude_hz: float = 20.0
    servo_hz: float = 10.0
    channel: int = 1
    stop_answering_after: float | None = None   # s: then silent (the vessel goes on)


class EmulatedFlightController:
    def __init__(self, link: MavlinkLink, vessel: RealTimeVessel, calibration: PwmCalibration,
                 settings: EmulatorSettings = EmulatorSettings()) -> None:
        self.link, self.vessel, self.calibration, self.settings = link, vessel, calibration, settings
        self.counts: Counter[str] = Counter()
        self._override_time: float | None = None
        self._worker = WorkerThread(self._run, "emulated-fc")
        self._start = time.monotonic()
        link.on("COMMAND_LONG", self._on_command)
        link.on("RC_CHANNELS_OVERRIDE", self._on_override)

    @property
    def elapsed(self) -> float:
        return time.monotonic() - self._start

    @property
    def answering(self) -> bool:
        after = self.settings.stop_answering_after
        return after is None or self.elapsed < after

    # --- orders in ----------------------------------------------------------------------------
    def _on_command(self, message: Any) -> None:
        if message.target_system not in (0, self.link.system_id) or not self.answering:
            return
        if message.command != mavlink.MAV_CMD_DO_SET_ACTUATOR:
            self._ack(message, mavlink.MAV_RESULT_UNSUPPORTED)
            return
        value = getattr(message, f"param{min(self.settings.channel, 6)}")  # the actuator number
        if math.isfinite(value):
            self.vessel.rudder = self.calibration.angle_from_normalised(value)
            self.counts["actuator"] += 1
        else:
            self.counts["released"] += 1   # NaN: the output keeps its value, no longer ordered
        self._ack(message, mavlink.MAV_RESULT_ACCEPTED)

    def _ack(self, message: Any, result: int) -> None:
        self.link.send(lambda mav: mav.command_ack_encode(message.command, result, 0, 0,
                                                          message.get_srcSystem(), message.get_srcComponent()))

    def _on_override(self, message: Any) -> None:
        if message.target_system not in (0, self.link.system_id) or not self.answering:
            return
        pwm = getattr(message, f"chan{self.settings.channel}_raw")
        angle = self.calibration.angle(pwm) if 0 < pwm < 65534 else None
        if angle is None:
            self._override_time = None
            self.vessel.rudder = 0.0        # released to the (absent) RC radio: trim
            self.counts["released"] += 1
            return
        self.vessel.rudder = angle
        self._override_time = time.monotonic()
        self.counts["override"] += 1

    # --- reports out --------------------------------------------------------------------------
    def start(self) -> None:
        self._worker.start()

    def stop(self) -> None:
        self._worker.stop()

    def _run(self) -> None:
        period = 1.0 / STEP_HZ
        next_beat = next_attitude = next_servo = time.monotonic()
        while not self._worker.stopping:
            self.vessel.advance()
            now = time.monotonic()
            if self._override_time is not None and now - self._override_time > RC_OVERRIDE_TIMEOUT_S:
                self._override_time = None
                self.vessel.rudder = 0.0
                self.counts["override_timeout"] += 1
            if self.answering:
                if now >= next_beat:
                    next_beat = now + 1.0
                    self.link.send(lambda mav: mav.heartbeat_encode(
                        mavlink.MAV_TYPE_SURFACE_BOAT, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
                        mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_SAFETY_ARMED,
                        0, mavlink.MAV_STATE_ACTIVE))
                if now >= next_attitude:
                    next_attitude = max(next_attitude + 1.0 / self.settings.attitude_hz, now - period)
                    self._attitude()
                if now >= next_servo:
                    next_servo = max(next_servo + 1.0 / self.settings.servo_hz, now - period)
                    self._servo()
            self._worker.wait(period)

    def _attitude(self) -> None:
        heading, rate = self.vessel.latest("gyrocompass"), self.vessel.latest("rate_gyro")
        if heading is None or rate is None:
            return
        boot_ms = int(self.elapsed * 1000)
        self.link.send(lambda mav: mav.attitude_encode(boot_ms, 0.0, 0.0, math.remainder(heading, 2 * math.pi),
                                                       0.0, 0.0, rate))
        self.counts["attitude"] += 1

    def _servo(self) -> None:
        servos = [0] * 16
        servos[self.settings.channel - 1] = self.calibration.pwm(self.vessel.truth().rudder)
        usec = int(self.elapsed * 1e6) & 0xFFFFFFFF
        self.link.send(lambda mav: mav.servo_output_raw_encode(usec, 0, *servos))
        self.counts["servo"] += 1
