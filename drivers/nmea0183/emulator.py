"""Emulated NMEA 0183 instruments driven by the simulated vessel, for hardware-in-the-loop runs.

An `EmulatedInstrument` writes what a real one would — HDT/THS (gyrocompass), HDM (compass), ROT
(rate gyro), $PMNRB or TTM (radio compass, docs/nmea0183.md), RSA (rudder sensor) — at its rate, to a
pseudo-terminal, a UDP destination or a TCP server, with seeded faults. The values are the
vessel's own instrument samples (noise, latency, deviation as drivers/sim/sensors.py models
them), the vessel stepped in real time, open loop, with the rudder held where it was put.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import os
import pty
import socket
import termios
import threading
import time
import tty
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from minorsky.drivers.nmea0183.encoders import ttm_fields
from minorsky.drivers.nmea0183.framing import render
from minorsky.drivers.nmea0183.output import NmeaOutput
from minorsky.drivers.sim.params import SimParams
from minorsky.drivers.sim.vessel import SimulatedVessel, VesselTruth
from minorsky.drivers.worker import WorkerThread

log = logging.getLogger(__name__)


@dataclass(frozen=True, slots=True)
class InstrumentKind:
    key: str            # the vessel's reading key (DESIGN.md)
    sensor: str         # its field in SensorParams
    talker: str
    formatter: str      # the sentence written


KINDS: dict[str, InstrumentKind] = {
    "gyrocompass": InstrumentKind("gyrocompass", "gyrocompass", "HE", "HDT"),
    "compass": InstrumentKind("magnetic", "magnetic", "HC", "HDM"),
    "rate-gyro": InstrumentKind("rate_gyro", "rate_gyro", "TI", "ROT"),
    "radio-compass": InstrumentKind("radio_bearing", "radio_compass", "P", "MNRB"),
    "rudder-sensor": InstrumentKind("rudder_angle", "rudder_angle", "II", "RSA"),
}
HAS_STATUS = {"THS", "ROT", "MNRB", "RSA", "TTM"}
# The radio compass's sentence (--df-format): the plain $PMNRB, or TTM (target 01, relative, talker DF).
DF_FORMATS = {"pmnrb": "MNRB", "ttm": "TTM"}
DF_TARGET = 1


@dataclass(frozen=True, slots=True)
class Periodic:
    """Something `duration` (or `magnitude`) long that happens every `period` s from t = period."""

    amount: float
    period: float


@dataclass(frozen=True, slots=True)
class Faults:
    bad_checksum: float = 0.0          # fraction of sentences with a wrong *hh
    status_v: float = 0.0              # fraction sent with status V (THS mode V for a gyrocompass)
    garbage: float = 0.0               # fraction preceded by a burst of line noise
    dropout: Periodic | None = None    # silence for amount s every period s
    frozen: Periodic | None = None     # the value stops changing for amount s every period s
    spike: Periodic | None = None      # one sentence off by amount (the sentence's unit) every period s
    seed: int = 0


FRACTIONS = {"bad-checksum": "bad_checksum", "status-v": "status_v", "garbage": "garbage"}
PERIODIC = {"dropout": "dropout", "frozen": "frozen", "spike": "spike"}


def parse_faults(specs: list[str], seed: int = 0) -> Faults:
    """["bad-checksum=0.1", "dropout=5@30", "spike=20@10", …] → Faults; ValueError if malformed."""
    values: dict[str, object] = {"seed": seed}
    for spec in specs:
        name, _, value = spec.partition("=")
        try:
            if name in FRACTIONS:
                fraction = float(value)
                if not 0.0 <= fraction <= 1.0:
                    raise ValueError("a fraction 0…1")
                values[FRACTIONS[name]] = fraction
            elif name in PERIODIC:
                amount, _, period = value.partition("@")
                if not float(period) > 0.0:
                    raise ValueError("period must be > 0")
                values[PERIODIC[name]] = Periodic(float(amount), float(period))
            else:
                raise ValueError(f"unknown; expected one of {', '.join([*FRACTIONS, *PERIODIC])}")
        except ValueError as error:
            raise ValueError(f"fault {spec!r}: {error}") from error
    return Faults(**values)  # type: ignore[arg-type]


def instrument_params(params: SimParams, kind: str, rate_hz: float) -> SimParams:
    """The vessel's params with this instrument enabled and sampling at the sentence rate."""
    sensor = KINDS[kind].sensor
    current = getattr(params.sensors, sensor)
    sensors = dataclasses.replace(params.sensors, **{sensor: dataclasses.replace(current, enabled=True,
                                                                                 rate_hz=rate_hz)})
    return dataclasses.replace(params, sensors=sensors)


