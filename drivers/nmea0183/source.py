"""`Nmea0183Source`: a Driver that reads one NMEA 0183 link on its own thread.

The mapping says which sentence feeds which reading key (DESIGN.md's keys): "ROT" → "rate_gyro"
publishes ROT's primary quantity; "APB.bearing_to_waypoint" → "bearing_to_waypoint" names one
quantity of a sentence with several. Every reading is stamped on the daemon's clock when its
line completed. Whatever goes wrong with a sentence is counted in `stats` by reason, never raised.

The "magnetic" key is the compass card reading, corrected by the daemon's deviation card and
variation: from HDG it takes only `compass_heading`, the uncorrected sensor heading (the default
mapping names it). HDG's corrected quantities mapped to "magnetic" would be corrected twice:
they are not published (counted `unmapped`, a warning once per source).

Corrupt input (a bad checksum, framing, a bad field, garbage between sentences …) is also logged:
one WARNING per reason at most every 10 s, with how many and the latest line. Sentences that are
only not for us (`unsupported`, `talker`, `unmapped`) are counted, not logged: a multiplexed link
carries many.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections import Counter
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass

from minorsky.drivers.base import RawReading, ReadingSink
from minorsky.drivers.loop_guard import RejectLog
from minorsky.drivers.nmea0183.framing import LineReader, SentenceError, parse_sentence
from minorsky.drivers.nmea0183.sentences import decode
from minorsky.drivers.nmea0183.transports import (Backoff, SerialTransport, TcpClientTransport, Transport,
                                                  TransportError, UdpTransport)
from minorsky.drivers.worker import WorkerThread

log = logging.getLogger(__name__)

READ_TIMEOUT_S = 0.1  # bounds how long stop() waits for the thread
DEFAULT_MAPPING: dict[str, str] = {
    "HDT": "gyrocompass", "THS": "gyrocompass", "HDM": "magnetic", "HDG.compass_heading": "magnetic",
    "ROT": "rate_gyro", "RSA": "rudder_angle", "MNRB": "radio_bearing",
    "APB": "cross_track_error", "APB.bearing_to_waypoint": "bearing_to_waypoint",
    "XTE": "cross_track_error",
    "RMB": "cross_track_error", "RMB.bearing_to_waypoint": "bearing_to_waypoint",
}
NOT_CORRUPT = frozenset({"unsupported", "talker", "unmapped"})   # drop reasons that are not logged
# Quantities already corrected by the sentence's own deviation/variation: never the "magnetic" key.
CORRECTED_HEADINGS = {"HDG": frozenset({"magnetic_heading", "true_heading"})}


@dataclass(frozen=True, slots=True)
class TransportSettings:
    """What config names: kind "serial" (device, baud), "udp" (port, host) or "tcp" (host, port)."""

    kind: str
    device: str = ""
    baud: int = 4800
    host: str = "127.0.0.1"
    port: int = 10110  # the port IANA assigned to NMEA 0183 over IP


def make_transport(settings: TransportSettings) -> Transport:
    if settings.kind == "serial":
        return SerialTransport(settings.device, settings.baud)
    if settings.kind == "udp":
        return UdpTransport(settings.port, settings.host)
    if settings.kind == "tcp":
        return TcpClientTransport(settings.host, settings.port)
    raise ValueError(f"transport kind {settings.kind!r}: expected serial, udp or tcp")


class Nmea0183Source:
    """Reads sentences from one transport and publishes RawReadings into the sink."""

    def __init__(self, name: str, transport: Transport | TransportSettings,
                 mapping: Mapping[str, str] | None = None, talkers: Iterable[str] | None = None,
                 clock: Callable[[], float] = time.monotonic, epoch: float | None = None,
                 require_checksum: bool = True, backoff: Backoff | None = None) -> None:
        self.name = name
        self.transport = make_transport(transport) if isinstance(transport, TransportSettings) else transport
        self.mapping = dict(DEFAULT_MAPPING if mapping is None else mapping)
        self.talkers = None if talkers is None else frozenset(talkers)
        self.clock = clock
        self.epoch = clock() if epoch is None else epoch
        self.require_checksum = require_checksum
        self.backoff = backoff or Backoff()
        self._counts: Counter[str] = Counter()
        self.rejects = RejectLog(name, log)
        self._reader = LineReader(self._counts, on_drop=lambda reason, data: self.rejects.rejected(reason, data))
        self._lock = threading.Lock()
        self._worker = WorkerThread(self._run, f"nmea-{name}", logger=log)
        self._warned_corrected: set[str] = set()   # "HDG.true_heading": warned once already

    @property
    def stats(self) -> dict[str, int]:
        """Counts: "sentences" and "readings" accepted, "reconnects", and drops by reason
        ("checksum", "no_checksum", "too_long", "framing", "bad_character", "bad_field",
        "garbage", "encoding", "unsupported", "talker", "unmapped")."""
        with self._lock:
            return dict(self._counts)

    # --- parsing (also usable without a thread) ---------------------------------------------
    def readings_from_line(self, line: str, stamp: float) -> list[RawReading]:
        try:
            sentence = parse_sentence(line, self.require_checksum)
            if self.talkers is not None and sentence.talker not in self.talkers:
                raise SentenceError("talker", sentence.talker)
            quantities = decode(sentence)
        except SentenceError as error:
            self._counts[error.reason] += 1
            if error.reason in NOT_CORRUPT:
                log.debug("%s: dropped %r (%s)", self.name, line, error)
            else:
                self.rejects.rejected(error.reason, line)
            return []
        self._counts["sentences"] += 1
        out: list[RawReading] = []
        for index, quantity in enumerate(quantities):
            key = self.mapping.get(f"{sentence.formatter}.{quantity.name}")
            if key is None and index == 0:
                key = self.mapping.get(sentence.formatter)
            if key == "magnetic" and quantity.name in CORRECTED_HEADINGS.get(sentence.formatter, ()):
                self._refuse_corrected(f"{sentence.formatter}.{quantity.name}")
                continue
            if key == "magnetic" and sentence.formatter in CORRECTED_HEADINGS and len(quantities) > 1 \
                    and sentence.formatter not in self._warned_corrected:
                # The sensor heading goes out; the sentence's own deviation and variation do not
                # (the daemon applies its card and variation): say so once, loudly, with the
                # sentence's values, since a daemon left at variation 0 steers off by all of it.
                self._warned_corrected.add(sentence.formatter)
                named = {q.name: q.value for q in quantities}
                corrections = ", ".join(
                    f"{label} {math.degrees(math.remainder(named[name] - named['compass_heading'], math.tau)):+.1f}°"
                    for label, name in (("deviation", "magnetic_heading"), ("deviation + variation", "true_heading"))
                    if name in named and "compass_heading" in named)
                log.warning("%s: %s carries its own corrections (%s), not applied: the daemon corrects the sensor "
                            "heading with its own deviation card and variation ([sim.magnetic] deviation_deg, "
                            "variation_deg); set them to match", self.name, sentence.formatter,
                            corrections or "none given")
            if key is not None:
                out.append(RawReading(key, quantity.value, stamp, quantity.valid))
        if not out:
            self._counts["unmapped"] += 1
        self._counts["readings"] += len(out)
        return out

    def _refuse_corrected(self, what: str) -> None:
        if what in self._warned_corrected:
            return
        self._warned_corrected.add(what)
        formatter = what.split(".")[0]
        log.warning("%s: %s is not published as 'magnetic': the sentence has already applied its deviation "
                    "and/or variation, and the daemon would apply its own again; map %s.compass_heading "
                    "(the sensor heading) to 'magnetic'", self.name, what, formatter)

    def feed(self, data: bytes, stamp: float, end_of_message: bool = False) -> list[RawReading]:
        with self._lock:
            out: list[RawReading] = []
            for line in self._reader.feed(data, end_of_message):
                out.extend(self.readings_from_line(line, stamp))
            return out

    # --- Driver ----------------------------------------------------------------------------
    def start(self, sink: ReadingSink) -> None:
        self._worker.start(sink)

    def stop(self) -> None:
        self._worker.stop()   # warns if the reader did not stop in time

    def _run(self, sink: ReadingSink) -> None:
        connected = False
        while not self._worker.stopping:
            try:
                if not connected:
                    self.transport.open()
                    connected = True
                    log.info("%s: reading %s", self.name, self.transport.description)
                data = self.transport.read(READ_TIMEOUT_S)
            except TransportError as error:
                self.transport.close()
                if connected:
                    with self._lock:
                        self._counts["reconnects"] += 1
                connected = False
                delay = self.backoff.failed()
                log.warning("%s: %s; retrying in %.1f s", self.name, error, delay)
                self._worker.wait(delay)
                continue
            if not data:
                continue
            self.backoff.succeeded()
            for reading in self.feed(data, self.clock() - self.epoch, self.transport.datagram):
                sink.put(reading)
        self.transport.close()
