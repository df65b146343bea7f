"""An emulated NMEA 2000 steering gear (a rudder drive unit) on a python-can bus.

It claims an address (class 40 Steering, function 155 Rudder), takes the orders the daemon's
CAN gear sends — 127245 angle order, 127245 direction order (port/starboard/no order) and our
proprietary rudder-rate order (PGN 65320, docs/nmea2000.md) — moves a rudder with the sim's
limits and servo lag (drivers/sim/gear.py), and reports 127245 position at 10 Hz. Like real
gear it stops by itself: no order for `watchdog_s` (0.5 s) and it stands still.

Faults (`set_fault(name, active)`):
- "stall": the drive stalls — the rudder does not move whatever is ordered (position still reported);
- "stuck": a stuck valve or relay — the gear keeps doing the order it had, ignoring new orders
  and its own watchdog (a runaway to the stop);
- "slow": the rudder moves at `slow_factor` of its speed (a weak pump, air in the hydraulics);
- "reversed": the motor wired the wrong way round (rates and directions reversed, angles mirrored);
- "bus_off": the controller went bus-off — nothing sent, nothing received (so its watchdog stops it).

The ship hook: a vessel whose rudder this gear drives is built with `follower_gear_params(...)`
(an angle gear that reaches its order within one step) and stepped with
`vessel.step(dt, emulator.rudder_angle)`; `rudder_angle` is safe to read from any thread. With
`run_thread=False` the owner calls `step(dt)` itself instead (a deterministic, stepped rig).
"""

from __future__ import annotations

import dataclasses
import logging
import threading
import time
from collections import Counter
from collections.abc import Callable
from typing import Any

from minorsky.drivers.n2k import codec
from minorsky.drivers.n2k.bus import CanBus
from minorsky.drivers.n2k.frames import CanId
from minorsky.drivers.n2k.node import FUNCTION_RUDDER, Node, NodeIdentity
from minorsky.drivers.sim.gear import SteeringGear as GearModel
from minorsky.drivers.sim.params import GearParams
from minorsky.drivers.worker import WorkerThread

log = logging.getLogger(__name__)

PGN_RUDDER = 127245
DIRECTION_NO_ORDER, DIRECTION_STARBOARD, DIRECTION_PORT = 0, 1, 2
FAULTS = ("stall", "stuck", "slow", "reversed", "bus_off")


def follower_gear_params(max_angle: float) -> GearParams:
    """Gear params for a SimulatedVessel whose rudder is this emulator's: an angle gear fast
    enough to reach `vessel.step(dt, emulator.rudder_angle)`'s order within the step."""
    return GearParams(steering="angle", max_angle=max_angle, max_rate=1000.0, servo_time_constant=0.0,
                      deadband=0.0)


@dataclasses.dataclass(frozen=True, slots=True)
class GearCommand:
    kind: str          # "rate" (rad/s), "direction" (±1, starboard +), "angle" (rad)
    value: float