class RealTimeVessel:
    """A SimulatedVessel advanced to the clock on demand (thread-safe), rudder held at `rudder`."""

    def __init__(self, vessel: SimulatedVessel, rudder: float = 0.0, clock: Callable[[], float] = time.monotonic,
                 max_step: float = 0.05) -> None:
        self.vessel, self.rudder, self.clock, self.max_step = vessel, rudder, clock, max_step
        self._start = clock()
        self._lock = threading.Lock()
        self._latest: dict[str, float] = dict(vessel.readings())

    def _order(self) -> float:
        if self.vessel.steering == "angle":
            return self.rudder
        # A rate gear: move the rudder to the set angle at the gear's rate, then hold it.
        error = self.rudder - self.vessel.truth().rudder
        return max(-1.0, min(1.0, error / 0.05)) * self.vessel.params.gear.max_rate

    def advance(self) -> float:
        """Step to now; the elapsed time (s)."""
        with self._lock:
            target = self.clock() - self._start
            while self.vessel.time < target - 1e-9:
                self.vessel.step(min(self.max_step, target - self.vessel.time), self._order())
                self._latest.update(self.vessel.readings())
            return target

    def latest(self, key: str) -> float | None:
        with self._lock:
            return self._latest.get(key)

    def truth(self) -> VesselTruth:
        with self._lock:
            return self.vessel.truth()


class Output(Protocol):
    description: str

    def write(self, data: bytes) -> None: ...

    def close(self) -> None: ...


class PtyOutput:
    """A pseudo-terminal: readers open `path` as they would /dev/ttyUSB0."""

    def __init__(self, baud: int = 4800) -> None:
        self.master, self.slave = pty.openpty()
        tty.setraw(self.slave)  # no echo, no CR/LF translation before the reader sets its own mode
        speed = getattr(termios, f"B{baud}")
        attrs = termios.tcgetattr(self.slave)
        attrs[4] = attrs[5] = speed
        termios.tcsetattr(self.slave, termios.TCSANOW, attrs)
        os.set_blocking(self.master, False)  # no reader must never stall the instrument
        self.path = os.ttyname(self.slave)
        self.baud = baud
        self.description = f"pty {self.path} @ {baud}"
        self.overruns = 0

    def write(self, data: bytes) -> None:
        try:
            os.write(self.master, data)
        except BlockingIOError:
            # Nobody reads: a real line would have lost these bytes, so drop the stale ones.
            self.overruns += 1
            termios.tcflush(self.slave, termios.TCIFLUSH)
            try:
                os.write(self.master, data)
            except BlockingIOError:
                pass

    def close(self) -> None:
        os.close(self.master)
        os.close(self.slave)


class UdpOutput:
    """One datagram per sentence to host:port."""

    def __init__(self, host: str, port: int) -> None:
        self.address = (host, port)
        self.description = f"udp {host}:{port}"
        self._socket = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)

    def write(self, data: bytes) -> None:
        try:
            self._socket.sendto(data, self.address)
        except OSError as error:  # nobody listening yet is normal for UDP
            log.debug("%s: %s", self.description, error)

    def close(self) -> None:
        self._socket.close()


class TcpOutput:
    """A TCP server any number of readers connect to (the autopilot output's server)."""

    def __init__(self, port: int, host: str = "127.0.0.1") -> None:
        self.server = NmeaOutput(host, port)
        self.port = self.server.port
        self.description = f"tcp {host}:{self.port}"

    def write(self, data: bytes) -> None:
        self.server.publish(data.decode("ascii", errors="replace"))

    def close(self) -> None:
        self.server.close()


def _active(fault: Periodic | None, elapsed: float) -> bool:
    return fault is not None and elapsed >= fault.period and elapsed % fault.period < fault.amount


