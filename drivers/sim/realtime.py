"""The simulated vessel behind the real driver path: its own thread, real time, a gear watchdog.

The thread steps the vessel on the monotonic clock by deadline and publishes every reading with
the time it was taken, exactly as an instrument driver would; the steering gear side takes
orders from the control loop and, like real gear, stops moving when orders stop coming.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable

from minorsky.drivers.base import RawReading, ReadingSink
from minorsky.drivers.sim.vessel import SimulatedVessel
from minorsky.drivers.worker import WorkerThread

log = logging.getLogger(__name__)

ORDER_TIMEOUT_S = 0.5  # the gear's own watchdog: no order for this long means no movement


class SimulatedVesselDriver:
    """Runs a SimulatedVessel in real time; is both a Driver and a SteeringGear."""

    name = "sim"

    def __init__(self, vessel: SimulatedVessel, step_hz: float = 50.0,
                 clock: Callable[[], float] = time.monotonic, epoch: float | None = None) -> None:
        self.vessel = vessel
        self.steering = vessel.steering
        self.step_period = 1.0 / step_hz
        self.clock = clock
        self.epoch = clock() if epoch is None else epoch
        self._lock = threading.Lock()
        self._order: float | None = None
        self._order_time = -1e9
        self._released = True
        self._worker = WorkerThread(self._run, "sim-vessel")
        self.watchdog_stops = 0  # times the gear stopped itself for want of orders
        self.silenced: set[str] = set()  # fault injection: instruments that have gone quiet
        self.reversed_wiring = False     # fault injection: the gear's motor wired the wrong way round
        self.thread_cpu_s = 0.0          # CPU of the simulation thread (benchmarks take it out)
        self.latest: dict[str, float] = {}  # every instrument's latest value, silenced or not (HIL taps)

    # --- SteeringGear ---------------------------------------------------------------------
    def order(self, value: float) -> None:
        with self._lock:
            self._order, self._order_time, self._released = value, self.clock(), False

    def hold(self) -> None:
        with self._lock:
            self._order, self._order_time = None, self.clock()

    def release(self) -> None:
        with self._lock:
            self._order, self._released = None, True

    @property
    def released(self) -> bool:
        with self._lock:
            return self._released

    def _gear_order(self, now: float) -> float:
        """What the gear does this step: the order, or standing still."""
        with self._lock:
            order, order_time = self._order, self._order_time
        standing = 0.0 if self.steering == "rate" else self.vessel.truth().rudder
        if order is None:
            return standing
        if self.reversed_wiring:
            order = -order  # a rate reversed, or an angle gear mirrored about midships
        if now - order_time > ORDER_TIMEOUT_S:
            self.watchdog_stops += 1
            with self._lock:
                self._order = None
            log.warning("simulated gear: no order for %.1f s, stopping the rudder", now - order_time)
            return standing
        return order

    # --- Driver ---------------------------------------------------------------------------
    def start(self, sink: ReadingSink) -> None:
        self._worker.start(sink)

    def stop(self) -> None:
        self._worker.stop()
        self.vessel.close()

    def _run(self, sink: ReadingSink) -> None:
        cpu_start = time.thread_time()
        try:
            self._simulate(sink)
        finally:
            self.thread_cpu_s = time.thread_time() - cpu_start

    def _simulate(self, sink: ReadingSink) -> None:
        deadline = self.clock()
        last = deadline
        while not self._worker.stopping:
            now = self.clock()
            dt = now - last
            if dt > 0.0:
                self.vessel.step(min(dt, 0.2), self._gear_order(now))
                last = now
            stamp = now - self.epoch
            for source, value in self.vessel.readings().items():
                self.latest[source] = value
                if source not in self.silenced:
                    sink.put(RawReading(source, value, stamp))
            deadline += self.step_period
            if deadline < now:  # overran: skip, do not try to catch up in a burst
                deadline = now + self.step_period
            self._worker.wait(max(0.0, deadline - self.clock()))
