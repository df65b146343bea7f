"""The estimator taken back to before a frozen compass or a faulty gyro, and brought up to date on the rest.

A compass whose value freezes goes on pulling the estimate towards itself until its health calls
it frozen (`alarms.frozen_time_s` later, 10 s): on a turning ship the estimate is left behind the
true heading by most of that turn, and the gyro's bias has learned part of the turn as well. With
no other compass the helm then dead-reckons on that estimate (steering_modes): the error is
steered into the ship's course. This keeps checkpoints of the filter and the readings it was given
since; on the verdict the filter goes back to the last checkpoint at or before the frozen run began
and takes those readings again but the headings (the rate gyro, the rudder angle). A rate gyro that
sticks pulls the estimate the same way — the rate, and the disturbance estimate towards whatever
balances the rudder the law winds on — and is taken back alike, without its rates.
"""

from __future__ import annotations

import logging
from collections import deque

from minorsky.estimation import HeadingEstimator
from minorsky.estimation.heading_estimator import EstimatorCheckpoint
from minorsky.estimation.readings import Measures, Reading

log = logging.getLogger(__name__)

CHECKPOINT_INTERVAL_S = 1.0
MAX_SPAN_S = 60.0  # a longer frozen_time is only partly taken back (a replay of 60 s is ~2400 readings)


class EstimatorHistory:
    """Checkpoints every CHECKPOINT_INTERVAL_S over the last `span` s, and the readings given since."""

    def __init__(self, span: float) -> None:
        if not span > 0.0:
            raise ValueError(f"span must be > 0 s, got {span!r}")
        self.span = min(span, MAX_SPAN_S)
        self._checkpoints: deque[EstimatorCheckpoint] = deque()
        # (tick time, reading): in the order given, each after the checkpoint it follows.
        self._readings: deque[tuple[float, Reading]] = deque()

    @classmethod
    def for_frozen_time(cls, frozen_time: float) -> EstimatorHistory:
        """Long enough to reach back past a run found frozen (its evidence may start late in the run)."""
        return cls(2.0 * frozen_time + 5.0)

    def record(self, now: float, estimator: HeadingEstimator, readings: list[Reading]) -> None:
        """After a tick: the readings without a heading it was given, and a checkpoint when one is due."""
        if self._checkpoints and (estimator.time is None or estimator.generation != self._checkpoints[-1].generation):
            # The state was dropped (a long gap) or started afresh: nothing kept belongs to it.
            self._checkpoints.clear()
            self._readings.clear()
        self._readings.extend((now, r) for r in readings)
        if not self._checkpoints or now - self._checkpoints[-1].time >= CHECKPOINT_INTERVAL_S:
            checkpoint = estimator.checkpoint()
            if checkpoint is not None:
                self._checkpoints.append(checkpoint)
        while len(self._checkpoints) > 1 and now - self._checkpoints[1].time >= self.span:
            self._checkpoints.popleft()
        oldest = self._checkpoints[0].time if self._checkpoints else now
        while self._readings and self._readings[0][0] <= oldest:
            self._readings.popleft()

    def rewind(self, estimator: HeadingEstimator, since: float, now: float,
               without: Measures | None = Measures.HEADING, bias_correction: float = 0.0) -> float | None:
        """Take the estimator back to its last checkpoint at or before `since` (or the oldest kept),
        move its gyro bias by `bias_correction` (a drift found), give it again the readings since but
        those of the kind `without` (the frozen compass's headings; a faulty gyro's rates; None: all),
        and predict to `now`. Returns the checkpoint's time (None: nothing to go back to). The history
        starts over from here."""
        if not self._checkpoints:
            return None
        earlier = [c for c in self._checkpoints if c.time <= since]
        checkpoint = earlier[-1] if earlier else self._checkpoints[0]
        if not earlier:
            log.warning("estimator taken back only to %.1f s, not to %.1f s (history %.0f s)",
                        checkpoint.time, since, self.span)
        estimator.restore(checkpoint)
        if bias_correction:
            estimator.correct_bias(bias_correction)
        replayed = [r for tick, r in self._readings if tick > checkpoint.time and r.measures is not without]
        for reading in replayed:
            estimator.update(reading, learn=False)
        estimator.predict(now)
        if without is Measures.HEADING:
            cause = "the frozen compass"
        elif without is Measures.RATE:
            cause = "the faulty rate gyro"
        else:
            cause = "the gyro's bias moved"
        log.warning("estimator taken back %.1f s, to before %s; %d readings given again",
                    now - checkpoint.time, cause, len(replayed))
        self._checkpoints.clear()
        self._readings.clear()
        return checkpoint.time
