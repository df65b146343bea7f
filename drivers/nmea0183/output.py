"""The autopilot's NMEA 0183 output: a TCP server for up to `max_clients` clients, optionally a serial port.

`publish(line)` is called from the control tick and never blocks: it puts the line on a bounded
queue (a full queue drops the line and counts it). One sender thread accepts clients and writes
to every peer with non-blocking I/O; a client whose unsent backlog grows past `client_backlog`
bytes (it does not read, or reads too slowly) is dropped and counted, so it never stalls the rest.
A client beyond `max_clients` (a port scan, a misbehaving multiplexer) is closed at once, counted
and warned about (rate-limited). Readiness is polled with `selectors`/`poll`, which take any fd
number (select() fails past 1024). One failing iteration of the sender is logged by a LoopGuard;
should the thread end anyway, `died` is True and `publish` logs it once and returns False.
"""

from __future__ import annotations

import logging
import math
import queue
import select
import selectors
import socket
import threading
import time
from collections.abc import Iterable
from dataclasses import dataclass

import serial

from minorsky.drivers.loop_guard import LOG_INTERVAL_S, LoopGuard, RejectLog
from minorsky.drivers.nmea0183.encoders import HeadingControlData, encode_alr, encode_hdt, encode_htd, encode_rot, encode_rsa
from minorsky.drivers.worker import WorkerThread

log = logging.getLogger(__name__)

QUEUE_LINES = 1024
CLIENT_BACKLOG_BYTES = 64 * 1024   # ~ 20 minutes of a 10 Hz autopilot: a client this far behind is gone
SOCKET_SEND_BUFFER = 32 * 1024     # keeps the kernel from hiding a dead client for megabytes
POLL_S = 0.05                      # sender loop period when idle; bounds close() and accept latency
MAX_CLIENTS = 32                   # chartplotters, loggers, a multiplexer: more is a flood, not a fleet


@dataclass
class OutputStats:
    lines_published: int = 0
    lines_dropped: int = 0          # the queue was full (the sender is far behind)
    clients_accepted: int = 0
    clients_dropped: int = 0        # too slow (backlog over the limit) or the link failed
    clients_refused: int = 0        # beyond max_clients: closed at once
    lines_not_sent: int = 0         # published after the sender thread ended
    serial_lines_dropped: int = 0   # the serial port could not take them at its baud


class _Peer:
    """One destination with its unsent bytes; `send` returns how many bytes went out."""

    def __init__(self, name: str, sock: socket.socket | None = None, port: serial.Serial | None = None) -> None:
        self.name, self.sock, self.port = name, sock, port
        self.pending = bytearray()

    def flush(self) -> None:
        """Write what the link takes now; raise OSError / SerialException if it failed."""
        while self.pending:
            if self.sock is not None:
                try:
                    sent = self.sock.send(self.pending)
                except BlockingIOError:
                    return
            else:
                assert self.port is not None
                # pyserial's write_timeout=0 spins on EAGAIN: only write when the port takes bytes.
                if not _writable(self.port.fileno()):
                    return
                sent = self.port.write(bytes(self.pending)) or 0
            if sent <= 0:
                return
            del self.pending[:sent]

    def close(self) -> None:
        if self.sock is not None:
            self.sock.close()
        if self.port is not None:
            self.port.close()


