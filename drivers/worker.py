"""`WorkerThread`: one daemon thread and its stop flag, started and stopped by the same rules everywhere.

Readers, senders and emulators each run one loop on a daemon thread that polls a stop event.
The start/stop/join rules used to be copied into every class, with small differences (whether
start clears the event, whether a join that times out is logged, how "the thread has died" is
told from "the thread was stopped"). They live here once:

* `start(*args)` clears the stop flag and starts a new thread running `target(*args)`; it refuses
  (RuntimeError) while a thread is started, or while one that stop() gave up on still runs, so a
  second loop never runs beside the first.
* `stop()` sets the flag, calls `wake` (for a loop that sleeps on an event of its own), and joins
  for `join_timeout` s (not when called from the worker itself, which cannot wait for its own end);
  a thread that did not end in time is logged as a warning, naming it, and `stop()` returns False.
* The loop polls `stopping` or sleeps in `wait(seconds)`, which returns early (True) on stop.
* `started`, `alive` and `died` tell an owner whether its loop runs, and whether it ended on its
  own (a bug, an uncaught error) while nobody asked it to, so the owner can raise an alarm.

`start()` and `stop()` are meant to be called by the owner from one thread (`stop()` also from the
worker itself); the properties may be read from any thread.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable

log = logging.getLogger(__name__)

JOIN_TIMEOUT_S = 2.0


class WorkerThread:
    """One daemon thread running `target(*args)` until `stop()`; see the module docstring."""

    def __init__(self, target: Callable[..., object], name: str, join_timeout: float = JOIN_TIMEOUT_S,
                 wake: Callable[[], object] | None = None, logger: logging.Logger | None = None) -> None:
        """`wake` is called by stop() once the flag is set (e.g. the loop's own Event's `set`);
        the warning of a thread that did not stop goes to `logger` (this module's by default)."""
        self.target = target
        self.name = name
        self.join_timeout = join_timeout
        self.wake = wake
        self.logger = logger or log
        self._stop = threading.Event()
        self._lock = threading.Lock()                    # start() against a stop() from the new thread itself
        self._thread: threading.Thread | None = None     # between start() and the end of stop()
        self._lingering: threading.Thread | None = None  # stopped, but not seen to end

    # --- the owner ---------------------------------------------------------------------------
    def start(self, *args: object) -> None:
        """Clear the stop flag and start the thread. RuntimeError if it is already started (stop it
        first), or if the thread of an earlier run still runs `join_timeout` s after its stop()."""
        if self._thread is not None:
            raise RuntimeError(f"worker thread {self.name!r} is already started")
        lingering = self._lingering
        if lingering is not None:
            # Clearing the flag would let it run on beside the new thread: wait for it, or refuse.
            lingering.join(timeout=self.join_timeout)
            if lingering.is_alive():
                raise RuntimeError(f"worker thread {self.name!r} of an earlier run is still running")
            self._lingering = None
        with self._lock:   # held until _thread is set: a stop() the new loop calls at once finds it
            if self._thread is not None:
                raise RuntimeError(f"worker thread {self.name!r} is already started")
            self._stop.clear()
            thread = threading.Thread(target=self.target, args=args, name=self.name, daemon=True)
            thread.start()
            self._thread = thread

    def stop(self) -> bool:
        """Set the stop flag and wait up to `join_timeout` s for the thread to end.

        True if it ended (or was not started). False, with a warning, if it is still running;
        False without one when called from the worker thread itself (it ends once its loop returns).
        """
        self._stop.set()
        if self.wake is not None:
            self.wake()
        with self._lock:   # never held while joining: the worker may call stop() meanwhile
            thread = self._thread
            if thread is None:
                return True
            if thread is threading.current_thread():
                self._thread, self._lingering = None, thread
                return False
        thread.join(timeout=self.join_timeout)
        self._thread = None
        if thread.is_alive():
            self._lingering = thread
            self.logger.warning("worker thread %r did not stop within %.1f s", self.name, self.join_timeout)
            return False
        return True

    # --- the loop ------------------------------------------------------------------------------
    @property
    def stopping(self) -> bool:
        """stop() has been called (since the last start()): the loop should return."""
        return self._stop.is_set()

    def wait(self, seconds: float) -> bool:
        """Sleep up to `seconds`, less if stop() is called; True if it was (the loop should return)."""
        return self._stop.wait(seconds)

    # --- state, from any thread ------------------------------------------------------------------
    @property
    def started(self) -> bool:
        """start() has been called and stop() has not finished (the thread may have died meanwhile)."""
        return self._thread is not None

    @property
    def alive(self) -> bool:
        """The started thread is running (False before start() and after stop())."""
        thread = self._thread
        return thread is not None and thread.is_alive()

    @property
    def died(self) -> bool:
        """Started, not asked to stop, and the thread has ended: its loop returned or raised on its own."""
        thread = self._thread
        return thread is not None and not thread.is_alive() and not self._stop.is_set()
