"""`N2kOutput`: the daemon's view on NMEA 2000 — 127250/127251 (its filtered heading and rate)
and 127237 Heading/Track Control — for displays and other autopilot heads.

`publish()` (the control thread) only swaps in the latest snapshot; a sender thread sends 127250
and 127251 at `publish_rate` Hz and 127237 at `control_rate` Hz from whichever snapshot is newest
(older ones are coalesced, counted as "coalesced"). Heading is true; no deviation/variation.
"""

from __future__ import annotations

import logging
import math
import time
from collections import Counter, deque
from collections.abc import Callable
from typing import Any, Protocol

from minorsky.drivers.n2k import codec
from minorsky.drivers.n2k.gear import SentOrder
from minorsky.drivers.loop_guard import LoopGuard
from minorsky.drivers.n2k.node import Node
from minorsky.drivers.worker import WorkerThread

log = logging.getLogger(__name__)

PGN_HEADING, PGN_RATE, PGN_CONTROL = 127250, 127251, 127237
TWO_PI = 2.0 * math.pi
ANGLE_LIMIT = 3.2766       # signed 16-bit field at 1e-4 rad
HEADING_LIMIT = 6.2831     # canboat's range of an unsigned heading field: [0, 2π]
RATE_LIMIT = 1.02          # 127237 rate-of-turn order, signed 16-bit at 3.125e-5 rad/s
# canboat STEERING_MODE for our modes; DIRECTION_RUDDER for the commanded direction.
STEERING_MODES = {"standby": 0, "non_follow_up": 1, "follow_up": 2, "auto": 4, "track": 5}
TURN_RATE_CONTROLLED = 1   # canboat TURN_MODE: course changes are turn-rate limited
YES, NO = 1, 0


class Snapshot(Protocol):
    """The parts of daemon.snapshot.TickSnapshot read here (drivers never import the daemon)."""

    mode: str
    set_heading: float | None
    rudder: float | None
    result: Any
    active_alarms: dict[str, str]
    limits: Any


def _heading(value: float | None) -> float | None:
    if value is None or not math.isfinite(value):
        return None
    return min(value % TWO_PI, HEADING_LIMIT)


def _clamp(value: float | None, limit: float) -> float | None:
    if value is None or not math.isfinite(value):
        return None
    return max(-limit, min(limit, value))


def heading_fields(snapshot: Snapshot, sid: int) -> dict[str, Any] | None:
    estimate = snapshot.result.estimate
    heading = None if estimate is None else _heading(estimate.heading)
    if heading is None:
        return None
    return {"sid": sid, "heading": heading, "reference": 0}


def rate_fields(snapshot: Snapshot, sid: int) -> dict[str, Any] | None:
    estimate = snapshot.result.estimate
    rate = None if estimate is None else _clamp(estimate.rate, 67.0)
    return None if rate is None else {"sid": sid, "rate": rate}


def control_fields(snapshot: Snapshot) -> dict[str, Any]:
    result, limits = snapshot.result, snapshot.limits
    order, estimate, reference = result.order, result.estimate, result.reference
    engaged = snapshot.mode in ("auto", "track")
    direction = 0
    if engaged and order is not None and math.isfinite(order.rate) and abs(order.rate) > 1e-4:
        direction = 1 if order.rate > 0.0 else 2
    return {
        "rudderLimitExceeded": YES if "rudder_limit" in snapshot.active_alarms else NO,
        "offHeadingLimitExceeded": YES if "off_heading" in snapshot.active_alarms else NO,
        "offTrackLimitExceeded": NO,
        "override": NO,
        "steeringMode": STEERING_MODES.get(snapshot.mode, 0),
        "turnMode": TURN_RATE_CONTROLLED,
        "headingReference": 0,
        "commandedRudderDirection": direction,
        "commandedRudderAngle": _clamp(order.angle, ANGLE_LIMIT) if engaged and order is not None else None,
        "headingToSteerCourse": _heading(snapshot.set_heading),
        "rudderLimit": _clamp(limits.rudder_limit, ANGLE_LIMIT),
        "offHeadingLimit": _clamp(limits.off_heading_limit, ANGLE_LIMIT),
        "rateOfTurnOrder": _clamp(reference.rate, RATE_LIMIT) if engaged and reference is not None else None,
        "vesselHeading": None if estimate is None else _heading(estimate.heading),
    }


class N2kOutput:
    """A TickOutput: never blocks the tick; a thread sends from the newest snapshot."""

    name = "n2k"

    def __init__(self, node: Node, publish_rate: float = 10.0, control_rate: float = 2.0,
                 clock: Callable[[], float] = time.monotonic, history: int = 4096) -> None:
        self.node = node
        self.publish_period = 1.0 / publish_rate
        self.control_period = 1.0 / control_rate
        self.clock = clock
        self.counts: Counter[str] = Counter()
        self.sent: deque[SentOrder] = deque(maxlen=history)   # what each frame meant
        self._latest: Snapshot | None = None
        self._fresh = False
        self._sid = 0
        self._worker = WorkerThread(self._run, "n2k-output")
        self._guard = LoopGuard("N2K output", log)

    def publish(self, snapshot: Snapshot) -> None:
        if self._worker.died:
            # Nothing would go out: the daemon cuts this output off and raises the OUTPUT alarm.
            raise RuntimeError("the NMEA 2000 output's sender thread has ended")
        if self._fresh:
            self.counts["coalesced"] += 1
        self._latest, self._fresh = snapshot, True   # reference stores: atomic under the GIL

    def start(self) -> None:
        self._worker.start()

    def close(self) -> None:
        self._worker.stop()

    def _send(self, pgn: int, fields: dict[str, Any] | None, now: float) -> None:
        if fields is None:
            self.counts["no_data"] += 1
            return
        try:
            payload = codec.encode(pgn, fields)
        except codec.EncodeError as error:
            self.counts["encode_errors"] += 1
            log.error("N2K output: cannot encode %d %s: %s", pgn, fields, error)
            return
        if self.node.send(pgn, payload):
            self.counts[f"sent_{pgn}"] += 1
            self.sent.append(SentOrder(now, pgn, fields))

    def _run(self) -> None:
        next_publish = next_control = self.clock()
        while not self._worker.stopping:
            now = self.clock()
            snapshot, self._fresh = self._latest, False
            try:
                if snapshot is not None:
                    if now >= next_publish:
                        next_publish = now + self.publish_period
                        self._sid = (self._sid + 1) % 253   # SID ties a 127250 to its 127251
                        self._send(PGN_HEADING, heading_fields(snapshot, self._sid), now)
                        self._send(PGN_RATE, rate_fields(snapshot, self._sid), now)
                    if now >= next_control:
                        next_control = now + self.control_period
                        self._send(PGN_CONTROL, control_fields(snapshot), now)
            except Exception:  # noqa: BLE001 — one bad snapshot must not end the sender (guard logs it)
                self.counts["errors"] += 1
                self._guard.failed()
            self._worker.wait(max(0.001, min(next_publish, next_control) - self.clock()))