class NmeaOutput:
    """Broadcasts NMEA lines on a TCP server (host, port; port 0 picks a free one) and a serial port."""

    def __init__(self, host: str = "127.0.0.1", port: int = 10110, serial_port: str | None = None,
                 baud: int = 4800, queue_lines: int = QUEUE_LINES,
                 client_backlog: int = CLIENT_BACKLOG_BYTES, max_clients: int = MAX_CLIENTS) -> None:
        self.stats = OutputStats()
        self.client_backlog = client_backlog
        self.max_clients = max_clients
        self._queue: queue.Queue[bytes] = queue.Queue(maxsize=queue_lines)
        self._listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self._listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self._listener.bind((host, port))
        self._listener.listen(16)
        self._listener.setblocking(False)
        self.host, self.port = host, self._listener.getsockname()[1]
        self._clients: list[_Peer] = []
        self._readable = selectors.DefaultSelector()   # the clients' sockets, for what they send us
        self._serial: _Peer | None = None
        if serial_port is not None:
            link = serial.Serial(serial_port, baud, write_timeout=0)
            self._serial = _Peer(f"serial {serial_port} @ {baud}", port=link)
        self._lock = threading.Lock()  # guards stats between the tick and the sender
        self._guard = LoopGuard("NMEA output sender", log)
        self._refusals = RejectLog("NMEA output", log)
        self._death_logged = False
        self._serial_errors = 0
        self._serial_logged = -math.inf
        self._worker = WorkerThread(self._run, "nmea-output", logger=log)
        self._worker.start()
        log.info("NMEA output on tcp %s:%d%s", host, self.port,
                 f" and {self._serial.name}" if self._serial else "")

    @property
    def client_count(self) -> int:
        with self._lock:
            return len(self._clients)

    @property
    def died(self) -> bool:
        """The sender thread ended on its own: nothing published goes out."""
        return self._worker.died

    def publish(self, line: str) -> bool:
        """Queue one sentence (with its CR LF) for every client; False if it was dropped.

        Never raises, even once the sender has died (logged once, counted): the daemon calls
        this from the control loop outside its output guard, and a chartplotter feed must not
        take the helm down. Owners check `died` to raise the OUTPUT alarm."""
        if self._worker.died:
            with self._lock:
                self.stats.lines_not_sent += 1
            if not self._death_logged:
                self._death_logged = True
                log.error("NMEA output: the sender thread has ended; no sentence reaches the clients")
            return False
        try:
            self._queue.put_nowait(line.encode("ascii"))
        except queue.Full:
            with self._lock:
                self.stats.lines_dropped += 1
            return False
        with self._lock:
            self.stats.lines_published += 1
        return True

    def close(self) -> None:
        self._worker.stop()   # warns if the sender did not stop in time
        self._listener.close()
        for peer in self._clients:
            peer.close()
        self._readable.close()
        if self._serial is not None:
            self._serial.close()

    def __enter__(self) -> NmeaOutput:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # --- the sender thread -------------------------------------------------------------------
    def _run(self) -> None:
        while not self._worker.stopping:
            try:
                self._step()
            except Exception:  # noqa: BLE001 - counted and logged by the guard; the clients still get lines
                self._guard.failed("sending")
                self._worker.wait(POLL_S)   # a fault that repeats must not spin

    def _step(self) -> None:
        """One iteration: take the queued lines, accept, read and drop input, write to every peer."""
        lines = self._take_lines()
        self._accept()
        self._discard_input()
        for peer in list(self._clients):
            if lines:
                peer.pending += lines
            self._flush(peer)
        if self._serial is not None and lines:
            if len(self._serial.pending) + len(lines) > self.client_backlog:
                with self._lock:
                    self.stats.serial_lines_dropped += lines.count(b"\n")
            else:
                self._serial.pending += lines
        if self._serial is not None:
            try:
                self._serial.flush()
            except (serial.SerialException, OSError) as error:
                self._serial_errors += 1
                now = time.monotonic()
                if now - self._serial_logged >= LOG_INTERVAL_S:   # not 20 lines a second while it fails
                    self._serial_logged = now
                    log.warning("NMEA output: %s: %s (%d errors so far)", self._serial.name, error,
                                self._serial_errors)

    def _take_lines(self) -> bytes:
        try:
            first = self._queue.get(timeout=POLL_S)
        except queue.Empty:
            return b""
        chunks = [first]
        while len(chunks) < QUEUE_LINES:
            try:
                chunks.append(self._queue.get_nowait())
            except queue.Empty:
                break
        return b"".join(chunks)

    def _accept(self) -> None:
        while True:
            try:
                sock, address = self._listener.accept()
            except (BlockingIOError, InterruptedError):
                return
            except OSError as error:
                log.warning("NMEA output: accept failed: %s", error)
                return
            if len(self._clients) >= self.max_clients:
                sock.close()
                with self._lock:
                    self.stats.clients_refused += 1
                self._refusals.rejected(f"over {self.max_clients} clients", f"{address[0]}:{address[1]}")
                continue
            sock.setblocking(False)
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, SOCKET_SEND_BUFFER)
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            peer = _Peer(f"tcp {address[0]}:{address[1]}", sock=sock)
            self._readable.register(sock, selectors.EVENT_READ, peer)
            with self._lock:
                self._clients.append(peer)
                self.stats.clients_accepted += 1
            log.info("NMEA output: client %s:%d connected", *address[:2])

    def _discard_input(self) -> None:
        """Clients may talk (OpenCPN sends sentences back); we read and drop it, and see them close."""
        if not self._clients:
            return
        for key, _ in self._readable.select(timeout=0):
            peer: _Peer = key.data
            if peer not in self._clients:   # dropped while writing this iteration
                continue
            try:
                data = peer.sock.recv(4096) if peer.sock is not None else b""
            except BlockingIOError:
                continue
            except OSError as error:
                self._drop(peer, str(error))
                continue
            if not data:
                self._drop(peer, "closed by the client", counted=False)

    def _flush(self, peer: _Peer) -> None:
        try:
            peer.flush()
        except OSError as error:
            self._drop(peer, str(error))
            return
        if len(peer.pending) > self.client_backlog:
            self._drop(peer, f"{len(peer.pending)} bytes behind")

    def _drop(self, peer: _Peer, why: str, counted: bool = True) -> None:
        with self._lock:
            if peer in self._clients:
                self._clients.remove(peer)
                if counted:
                    self.stats.clients_dropped += 1
        if peer.sock is not None and peer.sock.fileno() >= 0:
            try:
                self._readable.unregister(peer.sock)
            except KeyError:   # not registered (never got that far)
                pass
        peer.close()
        log.warning("NMEA output: dropped %s: %s", peer.name, why)


