"""`N2kSources`: instruments on NMEA 2000 as readings (DESIGN.md's keys), through the node.

127250 Vessel Heading (reference true / magnetic), 127251 Rate of Turn, 127245 Rudder position,
129283 Cross Track Error and 129284 Navigation Data (bearing from the present position to the
destination) become the same reading keys the NMEA 0183 source gives for HDT/HDG, ROT, RSA,
XTE/APB and RMB. Which PGN, from which sender, feeds which key is config (`[[daemon.can.sources]]`).

Signs: cross-track error > 0 right (starboard) of the track, as Signal K and our NMEA 0183 source
have it. A field the sender marks "data not available" gives no reading; a position-mode or
"navigation terminated" flag gives a reading with valid = False.

Magnetic headings: the "magnetic" key is the compass heading, corrected by the daemon's
deviation card and variation (daemon/sources.py). With `corrections = "frame"` on a source, the
frame's own deviation and variation are applied here instead (the daemon's card must then be
zero); a frame missing them then gives an invalid reading.

A heading or bearing outside canboat's field range [0, 2π] (one bit of slack) gives no reading and
is counted `out_of_range`: wrapping it would turn a corrupt frame into a believable wrong heading.
"""

from __future__ import annotations

import logging
import math
import time
from collections import Counter
from collections.abc import Callable, Iterable
from dataclasses import dataclass

from minorsky.drivers.base import RawReading, ReadingSink
from minorsky.drivers.loop_guard import RejectLog
from minorsky.drivers.n2k import codec
from minorsky.drivers.n2k.frames import CanId
from minorsky.drivers.n2k.node import Node

log = logging.getLogger(__name__)

TWO_PI = 2.0 * math.pi
ANGLE_SLACK = 1e-4     # one bit of 127250's heading / 129284's bearing: 2π itself rounds to 6.2832
REFERENCE_CODES = {"true": 0, "magnetic": 1}   # canboat DIRECTION_REFERENCE
NAVIGATION_TERMINATED_YES = 1
GOOD_XTE_MODES = (0, 1)                        # canboat RESIDUAL_MODE: Autonomous, Differential enhanced


@dataclass(frozen=True, slots=True)
class SourceMapping:
    pgn: int
    key: str
    reference: str | None = None     # "true" / "magnetic" (127250, 129284); None: either
    address: int | None = None       # only from this sender
    instance: int | None = None      # 127245 rudder instance
    corrections: str = "daemon"      # 127250 magnetic: "daemon" (card in the mapper) or "frame"


class OutOfRange(ValueError):
    """A field decoded to a value its PGN does not allow: no reading (counted out_of_range)."""


def _direction(value: float, what: str) -> float:
    """A 0…2π field as a heading in [0, 2π); OutOfRange beyond the field's range."""
    if not (-ANGLE_SLACK <= value <= TWO_PI + ANGLE_SLACK):   # also NaN
        raise OutOfRange(f"{what} {value!r} rad outside [0, 2π]")
    return value % TWO_PI


def _heading_value(fields: dict, mapping: SourceMapping) -> tuple[float, bool] | None:
    heading = fields.get("heading")
    if heading is None:
        return None
    heading = _direction(heading, "heading")
    if fields.get("reference") != REFERENCE_CODES["magnetic"] or mapping.corrections == "daemon":
        return heading % TWO_PI, True
    deviation, variation = fields.get("deviation"), fields.get("variation")
    if deviation is None or variation is None:
        return heading % TWO_PI, False
    return (heading + deviation + variation) % TWO_PI, True


def value_of(pgn: int, fields: dict, mapping: SourceMapping) -> tuple[float, bool] | None:
    """(value SI, valid) of one decoded PGN for its mapping; None for no reading."""
    if pgn == 127250:
        return _heading_value(fields, mapping)
    if pgn == 127251:
        rate = fields.get("rate")
        return None if rate is None else (rate, True)
    if pgn == 127245:
        position = fields.get("position")
        return None if position is None else (position, True)
    if pgn == 129283:
        xte = fields.get("xte")
        if xte is None:
            return None
        valid = fields.get("xteMode") in GOOD_XTE_MODES and fields.get("navigationTerminated") != NAVIGATION_TERMINATED_YES
        return xte, valid
    if pgn == 129284:
        bearing = fields.get("bearingPositionToDestinationWaypoint")
        return None if bearing is None else (_direction(bearing, "bearing"), True)
    return None


class N2kSources:
    """A Driver: every configured instrument PGN heard on the bus, as readings in the sink."""

    def __init__(self, node: Node, mappings: Iterable[SourceMapping], name: str = "n2k",
                 clock: Callable[[], float] = time.monotonic, epoch: float | None = None) -> None:
        self.name = name
        self.node = node
        self.mappings = list(mappings)
        self.clock = clock
        self.epoch = clock() if epoch is None else epoch
        self.counts: Counter[str] = Counter()
        self.rejects = RejectLog(f"N2K sources {name}", log)
        self._sink: ReadingSink | None = None
        for pgn in sorted({m.pgn for m in self.mappings}):
            node.subscribe(pgn, self._on_payload)

    @property
    def stats(self) -> dict[str, int]:
        return dict(self.counts)

    def readings_from(self, header: CanId, payload: bytes, stamp: float) -> list[RawReading]:
        """The readings one complete payload gives (usable without a thread, e.g. in tests)."""
        outcome: Counter[str] = Counter()
        fields = codec.decode(header.pgn, payload, outcome)
        self.counts.update(outcome)
        if fields is None:
            # short / corrupt / undecodable: counted, and logged rate-limited per reason
            for reason in outcome:
                self.rejects.rejected(reason, f"PGN {header.pgn} from {header.source}: {payload.hex()}")
            return []
        out: list[RawReading] = []
        for mapping in self.mappings:
            if mapping.pgn != header.pgn or (mapping.address is not None and mapping.address != header.source):
                continue
            if mapping.instance is not None and fields.get("instance") != mapping.instance:
                continue
            if mapping.reference is not None:
                reference = fields.get("courseBearingReference" if header.pgn == 129284 else "reference")
                if reference != REFERENCE_CODES[mapping.reference]:
                    continue
            try:
                found = value_of(header.pgn, fields, mapping)
            except OutOfRange as error:
                self.counts["out_of_range"] += 1
                self.rejects.rejected("out of range", f"PGN {header.pgn} from {header.source}: {error}")
                continue
            if found is None:
                self.counts["not_available"] += 1
                continue
            value, valid = found
            out.append(RawReading(mapping.key, value, stamp - self.epoch, valid))
        self.counts["readings"] += len(out)
        return out

    def _on_payload(self, header: CanId, payload: bytes, stamp: float) -> None:
        sink = self._sink
        if sink is None:
            return
        for reading in self.readings_from(header, payload, stamp):
            sink.put(reading)

    # --- Driver (the bus thread does the reading; the link driver owns the bus) ----------------
    def start(self, sink: ReadingSink) -> None:
        self._sink = sink

    def stop(self) -> None:
        self._sink = None
