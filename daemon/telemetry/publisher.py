"""Zenoh telemetry, a TickOutput: the control thread only hands small tuples to a bounded queue.

`publish()` (control thread) decimates to the configured rates and appends to a deque with a
maximum length: when the publisher thread falls behind, the oldest item is dropped and counted,
so a slow network or a subscriber that never reads can never hold the tick. The publisher
thread serialises to JSON and puts with congestion control DROP (Zenoh's default for put).
"""

from __future__ import annotations

import json
import logging
import threading
from collections import deque
from collections.abc import Callable
from typing import Any

import zenoh

from minorsky.daemon.alarms import AlarmEvent
from minorsky.daemon.snapshot import TickSnapshot, state_message
from minorsky.daemon.telemetry import messages
from minorsky.daemon.telemetry.session import vessel_key
from minorsky.drivers.loop_guard import LoopGuard
from minorsky.drivers.worker import WorkerThread
from minorsky.estimation.readings import Reading
from minorsky.estimation.results import UpdateResult

log = logging.getLogger(__name__)

Updates = dict[str, list[tuple[Reading, UpdateResult]]]
MAX_HELD_READINGS = 4 * messages.MAX_READINGS_PER_MESSAGE  # per source between two state messages


class Decimator:
    """True once per period of daemon time (on the tick's own clock, so sim and real time agree)."""

    def __init__(self, rate_hz: float) -> None:
        self.period = 1.0 / rate_hz
        self._next: float | None = None

    def due(self, now: float) -> bool:
        if self._next is not None and now < self._next - 1e-9:
            return False
        self._next = now + self.period if self._next is None or now - self._next >= self.period else self._next + self.period
        return True


class TelemetryPublisher:
    """The `state`, `estimate`, `sources/<name>`, `alarms` and `loop` keys of one vessel."""

    name = "zenoh"

    def __init__(self, vessel_id: str, state_rate_hz: float, loop_rate_hz: float, queue_size: int,
                 session: Callable[[], zenoh.Session | None],
                 counters: Callable[[], dict[str, int]] = dict) -> None:
        self._vessel = vessel_id
        self._session = session
        self._counters = counters
        self._state = Decimator(state_rate_hz)
        self._loop = Decimator(loop_rate_hz)
        self._queue: deque[tuple[Any, ...]] = deque(maxlen=queue_size)
        self._wake = threading.Event()
        self._worker = WorkerThread(self._run, "zenoh-telemetry", wake=self._wake.set)
        self._publishers: dict[str, zenoh.Publisher] = {}
        self._guard = LoopGuard("zenoh telemetry", log)
        self._held: Updates = {}
        self._durations: list[float] = []
        self.dropped = 0     # items the queue overflowed (oldest first)
        self.published = 0   # messages put
        self.put_errors = 0

    # --- the control thread --------------------------------------------------------------
    def publish(self, snapshot: TickSnapshot) -> None:
        if self._worker.died:
            # Nothing would be published: the daemon cuts this output off and raises the OUTPUT alarm.
            raise RuntimeError("the zenoh telemetry thread has ended")
        if snapshot.tick_duration is not None:
            self._durations.append(snapshot.tick_duration)
        for reading, update in snapshot.result.updates:
            held = self._held.setdefault(reading.source, [])
            held.append((reading, update))
            if len(held) > MAX_HELD_READINGS:
                del held[:len(held) - messages.MAX_READINGS_PER_MESSAGE]
        for event in snapshot.events:
            self._enqueue(("alarm", event, snapshot.active_alarms))
        if self._state.due(snapshot.time):
            self._enqueue(("state", snapshot, self._held))
            self._held = {}
        if self._loop.due(snapshot.time):
            self._enqueue(("loop", snapshot.time, snapshot.tick_period, self._durations, snapshot.active_alarms))
            self._durations = []

    def _enqueue(self, item: tuple[Any, ...]) -> None:
        if len(self._queue) == self._queue.maxlen:
            self.dropped += 1  # deque drops the oldest itself; only the count is ours
        self._queue.append(item)
        self._wake.set()

    # --- the publisher thread --------------------------------------------------------------
    def start(self) -> None:
        self._worker.start()

    def close(self) -> None:
        self._worker.stop()
        for publisher in self._publishers.values():
            try:
                publisher.undeclare()
            except zenoh.ZError as err:
                log.debug("zenoh: undeclaring a publisher: %s", err)
        self._publishers.clear()

    def _run(self) -> None:
        while not self._worker.stopping:
            self._wake.wait(0.5)
            self._wake.clear()  # cleared before draining: an item queued meanwhile sets it again
            while self._queue and not self._worker.stopping:
                item = self._queue.popleft()
                try:
                    self._handle(item)
                except (zenoh.ZError, ValueError, TypeError) as err:  # a bad value or a closed session: count, go on
                    self.put_errors += 1
                    log.warning("zenoh: publishing %s failed: %s", item[0], err)
                except Exception:  # noqa: BLE001 — anything else (a bug) must not end the thread (guard logs it)
                    self.put_errors += 1
                    self._guard.failed()

    def _handle(self, item: tuple[Any, ...]) -> None:
        kind = item[0]
        if kind == "state":
            snapshot: TickSnapshot = item[1]
            updates: Updates = item[2]
            self._put("state", state_message(snapshot))
            self._put("estimate", messages.estimate_message(snapshot.result.estimate, snapshot.time))
            for name in sorted(set(updates) | set(snapshot.sources)):
                self._put(f"sources/{messages.source_key_name(name)}",
                          messages.source_message(name, snapshot.time, updates.get(name, []), snapshot.sources.get(name)))
        elif kind == "alarm":
            event: AlarmEvent = item[1]
            self._put("alarms", messages.alarm_event_message(event, item[2]))
        elif kind == "loop":
            counters = {"telemetry_dropped": self.dropped, "telemetry_published": self.published,
                        "telemetry_put_errors": self.put_errors, **self._counters()}
            self._put("loop", messages.loop_message(item[1], item[2], item[3], counters, item[4]))

    def _put(self, suffix: str, message: dict[str, Any]) -> None:
        session = self._session()
        if session is None:
            return
        publisher = self._publishers.get(suffix)
        if publisher is None:
            publisher = session.declare_publisher(vessel_key(self._vessel, suffix), encoding="application/json",
                                                  congestion_control=zenoh.CongestionControl.DROP)
            self._publishers[suffix] = publisher
        publisher.put(json.dumps(message, separators=(",", ":"), allow_nan=False))
        self.published += 1
