"""The rudder behind a flight controller: an angle gear ordering its servo output over MAVLink.

`order()` only stores the angle and wakes the sender thread, so the control tick never waits on
the link; the sender writes it at once and re-sends the latest order at `order_rate_hz` while
engaged (a flight controller drops an RC override that is not renewed). Orders stop on STANDBY,
when the loop stops ordering for `order_timeout_s`, and while the flight controller is not
answering.

Only `rc_override` (the default) can hand the rudder back: an override of 0 releases the channel
to the RC radio, and the flight controller drops an override that is not renewed (RC_OVERRIDE_TIME),
so a crashed daemon releases it too. `actuator` cannot: DO_SET_ACTUATOR NaN means "no change",
and the servo holds its last position; so with `actuator` `released` stays False once we have
ordered, and nothing pretends otherwise.

With `actuator` every order is a command the flight controller answers with COMMAND_ACK (from
its own system and component). Refusals (REFUSALS_FOR_ALARM in a row) and silence — orders
going out and none ACCEPTED for ACK_TIMEOUT_S — report the gear-link fault, logged at ERROR; the
next ACCEPTED ack clears it.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Callable
from typing import Any

from minorsky.drivers.loop_guard import LoopGuard
from minorsky.drivers.mavlink.link import MavlinkLink, mavlink
from minorsky.drivers.mavlink.pwm import PwmCalibration
from minorsky.drivers.mavlink.settings import RudderOutputSection
from minorsky.drivers.worker import WorkerThread

log = logging.getLogger(__name__)

RELEASE_REPEATS = 3          # a release is sent this many times (UDP may lose one)
REFUSALS_FOR_ALARM = 3       # consecutive refused actuator commands before the alarm
ACK_TIMEOUT_S = 1.0          # actuator orders sent and none ACCEPTED for this long: the FC is not taking them
UINT16_MAX = 65535

AlarmReport = Callable[[bool, str], None]   # (bad, reason) for the gear-link alarm


class MavlinkGear:
    """A SteeringGear (steering = "angle") through DO_SET_ACTUATOR or RC_CHANNELS_OVERRIDE."""

    steering = "angle"

    def __init__(self, link: MavlinkLink, settings: RudderOutputSection, calibration: PwmCalibration,
                 target: tuple[int, int], report: AlarmReport = lambda bad, reason: None,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.link, self.settings, self.calibration = link, settings, calibration
        self.target = target
        self.report, self.clock = report, clock
        self._lock = threading.Lock()
        self._wake = threading.Event()
        self._worker = WorkerThread(self._run, "mavlink-gear", wake=self._wake.set)
        self._order: float | None = None
        self._order_time = -1e9
        self._released = True
        self._release_pending = 0
        self.link_ok = True                 # set by the flight-controller watch
        self.sent = 0                       # orders written
        self.releases = 0
        self.acks: dict[int, int] = {}      # COMMAND_ACK result → count, for DO_SET_ACTUATOR
        self._refusals = 0
        self._unacked_since: float | None = None   # first actuator order sent since the last ACCEPTED ack
        self._last_accepted: float | None = None   # clock time of the last ACCEPTED ack
        self._ack_fault: str | None = None          # the gear-link fault reported (refusals or silence)
        self.last_send_time: float | None = None   # monotonic, of the latest order written (bench)
        self._guard = LoopGuard("MAVLink rudder sender")
        link.on("COMMAND_ACK", self._on_ack)

    @property
    def can_release(self) -> bool:
        return self.settings.method == "rc_override"

    # --- SteeringGear -------------------------------------------------------------------------
    def order(self, value: float) -> None:
        if not math.isfinite(value):
            log.error("non-finite rudder order %r ignored", value)
            return
        with self._lock:
            self._order, self._order_time, self._released = value, self.clock(), False
            self._release_pending = 0
        self._wake.set()

    def hold(self) -> None:
        # The servo holds its last output; we just stop renewing it.
        with self._lock:
            self._order = None

    def release(self) -> None:
        with self._lock:
            ordered = not self._released
            self._order = None
            if self.can_release:
                self._released, self._release_pending = True, RELEASE_REPEATS
        if ordered and not self.can_release:
            log.warning("rudder output 'actuator' cannot be released: the servo holds its last position")
        self._wake.set()

    @property
    def released(self) -> bool:
        with self._lock:
            return self._released

    def set_link_ok(self, ok: bool) -> None:
        if ok == self.link_ok:
            return
        self.link_ok = ok
        if not ok:
            log.error("flight controller not answering: rudder orders stop")
        self._wake.set()

    # --- the sender thread ----------------------------------------------------------------------
    def start(self) -> None:
        self._worker.start()

    def stop(self) -> None:
        self._worker.stop()
        # The daemon releases just before it stops us: send what is pending before the link closes.
        while self._releases_pending():
            self.send_due()

    def _releases_pending(self) -> bool:
        with self._lock:
            return self._release_pending > 0

    def _run(self) -> None:
        period = 1.0 / self.settings.order_rate_hz
        while not self._worker.stopping:
            self._wake.wait(period)
            self._wake.clear()
            try:
                self.send_due()
            except Exception:  # noqa: BLE001 — logged by the guard; orders and releases must go on
                self._guard.failed("sending")

    def send_due(self) -> None:
        """Write what is due now: a release, the latest order, or nothing."""
        now = self.clock()
        with self._lock:
            order, order_time = self._order, self._order_time
            release = self._release_pending > 0
            if release:
                self._release_pending -= 1
            elif order is not None and now - order_time > self.settings.order_timeout_s:
                # The loop stopped ordering (stuck, or gone): stop by ourselves, as a real gear must.
                log.warning("no rudder order for %.1f s: %s", now - order_time,
                            "releasing the rudder output" if self.can_release else "orders stop (the servo holds)")
                self._order, order = None, None
                if self.can_release:
                    self._released, self._release_pending, release = True, RELEASE_REPEATS - 1, True
        if release:
            if self.link.send(self._release_message):
                self.releases += 1
            return
        if order is None or not self.link_ok:
            with self._lock:   # not ordering: silence from now on is not the FC ignoring us
                if self._ack_fault is None:
                    self._unacked_since = None
            return
        if self.link.send(lambda mav: self._order_message(mav, order)):
            self.sent += 1
            self.last_send_time = time.perf_counter()
            if self.settings.method == "actuator":
                self._check_acks(now)

    def _check_acks(self, now: float) -> None:
        with self._lock:
            if self._unacked_since is None:
                self._unacked_since = now
            silent = now - self._unacked_since
            if silent <= ACK_TIMEOUT_S or self._ack_fault is not None:
                return
            self._ack_fault = reason = (f"the flight controller has not acknowledged a rudder order "
                                        f"(DO_SET_ACTUATOR) for {silent:.1f} s")
        log.error("%s", reason)
        self.report(True, reason)

    # --- messages -------------------------------------------------------------------------------
    def _order_message(self, mav: Any, angle: float) -> Any:
        if self.settings.method == "actuator":
            return self._actuator(mav, self.calibration.normalised(angle))
        return self._override(mav, self.calibration.pwm(angle))

    def _release_message(self, mav: Any) -> Any:
        # rc_override only (actuator NaN would be "no change").
        # Channels 1–8: 0 releases to the RC radio; 9–18: UINT16_MAX − 1 does.
        return self._override(mav, 0 if self.settings.channel <= 8 else UINT16_MAX - 1)

    def _actuator(self, mav: Any, value: float) -> Any:
        params = [math.nan] * 6   # NaN: leave that actuator as it is
        params[self.settings.actuator - 1] = value
        return mav.command_long_encode(self.target[0], self.target[1], mavlink.MAV_CMD_DO_SET_ACTUATOR, 0,
                                       *params, float(self.settings.actuator_set))

    def _override(self, mav: Any, pwm: int) -> Any:
        # Other channels: UINT16_MAX (1–8) and 0 (9–18) mean "ignore this field".
        channels = [UINT16_MAX] * 8 + [0] * 10
        channels[self.settings.channel - 1] = pwm
        return mav.rc_channels_override_encode(self.target[0], self.target[1], *channels)

    def _on_ack(self, message: Any) -> None:
        if message.command != mavlink.MAV_CMD_DO_SET_ACTUATOR \
                or (message.get_srcSystem(), message.get_srcComponent()) != self.target:
            return
        result = int(message.result)
        self.acks[result] = self.acks.get(result, 0) + 1
        if result == mavlink.MAV_RESULT_ACCEPTED:
            with self._lock:
                self._last_accepted, self._unacked_since = self.clock(), None
                cleared, self._ack_fault = self._ack_fault is not None, None
            self._refusals = 0
            if cleared:
                log.info("the flight controller takes rudder orders again")
                self.report(False, "the flight controller takes rudder orders again")
            return
        self._refusals += 1
        if self._refusals == REFUSALS_FOR_ALARM:
            name = mavlink.enums["MAV_RESULT"][result].name if result in mavlink.enums["MAV_RESULT"] else str(result)
            with self._lock:
                first, self._ack_fault = self._ack_fault is None, f"refused ({name})"
            log.error("the flight controller refuses rudder orders: %s", name)
            if first:
                self.report(True, f"the flight controller refuses rudder orders ({name})")
