"""Steering gear on NMEA 2000: the daemon's orders as frames, re-sent by a sender thread.

Kinds (config `gear`):
- "angle": 127245 with the angle order (rad), the direction order left "not available";
- "rate-pulses": 127245 direction order (move to starboard / to port / no order) as
  time-proportional pulses: in each `pulse_period`, on for duty·period with duty = |rate|/max_rate;
- "rate-pgn": our proprietary PGN 65320 carrying the rudder-rate order in rad/s (docs/nmea2000.md).

`order()` only stores the value (the control tick never waits on the bus); the sender thread
sends the latest order at `order_rate_hz` (≥ 10 Hz), and at once on a pulse edge. An order older
than STALE_ORDER_S is not re-sent — a stalled control loop must not keep the rudder moving —
and "no order" goes out instead, as after `hold()` and `release()` (at NO_ORDER_RATE_HZ).
The gear's 127245 position reports become "rudder_angle" readings; their silence for
`gear_timeout_s` raises the gear_link alarm through `report_alarm(bad, reason)`.

A non-finite order (NaN, ±inf: a bug upstream) is refused — counted, logged, and taken as
`hold()` — rather than turned into a frame: NaN would make a hard-over pulse or angle. Angle
orders are clamped to ±π, the range of 127245's angle order.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections import Counter, deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from minorsky.drivers.base import RawReading, ReadingSink
from minorsky.drivers.n2k import codec
from minorsky.drivers.n2k.frames import CanId
from minorsky.drivers.loop_guard import LOG_INTERVAL_S, LoopGuard, RejectLog
from minorsky.drivers.n2k.node import Node
from minorsky.drivers.worker import WorkerThread

log = logging.getLogger(__name__)

PGN_RUDDER = 127245
DIRECTION_NO_ORDER, DIRECTION_STARBOARD, DIRECTION_PORT = 0, 1, 2   # canboat DIRECTION_RUDDER
STALE_ORDER_S = 0.5
NO_ORDER_RATE_HZ = 2.0
MIN_ORDER_INTERVAL_S = 0.005  # a changed order goes out at once (the tick, ≤ 50 Hz, bounds the rate; this guards a runaway caller)
GEAR_KINDS = ("angle", "rate-pulses", "rate-pgn")


@dataclass(frozen=True, slots=True)
class SentOrder:
    """What one order frame meant (kept for checking the wire against the daemon's intent)."""

    time: float            # on the gear's clock
    pgn: int
    fields: dict[str, Any]


@dataclass(slots=True)
class GearSettings:
    kind: str                       # one of GEAR_KINDS
    instance: int = 0
    gear_address: int | None = None
    order_rate_hz: float = 10.0
    pulse_period: float = 1.0       # s
    min_pulse: float = 0.05         # s
    max_rate: float = math.radians(2.5)   # rad/s, the gear's rate when a pulse is on
    gear_timeout: float = 1.0       # s
    history: int = 4096             # SentOrder records kept


class CanSteeringGear:
    """A SteeringGear (and the Driver of its position feedback) over NMEA 2000."""

    name = "can-gear"

    def __init__(self, node: Node, settings: GearSettings, clock: Callable[[], float] = time.monotonic,
                 epoch: float | None = None, report_alarm: Callable[[bool, str], None] | None = None) -> None:
        if settings.kind not in GEAR_KINDS:
            raise ValueError(f"gear kind {settings.kind!r}: one of {GEAR_KINDS}")
        self.node = node
        self.settings = settings
        self.steering = "angle" if settings.kind == "angle" else "rate"
        self.clock = clock
        self.epoch = clock() if epoch is None else epoch
        self.report_alarm = report_alarm or (lambda bad, reason: None)
        self.counts: Counter[str] = Counter()
        self.sent: deque[SentOrder] = deque(maxlen=settings.history)
        self._lock = threading.Lock()
        self._order: float | None = None
        self._order_time = -1e9
        self._released = True
        self._wake = threading.Event()
        self._worker = WorkerThread(self._run, "can-gear", wake=self._wake.set)
        self._sink: ReadingSink | None = None
        self._last_feedback: float | None = None
        self._link_bad = False
        self._pulse_on: int | None = None   # direction of the pulse being sent
        self._guard = LoopGuard("CAN gear sender", log)
        self._sender_dead = False
        self._refused_logged = -math.inf   # when a non-finite order was last logged
        self._rejects = RejectLog("CAN gear 127245", log)
        node.subscribe(PGN_RUDDER, self._on_rudder)

    # --- SteeringGear (control thread: never blocks) ------------------------------------------
    def _check_sender(self) -> None:
        # A sender thread that ended (it should not: its loop catches each iteration's error)
        # sends nothing: the daemon must know, so gear_link goes up (once).
        if self._worker.died and not self._sender_dead:
            self._sender_dead = True
            log.error("CAN gear: the sender thread has ended; no orders reach the gear")
            self.report_alarm(True, "CAN gear sender thread ended: no orders reach the gear")

    def order(self, value: float) -> None:
        if not math.isfinite(value):
            self._refuse(value)
            self.hold()
            return
        self._check_sender()
        with self._lock:
            fresh = value != self._order
            self._order, self._order_time, self._released = value, self.clock(), False
        if fresh and self.settings.kind != "rate-pulses":
            self._wake.set()  # a new order goes on the bus now, not at the next repeat slot

    def _refuse(self, value: float) -> None:
        self.counts["non_finite_orders"] += 1
        now = self.clock()
        if now - self._refused_logged >= LOG_INTERVAL_S:   # once per interval: the tick may repeat it at 50 Hz
            self._refused_logged = now
            log.error("CAN gear: non-finite rudder order %r refused, holding (%d refused so far)",
                      value, self.counts["non_finite_orders"])

    def hold(self) -> None:
        self._check_sender()
        with self._lock:
            self._order = None
        self._wake.set()

    def release(self) -> None:
        with self._lock:
            self._order, self._released = None, True
        self._wake.set()

    @property
    def released(self) -> bool:
        with self._lock:
            return self._released

    # --- frames ------------------------------------------------------------------------------
    def _no_order(self) -> tuple[int, dict[str, Any]]:
        if self.settings.kind == "rate-pgn":
            return codec.RATE_ORDER_PGN, {"instance": self.settings.instance, "rudderRateOrder": None}
        return PGN_RUDDER, {"instance": self.settings.instance, "directionOrder": DIRECTION_NO_ORDER}

    def _frame_for(self, order: float, now: float) -> tuple[int, dict[str, Any]]:
        s = self.settings
        if s.kind == "angle":
            # canboat's range for the angle order (wider values do not encode): ±π
            return PGN_RUDDER, {"instance": s.instance, "angleOrder": max(-math.pi, min(math.pi, order))}
        if s.kind == "rate-pgn":
            return codec.RATE_ORDER_PGN, {"instance": s.instance, "rudderRateOrder": order}
        direction = self._pulse_direction(order, now)
        return PGN_RUDDER, {"instance": s.instance, "directionOrder": direction}

    def _pulse_direction(self, rate: float, now: float) -> int:
        s = self.settings
        duty = min(1.0, abs(rate) / s.max_rate) if s.max_rate > 0.0 else 0.0
        on_time = duty * s.pulse_period
        if on_time < s.min_pulse:
            return DIRECTION_NO_ORDER
        if s.pulse_period - on_time < s.min_pulse:
            on_time = s.pulse_period  # an off-gap too short to matter: stay on
        phase = math.fmod(now, s.pulse_period)
        if phase >= on_time:
            return DIRECTION_NO_ORDER
        return DIRECTION_STARBOARD if rate > 0.0 else DIRECTION_PORT

    def _next_edge(self, rate: float, now: float) -> float:
        """When the pulse next switches (for rate-pulses); infinity for the other kinds."""
        s = self.settings
        if s.kind != "rate-pulses":
            return math.inf
        start = now - math.fmod(now, s.pulse_period)
        on_time = min(1.0, abs(rate) / s.max_rate) * s.pulse_period
        edge = start + on_time
        return edge if edge > now + 1e-4 else start + s.pulse_period

    def _send(self, pgn: int, fields: dict[str, Any], now: float) -> None:
        try:
            payload = codec.encode(pgn, fields)
        except codec.EncodeError as error:
            self.counts["encode_errors"] += 1
            log.error("CAN gear: cannot encode %s: %s", fields, error)
            return
        if self.node.send(pgn, payload):
            self.counts["orders_sent"] += 1
            self.sent.append(SentOrder(now, pgn, fields))
        else:
            self.counts["orders_not_sent"] += 1

    # --- the sender thread -------------------------------------------------------------------
    def _run(self) -> None:
        period = 1.0 / self.settings.order_rate_hz
        idle_period = 1.0 / NO_ORDER_RATE_HZ
        next_send = self.clock()
        # What was last put on the bus, and when a changed order last went (repeats do not count).
        last_change, sent_order = -math.inf, None
        last_was_order = False
        while not self._worker.stopping:
            now = self.clock()
            failure: str | None = None
            try:
                with self._lock:
                    order, order_time = self._order, self._order_time
                active = order is not None and now - order_time <= STALE_ORDER_S
                if order is not None and not active:
                    self.counts["stale_orders"] += 1
                if active and order is not None:
                    pgn, fields = self._frame_for(order, now)
                    edge = self._next_edge(order, now)
                    changed = fields.get("directionOrder") != self._pulse_on
                    if now >= next_send or (self.settings.kind == "rate-pulses" and changed) or not last_was_order \
                            or (order != sent_order and now >= last_change + MIN_ORDER_INTERVAL_S):
                        if order != sent_order:
                            last_change = now
                        self._send(pgn, fields, now)
                        self._pulse_on = fields.get("directionOrder")
                        next_send, sent_order = now + period, order
                    last_was_order = True
                    wait = min(next_send, edge) - now
                    with self._lock:
                        if self._order != sent_order:  # changed within the rate limit: send when it allows
                            wait = min(wait, last_change + MIN_ORDER_INTERVAL_S - now)
                else:
                    if now >= next_send or last_was_order:
                        pgn, fields = self._no_order()
                        self._send(pgn, fields, now)
                        self._pulse_on = None
                        next_send = now + idle_period
                    last_was_order = False
                    wait = next_send - now
            except Exception as err:  # noqa: BLE001 — one bad iteration must not end the sender (guard logs it)
                self._guard.failed()
                failure, wait, last_was_order = f"CAN gear sender failing: {err!r}", period, False
            self._check_link(now, failure)
            self._wake.wait(max(0.001, min(wait, period)))
            self._wake.clear()

    def _check_link(self, now: float, failure: str | None = None) -> None:
        """gear_link is bad while the gear is silent or our own sender is failing (`failure`)."""
        last = self._last_feedback
        silent = last is None and now - self.epoch > self.settings.gear_timeout or \
            last is not None and now - last > self.settings.gear_timeout
        if (silent or failure is not None) and not self._link_bad:
            self._link_bad = True
            self.report_alarm(True, failure or f"no rudder position from the CAN gear for {self.settings.gear_timeout:.1f} s")
        elif not (silent or failure is not None) and self._link_bad:
            self._link_bad = False
            self.report_alarm(False, "CAN gear reporting again")

    # --- feedback (bus reader thread) --------------------------------------------------------
    def _on_rudder(self, header: CanId, payload: bytes, stamp: float) -> None:
        s = self.settings
        if s.gear_address is not None and header.source != s.gear_address:
            return
        outcome: Counter[str] = Counter()
        fields = codec.decode(PGN_RUDDER, payload, outcome)
        self.counts.update(outcome)
        if fields is None:
            for reason in outcome:   # a corrupt position report: counted, and logged rate-limited
                self._rejects.rejected(reason, f"from {header.source}: {payload.hex()}")
            return
        if fields.get("instance") != s.instance or fields.get("position") is None:
            return
        self._last_feedback = stamp
        sink = self._sink
        if sink is not None:
            sink.put(RawReading("rudder_angle", fields["position"], stamp - self.epoch))
            self.counts["feedback"] += 1

    # --- Driver ------------------------------------------------------------------------------
    def start(self, sink: ReadingSink) -> None:
        self._sink = sink
        self._sender_dead = False
        self._worker.start()

    def stop(self) -> None:
        self.release()
        self._worker.stop()
        pgn, fields = self._no_order()
        self._send(pgn, fields, self.clock())   # the last word is "no order"
        self._sink = None