class EmulatedSteeringGear:
    """A rudder drive unit answering on the bus like real gear; thread-safe and stoppable."""

    def __init__(self, bus: CanBus, params: GearParams | None = None, *, instance: int = 0,
                 unique_number: int = 0x5EA, preferred_address: int = 160, report_hz: float = 10.0,
                 watchdog_s: float = 0.5, step_hz: float = 50.0, slow_factor: float = 0.25,
                 run_thread: bool = True, clock: Callable[[], float] = time.monotonic) -> None:
        self.bus = bus
        self.params = params or GearParams()
        self.instance = instance
        self.report_period = 1.0 / report_hz
        self.watchdog_s = watchdog_s
        self.step_period = 1.0 / step_hz
        self.slow_factor = slow_factor
        self.run_thread = run_thread
        self.clock = clock
        self.node = Node(bus, NodeIdentity(unique_number=unique_number, device_function=FUNCTION_RUDDER,
                                           model_id="Minorsky emulated steering gear"),
                         preferred_address, heartbeat_interval=60.0, transmit_pgns=(PGN_RUDDER,),
                         receive_pgns=(PGN_RUDDER, codec.RATE_ORDER_PGN))  # claims on real time
        self.node.subscribe(PGN_RUDDER, self._on_rudder)
        self.node.subscribe(codec.RATE_ORDER_PGN, self._on_rate_order)
        self.counts: Counter[str] = Counter()
        self.faults: set[str] = set()
        self._lock = threading.Lock()
        self._rate_model = GearModel(dataclasses.replace(self.params, steering="rate"))
        self._angle_model = GearModel(dataclasses.replace(self.params, steering="angle"))
        self._command: GearCommand | None = None
        self._order_time = -1e9
        self._frozen: GearCommand | None = None    # the "stuck" fault's order
        self._worker = WorkerThread(self._run, "emulated-gear")
        self._started_bus = False
        self.watchdog_stops = 0

    # --- the ship hook -----------------------------------------------------------------------
    @property
    def rudder_angle(self) -> float:
        """The rudder angle now (rad, starboard +)."""
        with self._lock:
            return self._rate_model.angle

    @property
    def command(self) -> GearCommand | None:
        """The order the gear is carrying out (None: standing still)."""
        with self._lock:
            return self._command

    # --- faults ------------------------------------------------------------------------------
    def set_fault(self, fault: str, active: bool = True) -> None:
        if fault not in FAULTS:
            raise ValueError(f"unknown fault {fault!r}: one of {FAULTS}")
        with self._lock:
            if active:
                self.faults.add(fault)
            else:
                self.faults.discard(fault)
            if fault == "stuck":
                self._frozen = self._command if active else None
        if fault == "bus_off":
            self.bus.muted = active
            if not active:
                self.node.reclaim()  # a controller back from bus-off claims its address again
        log.warning("emulated gear: fault %s %s", fault, "on" if active else "off")

    # --- orders from the bus (reader thread) -------------------------------------------------
    def _accept(self, command: GearCommand | None) -> None:
        with self._lock:
            self._command = command
            self._order_time = self.clock()
        self.counts["orders"] += 1

    def _on_rudder(self, header: CanId, payload: bytes, stamp: float) -> None:
        fields = codec.decode(PGN_RUDDER, payload, self.counts)
        if fields is None or fields.get("instance") != self.instance:
            return
        angle, direction = fields.get("angleOrder"), fields.get("directionOrder")
        if angle is not None:
            self._accept(GearCommand("angle", angle))
        elif direction == DIRECTION_STARBOARD:
            self._accept(GearCommand("direction", 1.0))
        elif direction == DIRECTION_PORT:
            self._accept(GearCommand("direction", -1.0))
        elif direction == DIRECTION_NO_ORDER:
            self._accept(None)
        # else: another unit's position report, not an order

    def _on_rate_order(self, header: CanId, payload: bytes, stamp: float) -> None:
        fields = codec.decode(codec.RATE_ORDER_PGN, payload, self.counts)
        if fields is None or fields["instance"] != self.instance:
            return
        rate = fields["rudderRateOrder"]
        self._accept(None if rate is None else GearCommand("rate", rate))

    # --- motion ------------------------------------------------------------------------------
    def step(self, dt: float) -> None:
        """Move the rudder for dt seconds under the current order (called by the thread, or the owner)."""
        if dt <= 0.0:
            return
        now = self.clock()
        with self._lock:
            faults = set(self.faults)
            if "stuck" in faults:
                command = self._frozen
            else:
                command = self._command
                if command is not None and now - self._order_time > self.watchdog_s:
                    self._command = command = None
                    self.watchdog_stops += 1
                    log.warning("emulated gear: no order for %.1f s, stopping", self.watchdog_s)
            if "stall" in faults:
                self._rate_model.rate = 0.0
                return
            if "slow" in faults:
                dt *= self.slow_factor
            sign = -1.0 if "reversed" in faults else 1.0
            self._move(dt, command, sign)

    def _move(self, dt: float, command: GearCommand | None, sign: float) -> None:
        rate_model, angle_model = self._rate_model, self._angle_model
        if command is not None and command.kind == "angle":
            angle_model.angle, angle_model.rate = rate_model.angle, rate_model.rate
            angle_model.step(dt, sign * command.value)
            rate_model.angle, rate_model.rate = angle_model.angle, angle_model.rate
            return
        if command is None:
            order = 0.0
        elif command.kind == "direction":
            order = sign * command.value * self.params.max_rate
        else:
            order = sign * command.value
        rate_model.step(dt, order)

    def _report(self) -> None:
        payload = codec.encode(PGN_RUDDER, {"instance": self.instance, "position": self.rudder_angle})
        if self.node.send(PGN_RUDDER, payload):
            self.counts["reports"] += 1

    # --- lifecycle ---------------------------------------------------------------------------
    def start(self) -> None:
        if not self.bus.running:
            self.bus.start()
            self._started_bus = True
        self.node.start()
        self._worker.start()

    def stop(self) -> None:
        self._worker.stop()
        self.node.stop()
        if self._started_bus:
            self.bus.stop()
            self._started_bus = False

    def _run(self) -> None:
        last = self.clock()
        next_report = last
        while not self._worker.stopping:
            now = self.clock()
            if self.run_thread:
                self.step(min(now - last, 0.2))
            last = now
            if now >= next_report:
                next_report = now + self.report_period
                self._report()
            self._worker.wait(self.step_period)

    def stats(self) -> dict[str, Any]:
        return {"counts": dict(self.counts), "watchdog_stops": self.watchdog_stops,
                "node": dict(self.node.counts), "bus": dict(self.bus.counts), "address": self.node.address}