class EmulatedInstrument:
    """Writes `kind`'s sentence `rate_hz` times a second from the vessel, with faults."""

    def __init__(self, kind: str, vessel_source: RealTimeVessel, rate_hz: float, faults: Faults | None = None,
                 output: Output | None = None, talker: str | None = None, ths: bool = False,
                 df_format: str = "pmnrb") -> None:
        if kind not in KINDS:
            raise ValueError(f"instrument {kind!r}: expected one of {', '.join(KINDS)}")
        if not rate_hz > 0.0:
            raise ValueError(f"rate must be > 0 Hz, got {rate_hz}")
        self.kind, self.spec = kind, KINDS[kind]
        self.vessel, self.rate_hz = vessel_source, rate_hz
        self.faults = faults or Faults()
        self.output = output
        if df_format not in DF_FORMATS or (df_format != "pmnrb" and kind != "radio-compass"):
            raise ValueError(f"df format {df_format!r}: expected one of {', '.join(DF_FORMATS)}, radio-compass only")
        # THS carries a mode, so a gyrocompass that is to send "status V" sends THS.
        self.formatter = "THS" if kind == "gyrocompass" and (ths or self.faults.status_v > 0) else self.spec.formatter
        if kind == "radio-compass":
            self.formatter = DF_FORMATS[df_format]
        self.talker = talker or ("DF" if self.formatter == "TTM" else self.spec.talker)
        if self.faults.status_v > 0 and self.formatter not in HAS_STATUS:
            raise ValueError(f"{kind}: {self.formatter} has no status field for the status-v fault")
        self.counts: Counter[str] = Counter()
        self._rng = np.random.default_rng(self.faults.seed)
        self._frozen_value: float | None = None
        self._last_value: float | None = None
        self._spikes_done = 0
        self._worker = WorkerThread(self._run, f"emulate-{self.kind}")

    def _value(self) -> float | None:
        """The instrument's latest sample in the sentence's unit (°, ROT °/min)."""
        value = self.vessel.latest(self.spec.key)
        if value is None:
            return None
        return math.degrees(value) * (60.0 if self.spec.formatter == "ROT" else 1.0)

    def _fields(self, value: float, valid: bool) -> list[str]:
        status = "A" if valid else "V"
        if self.formatter in ("ROT", "RSA"):
            number = f"{value:.1f}"
            return [number, status] if self.formatter == "ROT" else [number, status, "", ""]
        heading = f"{value % 360.0:.1f}"
        heading = "0.0" if heading == "360.0" else heading
        if self.formatter == "TTM":  # status V shows as a lost target
            return ttm_fields(DF_TARGET, math.radians(value), relative=True, tracking=valid)
        return {"HDT": [heading, "T"], "HDM": [heading, "M"], "THS": [heading, status],
                "MNRB": [heading, "R", status]}[self.formatter]

    def sentence(self) -> bytes | None:
        """Advance the vessel and make the next sentence (None: silent, a dropout or no sample yet)."""
        faults, rng = self.faults, self._rng
        elapsed = self.vessel.advance()
        if _active(faults.dropout, elapsed):
            self.counts["dropout"] += 1
            return None
        value = self._value()
        if value is None:
            return None
        if _active(faults.frozen, elapsed):
            if self._frozen_value is None:
                self._frozen_value = self._last_value if self._last_value is not None else value
            value = self._frozen_value
            self.counts["frozen"] += 1
        else:
            self._frozen_value = None
        self._last_value = value
        if faults.spike is not None and int(elapsed // faults.spike.period) > self._spikes_done:
            self._spikes_done = int(elapsed // faults.spike.period)
            value += faults.spike.amount
            self.counts["spike"] += 1
        valid = not rng.random() < faults.status_v
        if not valid:
            self.counts["status_v"] += 1
        address = ("P" + self.formatter) if self.formatter == "MNRB" else self.talker + self.formatter
        data = render(address, self._fields(value, valid)).encode("ascii")
        if rng.random() < faults.bad_checksum:
            wrong = int(data[-4:-2], 16) ^ int(rng.integers(1, 256))
            data = data[:-4] + f"{wrong:02X}".encode() + b"\r\n"
            self.counts["bad_checksum"] += 1
        if rng.random() < faults.garbage:
            noise = [b for b in rng.integers(0, 256, int(rng.integers(1, 9))) if b not in b"$!\r\n"]
            data = bytes(noise) + data
            self.counts["garbage"] += 1
        self.counts["sentences"] += 1
        return data

    # --- real time ---------------------------------------------------------------------------
    def start(self) -> None:
        if self.output is None:
            raise ValueError("an instrument needs an output to run")
        self._worker.start()
        log.info("emulated %s: %s at %.1f Hz on %s", self.kind, self.formatter, self.rate_hz,
                 self.output.description)

    def _run(self) -> None:
        assert self.output is not None
        period = 1.0 / self.rate_hz
        deadline = time.monotonic()
        warned = False
        while not self._worker.stopping:
            data = self.sentence()
            if data is not None:
                self.output.write(data)
                baud = getattr(self.output, "baud", None)
                if baud and not warned and len(data) * 10 * self.rate_hz > baud:
                    warned = True  # 8N1: ten bits a character; a real line could not carry this
                    log.warning("%s: %.0f Hz of %d bytes exceeds %d baud", self.kind, self.rate_hz, len(data), baud)
            deadline += period
            now = time.monotonic()
            if deadline < now:  # overran: skip, as an instrument would, not burst
                deadline = now + period
            self._worker.wait(deadline - now)

    def stop(self) -> None:
        self._worker.stop()
