"""One pymavlink connection (MAVLink 2) with a reader thread, handlers by message type, a send lock.

pymavlink's connection is not thread-safe for sending (sequence numbers, signing), so every send
goes through `send` under one lock; only the reader thread reads. With signing on, a message
that is unsigned, signed with another key or replayed comes out of pymavlink as BAD_DATA
("Invalid signature"): it is counted and dropped here, never dispatched. The HMAC is checked
before pymavlink records the stream's timestamp, so a forged packet cannot push that timestamp
ahead and lock the real peer out. A handler that raises is logged (rate-limited); the reader
thread, and the flight-controller watch that runs on it, go on.

A read that fails (a serial adapter pulled, a TCP peer gone) closes the connection; the reader
opens it again every REOPEN_INTERVAL_S (a replugged adapter under the same path comes back) and
keeps calling the idle checks meanwhile. One outage is one ERROR line, then a reminder at most
every OUTAGE_LOG_INTERVAL_S, and an INFO line when messages come again. Other corrupt input
(BAD_DATA: a bad CRC, a cut frame) is counted and logged rate-limited per reason.
"""

from __future__ import annotations

import hashlib
import hmac
import logging
import os
import struct
import threading
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

os.environ.setdefault("MAVLINK20", "1")  # pymavlink picks its wire protocol at import: MAVLink 2
from pymavlink import mavutil  # noqa: E402

from minorsky.drivers.loop_guard import LoopGuard, RejectLog  # noqa: E402
from minorsky.drivers.mavlink.signing import SAVE_INTERVAL_S, RejectCounter, TimestampStore  # noqa: E402
from minorsky.drivers.worker import WorkerThread  # noqa: E402

log = logging.getLogger(__name__)

mavlink = mavutil.mavlink
if mavlink.WIRE_PROTOCOL_VERSION != "2.0":  # imported before us without MAVLINK20
    mavutil.set_dialect(mavutil.current_dialect)
    mavlink = mavutil.mavlink

READ_TIMEOUT_S = 0.1
REOPEN_INTERVAL_S = 2.0
OUTAGE_LOG_INTERVAL_S = 30.0   # while the link stays down, a reminder this often (not one per attempt)

Handler = Callable[[Any], None]
SEND_ERRORS = (OSError, struct.error, ValueError)   # the write failed, or a field out of its range
SIGNATURE_BYTES = 6


@dataclass(frozen=True, slots=True)
class Signing:
    key: bytes
    link_id: int
    timestamps: TimestampStore

    def __repr__(self) -> str:  # the key never reaches a log line
        return f"Signing(link_id={self.link_id}, timestamps={self.timestamps.path})"