def _writable(fd: int) -> bool:
    """The fd takes bytes now (poll: any fd number, unlike select)."""
    poller = select.poll()
    poller.register(fd, select.POLLOUT)
    return any(events & select.POLLOUT for _, events in poller.poll(0))


# --- what the autopilot writes ------------------------------------------------------------------

# The daemon's modes (daemon/helm.py Mode values) → HTD's selected steering mode.
STEERING_MODES = {"standby": "M", "non_follow_up": "M", "follow_up": "R", "auto": "S", "track": "T"}
# The daemon's alarm names (daemon/alarms.py AlarmId values) → ALR's alarm number.
ALARM_NUMBERS = {"off_heading": 1, "heading_monitor": 2, "heading_source_failure": 3, "rate_gyro_failure": 4,
                 "steering_failure": 5, "rudder_limit": 6, "loop_overrun": 7, "watchdog": 8, "no_heading": 9,
                 "recorder": 10}


@dataclass(frozen=True, slots=True)
class AlarmState:
    """One alarm for ALR: `name` an ALARM_NUMBERS key (or give `number`), `text` the reason."""

    name: str
    text: str = ""
    active: bool = True
    acknowledged: bool = False
    number: int | None = None


def autopilot_sentences(heading: float, rate: float, rudder: float | None, mode: str, set_heading: float | None,
                        rudder_limit: float | None, off_heading_limit: float | None, off_heading: bool,
                        alarms: Iterable[AlarmState] = (), talker: str = "AG") -> list[str]:
    """HDT, ROT, RSA, HTD and one ALR per alarm (SI in: rad, rad/s, > 0 starboard; rudder None:
    no rudder angle known, RSA with status V).

    `mode` is a daemon mode name ("auto", …) or an HTD letter; `off_heading` True means the
    off-heading limit is reached (HTD's off-heading status V)."""
    steering_mode = STEERING_MODES.get(mode, mode)
    control = HeadingControlData(
        steering_mode=steering_mode,
        rudder_limit=rudder_limit,
        off_heading_limit=off_heading_limit,
        heading_to_steer=set_heading,
        heading_within_limits=None if set_heading is None else not off_heading,
        vessel_heading=heading,
    )
    lines = [encode_hdt(heading, talker), encode_rot(rate, True, talker), encode_rsa(rudder, True, talker=talker),
             encode_htd(control, talker)]
    for alarm in alarms:
        number = alarm.number if alarm.number is not None else ALARM_NUMBERS[alarm.name]
        lines.append(encode_alr(number, alarm.active, alarm.acknowledged, alarm.text or alarm.name, talker=talker))
    return lines
