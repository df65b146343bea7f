"""`LoopGuard`: keeps a long-running worker thread alive through one failed iteration.

A bug or an unexpected value in one iteration must not end a reader, sender or worker thread
silently (the bus, the telemetry, the heartbeat or the command replies would stop while the
daemon believes them running). The loop catches the iteration's exception and calls `failed()`:
counted, and logged with its traceback at most once per `interval` s, so a fault repeating every
iteration cannot flood the log. Shared by the CAN, MAVLink and Zenoh backends.

`RejectLog` does the same for input dropped as corrupt (a bad checksum, a malformed line, a field
out of range): counted elsewhere, and here one WARNING per reason at most every `interval` s with
how many since the last one and the latest example, so corruption is visible in the log without
flooding it.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

log = logging.getLogger(__name__)

LOG_INTERVAL_S = 10.0
EXAMPLE_CHARS = 80   # how much of the latest rejected input a warning quotes


class _RateLimitedLog:
    """A named logger that speaks at most every `interval` s (on an injectable clock)."""

    def __init__(self, name: str, logger: logging.Logger | None = None, interval: float = LOG_INTERVAL_S,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.name = name
        self.logger = logger or log
        self.interval = interval
        self.clock = clock


class LoopGuard(_RateLimitedLog):
    def __init__(self, name: str, logger: logging.Logger | None = None, interval: float = LOG_INTERVAL_S,
                 clock: Callable[[], float] = time.monotonic) -> None:
        super().__init__(name, logger, interval, clock)
        self.errors = 0
        self._last_logged = -math.inf
        self._unlogged = 0

    def failed(self, what: str = "an iteration") -> None:
        """Call from an `except` block: counts the error and logs it (rate-limited) with its traceback."""
        self.errors += 1
        now = self.clock()
        if now - self._last_logged < self.interval:
            self._unlogged += 1
            return
        self.logger.exception("%s: %s failed (%d errors, %d not logged since the last); going on",
                              self.name, what, self.errors, self._unlogged)
        self._last_logged, self._unlogged = now, 0


@dataclass(slots=True)
class _ReasonLog:
    last_logged: float = -math.inf
    unlogged: int = 0        # dropped since the last warning for this reason
    since: float = -math.inf  # when the first of those came


class RejectLog(_RateLimitedLog):
    """Corrupt input dropped by a reader: one rate-limited WARNING per reason (see the module docstring).

    The first rejection of a reason is logged at once; later ones at most every `interval` s, as
    "gyro: 50 dropped (checksum) in 10 s, last: '...'". Safe to call from any thread.
    """

    def __init__(self, name: str, logger: logging.Logger | None = None, interval: float = LOG_INTERVAL_S,
                 clock: Callable[[], float] = time.monotonic) -> None:
        super().__init__(name, logger, interval, clock)
        self.total = 0
        self._reasons: dict[str, _ReasonLog] = {}
        self._lock = threading.Lock()

    def rejected(self, reason: str, example: object = "") -> None:
        now = self.clock()
        with self._lock:
            self.total += 1
            state = self._reasons.setdefault(reason, _ReasonLog())
            if state.unlogged == 0:
                state.since = now
            state.unlogged += 1
            if now - state.last_logged < self.interval:
                return
            count, window = state.unlogged, now - state.since
            first = state.last_logged == -math.inf
            state.last_logged, state.unlogged = now, 0
        if isinstance(example, str):
            shown = repr(example[:EXAMPLE_CHARS] + ("…" if len(example) > EXAMPLE_CHARS else ""))
        else:   # bytes and the like: their repr, cut
            shown = repr(example)
            shown = shown[:EXAMPLE_CHARS] + ("…" if len(shown) > EXAMPLE_CHARS else "")
        if first:
            self.logger.warning("%s: %d dropped (%s), last: %s", self.name, count, reason, shown)
        else:
            self.logger.warning("%s: %d dropped (%s) in %.0f s, last: %s", self.name, count, reason,
                                window, shown)