class MavlinkLink:
    """A connection by pymavlink device string: udpin:, udpout:, tcp:, tcpin:, or a serial port."""

    def __init__(self, name: str, device: str, system_id: int, component_id: int, baud: int = 57600,
                 signing: Signing | None = None, clock: Callable[[], float] = time.monotonic) -> None:
        self.name, self.device, self.baud = name, device, baud
        self.clock = clock
        self.system_id, self.component_id = system_id, component_id
        self.signing = signing
        self.rejects = RejectCounter(name)
        self.received: Counter[str] = Counter()
        self.send_errors = 0
        self._handlers: dict[str, list[Handler]] = {}
        self._idle: list[Callable[[float], None]] = []
        self._connection: Any = None
        self._send_lock = threading.Lock()
        self._worker = WorkerThread(self._run, f"mavlink-{name}")
        self._last_save = clock()
        self._guard = LoopGuard(f"MAVLink {name}")
        self._bad_data = RejectLog(f"MAVLink {name}", log)
        self.reopens = 0                       # connections closed after a failed read
        self._next_open = -float("inf")        # no open attempt before this (clock time)
        self._outage_since: float | None = None
        self._outage_failures = 0
        self._outage_logged = -float("inf")

    # --- wiring -------------------------------------------------------------------------------
    def on(self, message_type: str, handler: Handler) -> None:
        """Call `handler(msg)` on the reader thread for each message of this type."""
        self._handlers.setdefault(message_type, []).append(handler)

    def on_idle(self, check: Callable[[float], None]) -> None:
        """Call `check(clock())` from the reader thread at least every READ_TIMEOUT_S."""
        self._idle.append(check)

    # --- life -----------------------------------------------------------------------------------
    def open(self) -> None:
        """Open the connection now; OSError (or ValueError for a bad device string) if it cannot."""
        connection = mavutil.mavlink_connection(self.device, baud=self.baud, source_system=self.system_id,
                                                source_component=self.component_id, autoreconnect=True)
        if self.signing is not None:
            connection.setup_signing(self.signing.key, sign_outgoing=True, allow_unsigned_callback=None,
                                     initial_timestamp=self.signing.timestamps.initial(), link_id=self.signing.link_id)
            connection.mav.check_signature = _hmac_first(self.signing.key, connection.mav.check_signature)
        self._connection = connection
        log.info("MAVLink %s: %s as %d/%d%s", self.name, self.device, self.system_id, self.component_id,
                 ", signed" if self.signing else "")

    @property
    def is_open(self) -> bool:
        return self._connection is not None

    @property
    def alive(self) -> bool:
        """The reader thread runs (False before start and after stop)."""
        return self._worker.alive

    def local_port(self) -> int | None:
        """The UDP/TCP port we are bound to (udpin with port 0 picks one)."""
        port = getattr(self._connection, "port", None)
        return port.getsockname()[1] if port is not None and hasattr(port, "getsockname") else None

    def start(self) -> None:
        self._worker.start()

    def stop(self) -> None:
        self._worker.stop()
        with self._send_lock:
            connection, self._connection = self._connection, None
        if connection is not None:
            self._save_timestamp(connection)
            connection.close()

    # --- sending --------------------------------------------------------------------------------
    def send(self, encode: Callable[[Any], Any]) -> bool:
        """`encode(mav)` returns a message; it is packed (signed) and written under the lock.
        False if the link is not open or the write failed (counted, never raised)."""
        with self._send_lock:
            connection = self._connection
            if connection is None:
                return False
            try:
                connection.mav.send(encode(connection.mav))
                return True
            except SEND_ERRORS as err:   # never raised into a sender loop: counted, logged rate-limited
                self.send_errors += 1
                if self.send_errors in (1, 10, 100) or self.send_errors % 1000 == 0:
                    log.warning("MAVLink %s: send failed (%d so far): %s", self.name, self.send_errors, err)
                return False

    # --- reading --------------------------------------------------------------------------------
    def _run(self) -> None:
        while not self._worker.stopping:
            try:
                self._step()
            except Exception:  # noqa: BLE001 — logged by the guard; the reader (and the FC watch) must go on
                self._guard.failed("reading")
                self._worker.wait(READ_TIMEOUT_S)

    def _step(self) -> None:
        if self._connection is None:
            now = self.clock()
            if now < self._next_open:
                self._call_idle()
                self._worker.wait(min(READ_TIMEOUT_S, self._next_open - now))
                return
            try:
                self.open()
            except (OSError, ValueError) as err:
                self._next_open = self.clock() + REOPEN_INTERVAL_S
                self._link_down(f"cannot open {self.device}: {err}")
                self._call_idle()
                return
        connection = self._connection
        if connection is None:  # stopped meanwhile
            return
        try:
            message = connection.recv_match(blocking=True, timeout=READ_TIMEOUT_S)
        except OSError as err:  # a serial adapter pulled, a TCP peer gone: close, reopen later
            self._close_failed(connection)
            self._link_down(f"read failed: {err}")
            message = None
        if message is not None:
            if self._outage_since is not None:
                log.info("MAVLink %s: receiving again after %.1f s", self.name, self.clock() - self._outage_since)
                self._outage_since = None
            self._dispatch(connection, message)
        self._call_idle()

    def _close_failed(self, connection: Any) -> None:
        """Drop a connection whose read failed; the next open is REOPEN_INTERVAL_S away."""
        with self._send_lock:
            if self._connection is connection:
                self._connection = None
        self.reopens += 1
        self._next_open = self.clock() + REOPEN_INTERVAL_S
        try:
            self._save_timestamp(connection)
            connection.close()
        except OSError as err:   # closing a vanished device may fail too; it is gone either way
            log.debug("MAVLink %s: close: %s", self.name, err)

    def _link_down(self, what: str) -> None:
        """One ERROR per outage, then a reminder every OUTAGE_LOG_INTERVAL_S."""
        now = self.clock()
        self._outage_failures += 1
        if self._outage_since is None:
            self._outage_since, self._outage_failures, self._outage_logged = now, 1, now
            log.error("MAVLink %s: %s; retrying every %.0f s", self.name, what, REOPEN_INTERVAL_S)
        elif now - self._outage_logged >= OUTAGE_LOG_INTERVAL_S:
            self._outage_logged = now
            log.error("MAVLink %s: still down after %.0f s (%d failed attempts): %s", self.name,
                      now - self._outage_since, self._outage_failures, what)

    def _call_idle(self) -> None:
        now = self.clock()
        for check in self._idle:
            try:
                check(now)
            except Exception:  # noqa: BLE001 — logged by the guard; the other checks still run
                self._guard.failed("an idle check")
        if self.signing is not None and now - self._last_save >= SAVE_INTERVAL_S and self._connection is not None:
            self._last_save = now
            self._save_timestamp(self._connection)

    def _dispatch(self, connection: Any, message: Any) -> None:
        kind = message.get_type()
        if kind == "BAD_DATA":
            if "signature" in str(getattr(message, "reason", "")):
                signing = connection.mav.signing
                # pymavlink counts a wrong signature in badsig_count; an unsigned message in neither.
                reason = "bad signature" if signing.badsig_count > self.rejects.by_reason.get("bad signature", 0) \
                    else "unsigned"
                self.rejects.reject(reason, kind=_message_name(getattr(message, "data", b"")))
            else:
                self.received["BAD_DATA"] += 1
                self._bad_data.rejected(_bad_data_reason(message),
                                        bytes(getattr(message, "data", b""))[:24].hex(" "))
            return
        self.received[kind] += 1
        for handler in self._handlers.get(kind, ()):
            try:
                handler(message)
            except Exception:  # noqa: BLE001 — logged by the guard; one bad message must not stop the reader
                self._guard.failed(f"the {kind} handler")

    def _save_timestamp(self, connection: Any) -> None:
        if self.signing is not None:
            self.signing.timestamps.save(int(connection.mav.signing.timestamp))


