"""The rate gyro's turn against the steering compass's: a stuck, biased or wrong gyro found in seconds.

Over any interval the compass turns by ∫r (the wave yaw's part with it: the compass sees ψ_w, the
gyro ψ̇_w), so with a healthy gyro the mismatch

    M = wrap(ψ(t) − ψ(t − W)) − ∫ r_gyro dt  over the same interval

is noise (two compass readings) and the gyro's bias times W. The estimator's bias is not taken off:
on the 12 m boat in SS4 it stood at −1.3°/s for the first minute against a true 0.03°/s (the wave rate
and the bias are hard to tell apart at first), which alone made M 4° over 3 s; a bias of up to
BIAS_BUDGET is allowed for instead. A magnetic card shows ψ through its lag,
so its turn is compared with ∫L(r_gyro) instead (L: the card's first-order lag, τ = lags.magnetic_card_s,
unless the mapper already takes the lag out). A gyro that reads wrong makes M grow with the error's
integral; a compass that jumps makes M jump by the step and stay for W, then vanish. So the gyro
disagrees when |M| has stayed past the limit for longer than W (`persistence`): no single compass
step can do that.

Why it is needed: the daemon's health finds a stuck gyro frozen after `frozen_time_s` (10 s), and a
lone compass in the estimator's soft zone cannot pull the estimate back against it (its pull is
bounded): a gyro stuck at −10°/s took the 12 m boat 21° off course (17° by a magnetic card), one stuck at
−1°/s the Mariner 13° (fake-clock daemon, calm to SS4, no wind step).
"""

from __future__ import annotations

import math
from collections import deque

from minorsky.estimation.angles import wrap_pi

__all__ = ["GyroTurnCheck", "turn_limit"]

WINDOW_S = 3.0                       # s, the interval the turns are compared over
MIN_LIMIT = math.radians(2.5)        # rad: the least mismatch over the window that counts
NOISE_SIGMAS = 8.0                   # × the compass's noise (std, per reading): two readings' difference
BIAS_BUDGET = math.radians(0.5)      # rad/s of gyro bias allowed for (an uncalibrated MEMS gyro's)
PERSISTENCE_S = WINDOW_S + 1.0       # s past the limit before the gyro is said to disagree (> a step's W)


class GyroTurnCheck:
    """Feed the gyro's readings and the steering compass's; `disagrees` says whether they do now."""

    __slots__ = ("window", "persistence", "_gyro", "_integral", "_lagged", "_rate", "_time", "_headings",
                 "_source", "_card_lag", "_past_limit_since", "_judged_from", "mismatch")

    def __init__(self, window: float = WINDOW_S, persistence: float = PERSISTENCE_S) -> None:
        if not (window > 0.0 and persistence > window):
            raise ValueError(f"need window > 0 s and persistence > window, got {window!r}, {persistence!r}")
        self.window = window
        self.persistence = persistence
        self._time: float | None = None     # of the latest gyro reading
        self._rate = 0.0                    # the latest gyro reading, held until the next
        self._integral = 0.0                # ∫r_gyro (rad)
        self._lagged = (0.0, 0.0)           # (L(r_gyro) rad/s, ∫L(r_gyro) rad) for a card
        self._gyro: deque[tuple[float, float, float]] = deque()       # (time, ∫r, ∫L(r))
        self._headings: deque[tuple[float, float, float]] = deque()   # (time, heading, ∫ at that time)
        self._source: str | None = None
        self._card_lag = 0.0
        self._past_limit_since: float | None = None
        self._judged_from: float | None = None   # no comparison starts before (a card's L settling)
        self.mismatch: float | None = None  # rad, the latest comparison's M (None: none yet)

    def gyro(self, time: float, rate: float, timeout: float) -> None:
        """A valid rate-gyro reading (rad/s); a gap past `timeout` starts the comparison over."""
        if self._time is not None and (time - self._time > timeout or time < self._time):
            self._restart()
        if self._time is not None:
            self._advance(time)
        self._time, self._rate = time, rate
        self._gyro.append((time, self._integral, self._lagged[1]))
        while len(self._gyro) > 2 and time - self._gyro[1][0] > 2.0 * self.window:
            self._gyro.popleft()

    def _advance(self, time: float) -> None:
        dt = time - self._time
        u = self._rate
        self._integral += u * dt
        tau = self._card_lag
        if tau > 0.0:
            lagged, lagged_integral = self._lagged
            decay = math.exp(-dt / tau)
            lagged_integral += u * dt + (lagged - u) * tau * (1.0 - decay)
            self._lagged = (u + (lagged - u) * decay, lagged_integral)

    def _restart(self) -> None:
        self._gyro.clear()
        self._headings.clear()
        self._past_limit_since = None
        self.mismatch = None
        self._time = None

    def heading(self, time: float, source: str, heading: float, limit: float, card_lag: float) -> None:
        """A reading (valid at `time`, rad) of the steering compass, with the mismatch allowed over the
        window (rad, `turn_limit`) and the compass's lag to compare through (s, 0: none)."""
        if source != self._source or card_lag != self._card_lag:
            self._source, self._card_lag = source, card_lag
            self._lagged = (self._rate, 0.0)
            self._restart()
            # L(r) starts from a guess (the gyro's present rate; the card's own lagged rate is not
            # known): its error has faded after 3 τ.
            self._judged_from = time + 3.0 * card_lag
        turned = self._turned_at(time)
        if turned is None or (self._judged_from is not None and time < self._judged_from):
            return
        headings = self._headings
        headings.append((time, heading, turned))
        while len(headings) > 1 and time - headings[1][0] >= self.window:
            headings.popleft()
        then, heading_then, turned_then = headings[0]
        if time - then < 0.5 * self.window:
            return
        mismatch = wrap_pi(heading - heading_then) - (turned - turned_then)
        self.mismatch = mismatch
        if abs(mismatch) > limit:
            if self._past_limit_since is None:
                self._past_limit_since = time
        else:
            self._past_limit_since = None

    def _turned_at(self, time: float) -> float | None:
        """∫r (or ∫L(r) for a card) at `time`, between gyro readings as held; None outside the record."""
        record = self._gyro
        if not record or time < record[0][0]:
            return None
        column = 2 if self._card_lag > 0.0 else 1
        latest = record[-1]
        if time >= latest[0]:
            if self._time is None:
                return None
            dt = time - latest[0]
            if column == 1:
                return latest[1] + self._rate * dt
            lagged, _ = self._lagged
            tau = self._card_lag
            return latest[2] + self._rate * dt + (lagged - self._rate) * tau * (1.0 - math.exp(-dt / tau))
        for index in range(len(record) - 1, 0, -1):
            before, after = record[index - 1], record[index]
            if before[0] <= time <= after[0]:
                span = after[0] - before[0]
                share = 0.0 if span <= 0.0 else (time - before[0]) / span
                return before[column] + share * (after[column] - before[column])
        return None

    def disagrees(self, now: float) -> bool:
        return self._past_limit_since is not None and now - self._past_limit_since >= self.persistence


def turn_limit(heading_noise: float, resolution: float, window: float = WINDOW_S) -> float:
    """The mismatch over the window a healthy gyro and compass stay within (rad)."""
    return max(MIN_LIMIT, NOISE_SIGMAS * heading_noise + 2.0 * resolution) + BIAS_BUDGET * window
