"""The autopilot's NMEA 0183 output: a TCP server for any number of clients, optionally a serial port.

`publish(line)` is called from the control tick and never blocks: it puts the line on a bounded
queue (a full queue drops the line and counts it). One sender thread accepts clients and writes
to every peer with non-blocking I/O; a client whose unsent backlog grows past `client_backlog`
bytes (it does not read, or reads too slowly) is dropped and counted, so it never stalls the rest.
"""

from __future__ import annotations

import logging
import queue
import select
import socket
import threading
from collections.abc import Iterable
from dataclasses import dataclass

import serial

from minorsky.drivers.nmea0183.encoders import HeadingControlData, encode_alr, encode_hdt, encode_htd, encode_rot, encode_rsa
from minorsky.drivers.worker import WorkerThread

log = logging.getLogger(__name__)

QUEUE_LINES = 1024
CLIENT_BACKLOG_BYTES = 64 * 1024   # ~ 20 minutes of a 10 Hz autopilot: a client this far behind is gone
SOCKET_SEND_BUFFER = 32 * 1024     # keeps the kernel from hiding a dead client for megabytes
POLL_S = 0.05                      # sender loop period when idle; bounds close() and accept latency


@dataclass
class OutputStats:
    lines_published: int = 0
    lines_dropped: int = 0          # the queue was full (the sender is far behind)
    clients_accepted: int = 0
    clients_dropped: int = 0        # too slow (backlog over the limit) or the link failed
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
                _, writable, _ = select.select([], [self.port.fileno()], [], 0)
                if not writable:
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
                 client_backlog: int = CLIENT_BACKLOG_BYTES) -> None:
        self.stats = OutputStats()
        self.client_backlog = client_backlog
        self._queue: queue.Queue[bytes] = queue.Queue(maxsize=queue_lines)
        self._listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self._listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self._listener.bind((host, port))
        self._listener.listen(16)
        self._listener.setblocking(False)
        self.host, self.port = host, self._listener.getsockname()[1]
        self._clients: list[_Peer] = []
        self._serial: _Peer | None = None
        if serial_port is not None:
            link = serial.Serial(serial_port, baud, write_timeout=0)
            self._serial = _Peer(f"serial {serial_port} @ {baud}", port=link)
        self._lock = threading.Lock()  # guards stats between the tick and the sender
        self._worker = WorkerThread(self._run, "nmea-output", logger=log)
        self._worker.start()
        log.info("NMEA output on tcp %s:%d%s", host, self.port,
                 f" and {self._serial.name}" if self._serial else "")

    @property
    def client_count(self) -> int:
        with self._lock:
            return len(self._clients)

    def publish(self, line: str) -> bool:
        """Queue one sentence (with its CR LF) for every client; False if it was dropped."""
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
        if self._serial is not None:
            self._serial.close()

    def __enter__(self) -> NmeaOutput:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # --- the sender thread -------------------------------------------------------------------
    def _run(self) -> None:
        while not self._worker.stopping:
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
                    log.warning("NMEA output: %s: %s", self._serial.name, error)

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
            sock.setblocking(False)
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, SOCKET_SEND_BUFFER)
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            with self._lock:
                self._clients.append(_Peer(f"tcp {address[0]}:{address[1]}", sock=sock))
                self.stats.clients_accepted += 1
            log.info("NMEA output: client %s:%d connected", *address[:2])

    def _discard_input(self) -> None:
        """Clients may talk (OpenCPN sends sentences back); we read and drop it, and see them close."""
        if not self._clients:
            return
        readable, _, _ = select.select([peer.sock for peer in self._clients], [], [], 0)
        for peer in [p for p in self._clients if p.sock in readable]:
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
        peer.close()
        log.warning("NMEA output: dropped %s: %s", peer.name, why)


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


def autopilot_sentences(heading: float, rate: float, rudder: float, mode: str, set_heading: float | None,
                        rudder_limit: float | None, off_heading_limit: float | None, off_heading: bool,
                        alarms: Iterable[AlarmState] = (), talker: str = "AG") -> list[str]:
    """HDT, ROT, RSA, HTD and one ALR per alarm (SI in: rad, rad/s, > 0 starboard).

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
