"""One CAN bus through python-can: a reader thread, sending from any thread, reconnecting.

The adapter may disappear (a USB adapter pulled, the interface down, bus-off): every python-can,
OS or serial error closes the bus, raises the CAN_BUS alarm through `report_alarm`, and the
reader thread opens it again with backoff; the alarm clears once it is back. Error frames are
counted and raise the alarm while they keep coming. Nothing here ever raises into a caller:
`send` returns False while the bus is down.

A malformed received line (slcan: serial noise, a cut line; python-can's parser raises
IndexError/ValueError, or a frame arrives with fewer data bytes than its DLC) is one bad frame,
not a lost adapter: it is dropped, counted (`malformed`) and logged rate-limited. Only
`MALFORMED_LOST_AFTER` of them in a row (a wrong baud rate, a device that is not an adapter)
declare the bus lost. Any other error in one iteration is caught by a LoopGuard; should the
reader thread end anyway, the bus reports not connected and the CAN_BUS alarm goes up.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass

import can

from minorsky.drivers.loop_guard import LoopGuard, RejectLog
from minorsky.drivers.worker import WorkerThread

log = logging.getLogger(__name__)

RECV_TIMEOUT_S = 0.1          # bounds how long stop() waits for the reader
ERROR_FRAME_CLEAR_S = 2.0     # the error-frame alarm clears after this long without one
STATE_CHECK_S = 1.0           # how often the controller state (bus-off) is polled

# (bad, reason): raise (True) or clear (False) the CAN_BUS alarm
AlarmReporter = Callable[[bool, str], None]
FrameListener = Callable[[can.Message, float], None]  # (frame, receive time on the caller's clock)
BusFactory = Callable[[], can.BusABC]
_BUS_ERRORS = (can.CanError, OSError, ValueError)  # pyserial's SerialException is an OSError
# python-can's slcan parser on a short or garbled line ("T1234", a non-hex digit): the adapter is
# still there, the line is bad. (A non-UTF-8 byte comes wrapped in a CanOperationError, see _malformed_cause.)
_MALFORMED = (IndexError, ValueError)
MALFORMED_LOST_AFTER = 20     # malformed lines in a row: not line noise but an adapter we cannot read
FAILED_LOST_AFTER = 5         # unexpected reader errors in a row: reopen the bus (and say so)


@dataclass(slots=True)
class Backoff:
    """Reconnect delays: initial, doubling to `maximum`, reset when a connection succeeds."""

    initial: float = 0.2
    maximum: float = 5.0
    _next: float = 0.0

    def failed(self) -> float:
        self._next = self.initial if self._next == 0.0 else min(self._next * 2.0, self.maximum)
        return self._next

    def succeeded(self) -> None:
        self._next = 0.0


def python_can_factory(interface: str, channel: str, bitrate: int) -> BusFactory:
    def open_bus() -> can.BusABC:
        if interface == "slcan":
            return can.Bus(interface="slcan", channel=channel, bitrate=bitrate)
        # socketcan takes its bitrate from `ip link`; virtual has none.
        return can.Bus(interface=interface, channel=channel, receive_own_messages=False)
    return open_bus


class CanBus:
    """A python-can bus with a reader thread; listeners get every data frame with its stamp."""

    def __init__(self, factory: BusFactory, description: str, report_alarm: AlarmReporter | None = None,
                 clock: Callable[[], float] = time.monotonic, backoff: Backoff | None = None) -> None:
        self.factory = factory
        self.description = description
        self.report_alarm = report_alarm or (lambda bad, reason: None)
        self.clock = clock
        self.backoff = backoff or Backoff()
        self.counts: Counter[str] = Counter()
        self.muted = False  # fault injection (an emulated device gone bus-off): nothing in or out
        self._listeners: list[FrameListener] = []
        self._on_connect: list[Callable[[], None]] = []
        self._bus: can.BusABC | None = None
        self._send_lock = threading.Lock()
        self._worker = WorkerThread(self._run, f"can-{description}", logger=log)
        self._last_error_frame: float | None = None
        self._bus_off = False
        self._alarm_reason: str | None = None
        self._malformed_run = 0                     # malformed lines since the last good one
        self._malformed_log = RejectLog(f"CAN bus {description}", log)
        self._guard = LoopGuard(f"CAN bus {description} reader", log)
        self._reader_ended = False

    @classmethod
    def from_settings(cls, interface: str, channel: str, bitrate: int, **kwargs: object) -> CanBus:
        return cls(python_can_factory(interface, channel, bitrate), f"{interface} {channel}", **kwargs)  # type: ignore[arg-type]

    # --- wiring ------------------------------------------------------------------------------
    def add_listener(self, listener: FrameListener) -> None:
        """Called on the reader thread for every extended data frame (not before start())."""
        self._listeners.append(listener)

    def on_connect(self, callback: Callable[[], None]) -> None:
        """Called on the reader thread each time the bus (re)opens: a node claims its address again."""
        self._on_connect.append(callback)

    @property
    def running(self) -> bool:
        return self._worker.started

    @property
    def connected(self) -> bool:
        # A reader that died reads nothing and reconnects nothing: not connected, whatever _bus says.
        return self._bus is not None and not self._worker.died

    # --- sending -----------------------------------------------------------------------------
    def send(self, arbitration_id: int, data: bytes) -> bool:
        """Send one extended frame; False (counted) if the bus is down or the send failed."""
        if self._worker.died:
            self._reader_died()
        if self.muted:
            self.counts["muted"] += 1
            return False
        message = can.Message(arbitration_id=arbitration_id, data=data, is_extended_id=True)
        with self._send_lock:
            bus = self._bus
            if bus is None:
                self.counts["send_while_down"] += 1
                return False
            try:
                bus.send(message, timeout=0.05)
            except can.CanOperationError as error:
                # A full transmit queue is the bus being busy, not the adapter gone.
                self.counts["send_errors"] += 1
                if "closed" not in str(error).lower():
                    log.debug("%s: send failed: %s", self.description, error)
                    return False
                self._lost(bus, f"send failed: {error}")
                return False
            except _BUS_ERRORS as error:
                self.counts["send_errors"] += 1
                self._lost(bus, f"send failed: {error}")
                return False
        self.counts["frames_out"] += 1
        return True

    # --- the reader thread -------------------------------------------------------------------
    def start(self) -> None:
        self._reader_ended = False
        self._worker.start()

    def stop(self) -> None:
        self._worker.stop()   # warns if the reader did not stop in time
        with self._send_lock:
            bus, self._bus = self._bus, None
        if bus is not None:
            self._shutdown(bus)

    def _alarm(self, bad: bool, reason: str) -> None:
        if bad and self._alarm_reason != reason:
            log.error("%s: %s", self.description, reason)
        if bad or self._alarm_reason is not None:
            self.report_alarm(bad, reason)
        self._alarm_reason = reason if bad else None

    def _shutdown(self, bus: can.BusABC) -> None:
        try:
            bus.shutdown()
        except _BUS_ERRORS as error:
            log.debug("%s: shutdown: %s", self.description, error)

    def _lost(self, bus: can.BusABC, reason: str) -> None:
        # Called with or without the send lock; only the first caller for this bus acts.
        if self._bus is not bus:
            return
        self._bus = None
        self.counts["lost"] += 1
        self._alarm(True, f"CAN bus {self.description} lost: {reason}")
        self._shutdown(bus)

    def _open(self) -> bool:
        try:
            bus = self.factory()
        except _BUS_ERRORS as error:
            delay = self.backoff.failed()
            self._alarm(True, f"CAN bus {self.description} unavailable: {error}")
            self._worker.wait(delay)
            return False
        with self._send_lock:
            self._bus = bus
        self.backoff.succeeded()
        if self.counts["opened"]:
            self.counts["reconnects"] += 1
        self.counts["opened"] += 1
        log.info("%s: open", self.description)
        self._alarm(False, f"CAN bus {self.description} open")
        for callback in self._on_connect:
            callback()
        return True

    def _run(self) -> None:
        try:
            next_state_check = 0.0
            failed_run = 0
            while not self._worker.stopping:
                try:
                    next_state_check = self._step(next_state_check)
                    failed_run = 0
                except Exception as error:  # noqa: BLE001 - counted, logged, and alarmed if it repeats
                    self._guard.failed("a receive iteration")
                    failed_run += 1
                    bus = self._bus
                    if failed_run >= FAILED_LOST_AFTER and bus is not None:
                        failed_run = 0
                        self._lost(bus, f"the reader failed {FAILED_LOST_AFTER} times in a row: {error!r}")
                    self._worker.wait(RECV_TIMEOUT_S)   # a fault that repeats must not spin
        finally:
            if not self._worker.stopping:
                self._reader_died()

    def _step(self, next_state_check: float) -> float:
        """One receive: returns when the controller state is next polled."""
        bus = self._bus
        if bus is None:
            self._open()
            return next_state_check
        try:
            message = bus.recv(RECV_TIMEOUT_S)
        except _MALFORMED as error:
            self._malformed(bus, error, None)
            return next_state_check
        except (can.CanError, OSError) as error:
            cause = _malformed_cause(error)
            if cause is not None:
                # python-can's slcan keeps the undecodable bytes in its line buffer, so every later
                # line would fail too: drop them (the attribute is private; absent elsewhere).
                buffer = getattr(bus, "_buffer", None)
                if isinstance(buffer, bytearray):
                    buffer.clear()
                self._malformed(bus, cause, None)
            else:
                self._lost(bus, f"receive failed: {error}")
            return next_state_check
        now = self.clock()
        if now >= next_state_check:
            next_state_check = now + STATE_CHECK_S
            self._check_state(bus, now)
        if message is None:
            return next_state_check
        if message.is_error_frame:
            self.counts["error_frames"] += 1
            self._last_error_frame = now
            self._alarm(True, f"CAN bus {self.description}: error frames")
            return next_state_check
        if not message.is_remote_frame and not message.is_fd and len(message.data) != message.dlc:
            # slcan passes a cut line on with its DLC but fewer bytes: a listener would decode garbage.
            self._malformed(bus, None, message)
            return next_state_check
        self._malformed_run = 0
        if self.muted or not message.is_extended_id or message.is_remote_frame:
            self.counts["ignored"] += 1
            return next_state_check
        self.counts["frames_in"] += 1
        self._dispatch(message, now)
        return next_state_check

    def _malformed(self, bus: can.BusABC, error: BaseException | None, message: can.Message | None) -> None:
        self.counts["malformed"] += 1
        self._malformed_run += 1
        if message is not None:
            detail = (f"frame {message.arbitration_id:08X} with DLC {message.dlc} "
                      f"but {len(message.data)} data bytes")
        else:
            detail = f"{type(error).__name__}: {error}"
        self._malformed_log.rejected("malformed line", detail)
        if self._malformed_run >= MALFORMED_LOST_AFTER:
            self._malformed_run = 0
            self._lost(bus, f"{MALFORMED_LOST_AFTER} malformed lines in a row (last: {detail})")

    def _reader_died(self) -> None:
        # The reader ended on its own (it should not: its iterations are guarded). Nothing is read
        # or reopened any more: the daemon must know (once).
        if self._reader_ended:
            return
        self._reader_ended = True
        self.counts["reader_died"] += 1
        self._alarm(True, f"CAN bus {self.description}: the reader thread has ended; nothing is received")

    def _check_state(self, bus: can.BusABC, now: float) -> None:
        try:
            bus_off = getattr(bus, "state", None) is can.BusState.ERROR
        except _BUS_ERRORS:  # some interfaces query the adapter for it
            bus_off = False
        if bus_off:
            self._bus_off = True
            self._alarm(True, f"CAN bus {self.description}: controller in error state (bus-off)")
            return
        errors_stopped = self._last_error_frame is not None and now - self._last_error_frame > ERROR_FRAME_CLEAR_S
        if errors_stopped:
            self._last_error_frame = None
        if self._alarm_reason is not None and (errors_stopped or self._bus_off) and self._last_error_frame is None:
            self._bus_off = False
            self._alarm(False, f"CAN bus {self.description}: error-free again")

    def _dispatch(self, message: can.Message, now: float) -> None:
        for listener in self._listeners:
            try:
                listener(message, now)
            except Exception:  # a bug in one listener must not stop the bus for the others
                self.counts["listener_errors"] += 1
                log.exception("%s: listener %r failed on frame %08X", self.description, listener,
                              message.arbitration_id)


def _malformed_cause(error: BaseException) -> BaseException | None:
    """The decode error behind a python-can read error (slcan decodes each line inside its
    error_check, so a non-UTF-8 byte becomes CanOperationError from UnicodeDecodeError)."""
    cause = error.__cause__
    return cause if isinstance(cause, UnicodeDecodeError) else None