def _hmac_first(key: bytes, check: Callable[[bytearray, int, int], bool]) -> Callable[[bytearray, int, int], bool]:
    """pymavlink's check_signature stores the stream timestamp before it checks the HMAC: check it first."""
    def checked(msgbuf: bytearray, src_system: int, src_component: int) -> bool:
        expected = hashlib.sha256(key + bytes(msgbuf[:-SIGNATURE_BYTES])).digest()[:SIGNATURE_BYTES]
        if not hmac.compare_digest(expected, bytes(msgbuf[-SIGNATURE_BYTES:])):
            return False
        return check(msgbuf, src_system, src_component)
    return checked


def _bad_data_reason(message: Any) -> str:
    """pymavlink's BAD_DATA reason without its per-message detail ('invalid MAVLink CRC in msgID 0 0x1234…')."""
    reason = str(getattr(message, "reason", "")).lower()
    for known in ("crc", "prefix", "unknown mavlink message", "bad message"):
        if known in reason:
            return known
    return reason.split(" in ")[0][:40] or "bad data"


def _message_name(data: bytes | bytearray) -> str:
    """The message type of a refused MAVLink 2 frame (its header is intact), for counting."""
    if len(data) < 10 or data[0] != mavlink.PROTOCOL_MARKER_V2:
        return "unknown"
    ident = data[7] | data[8] << 8 | data[9] << 16
    kind = mavlink.mavlink_map.get(ident)
    return kind.msgname if kind is not None else f"id {ident}"


def open_link(name: str, device: str, system_id: int, component_id: int, baud: int,
              signing: Signing | None) -> MavlinkLink:
    """A link, opened now when it can be (a serial port not yet plugged in is retried later)."""
    link = MavlinkLink(name, device, system_id, component_id, baud, signing)
    try:
        link.open()
    except OSError as err:
        log.error("MAVLink %s: cannot open %s yet: %s (the reader retries)", name, device, err)
    return link

