"""The rate gyro's turn against the steering compass's: a gyro that sticks or goes wrong found in seconds.

Over any interval the compass turns by ∫r (the wave yaw's part with it: the compass sees ψ_w, the
gyro ψ̇_w), so with a healthy gyro the mismatch

    M = wrap(ψ(t) − ψ(t − W)) − ∫ r_gyro dt  over the same interval

is noise (two compass readings) plus the gyro's bias times W. A magnetic card shows ψ through its lag,
so its turn is compared with ∫L(r_gyro) instead (L: the card's first-order lag, τ = lags.magnetic_card_s).

The bias is the check's own: the slow mean of M/W (a running mean over the first BIAS_TIME_S, then
an exponential one), which a gyro that *changes* — sticks, jumps, dies at zero — outruns. The
estimator's bias is not used: on the 12 m boat in SS4 it stood at −1.3°/s for a minute against a true
0.03°/s, and fixed allowances either missed a stuck gyro or failed a healthy one biased by 1.5°/s (an
uncalibrated MEMS gyro's; found by review). Nothing is judged before BIAS_SETTLE_S of comparisons.

The gyro disagrees when |M − b·W| has stayed past the limit for PERSISTENCE_S — longer than the
window, so one compass jump (which makes the turns differ for one window) is never taken for the gyro
— while the compass itself moves (a compass unchanged through the window may be the frozen one: it is
not judged then) and readings of both keep coming (no verdict outlives the comparisons).

Why it is needed: the daemon's health finds a stuck gyro frozen after `frozen_time_s` (10 s), and a
lone compass in the estimator's soft zone cannot pull the estimate back against it (its pull is
bounded): a gyro stuck at −10°/s took the 12 m boat 21° off course (17° by a magnetic card), and
one stuck at −1°/s the Mariner 13° (fake-clock daemon, SS4, no wind step).
"""

from __future__ import annotations

import math
from collections import deque

from minorsky.daemon.first_order_lag import lag_step
from minorsky.estimation.angles import wrap_pi

__all__ = ["GyroTurnCheck", "turn_limit"]

WINDOW_S = 3.0                       # s, the interval the turns are compared over
MIN_LIMIT = math.radians(3.0)        # rad: the least mismatch over the window that counts (healthy: ≤ 1.7°)
NOISE_SIGMAS = 8.0                   # × the compass's noise (std, per reading): two readings' difference
TURN_SHARE = 0.15                    # of the window's turn: a gyro's scale error, a card's τ set wrong
PERSISTENCE_S = WINDOW_S + 1.0       # s past the limit before the gyro is said to disagree (> a step's W)
BIAS_TIME_S = 30.0                   # s, the bias's averaging time
BIAS_SETTLE_S = 10.0                 # s of comparisons before any verdict (the bias learned first)
GAP_INTERVALS = 3.0                  # a gyro gap longer than this many of its intervals starts over
RECORD_S = 2.0 * WINDOW_S + 10.0     # s of gyro record kept: the window, and a compass's latency


class GyroTurnCheck:
    """Feed the gyro's readings and the steering compass's; `disagrees` says whether they do now."""

    __slots__ = ("window", "persistence", "_time", "_rate", "_interval", "_integral", "_lagged", "_gyro",
                 "_headings", "_source", "_card_lag", "_started", "_bias", "_past_limit_since",
                 "_last_compared", "_bias_time", "mismatch")

    def __init__(self, window: float = WINDOW_S, persistence: float = PERSISTENCE_S) -> None:
        if not (window > 0.0 and persistence > window):
            raise ValueError(f"need window > 0 s and persistence > window, got {window!r}, {persistence!r}")
        self.window = window
        self.persistence = persistence
        self._time: float | None = None     # of the latest gyro reading
        self._rate = 0.0                    # the latest gyro reading, held until the next
        self._interval: float | None = None  # the gyro's usual interval between readings (s)
        self._integral = 0.0                # ∫r_gyro (rad)
        self._lagged = (0.0, 0.0)           # (L(r_gyro) rad/s, ∫L(r_gyro) rad) for a card
        self._gyro: deque[tuple[float, float, float]] = deque()       # (time, ∫r, ∫L(r))
        self._headings: deque[tuple[float, float, float]] = deque()   # (time, heading, ∫ at that time)
        self._source: str | None = None
        self._card_lag = 0.0
        self._started: float | None = None  # when the present run of comparisons may start (s)
        self._bias: tuple[float, float] | None = None   # (b rad/s, since when it is learned)
        self._bias_time = 0.0                           # of its latest sample
        self._past_limit_since: float | None = None
        self._last_compared: float | None = None
        self.mismatch: float | None = None  # rad, the latest comparison's M − b·W (None: none yet)

    # ------------------------------------------------------------------ evidence

    def gyro(self, time: float, rate: float, timeout: float) -> None:
        """A valid rate-gyro reading (rad/s); a gap past a few of its intervals (or `timeout`) starts over."""
        last = self._time
        if last is not None:
            gap = time - last
            usual = self._interval
            if gap < 0.0 or gap > timeout or (usual is not None and gap > GAP_INTERVALS * usual):
                self._restart(time)
                last = None
            elif gap > 0.0:
                self._interval = gap if usual is None else usual + 0.1 * (gap - usual)
        if last is not None:
            self._advance(time)
        else:
            self._lagged = (rate, self._lagged[1])   # L starts from a guess: judged 3 τ later
        self._time, self._rate = time, rate
        record = self._gyro
        record.append((time, self._integral, self._lagged[1]))
        while len(record) > 2 and time - record[1][0] > RECORD_S:
            record.popleft()

    def heading(self, time: float, source: str, heading: float, limit: float, card_lag: float,
                compass_moving: bool = True) -> None:
        """A reading (valid at `time`, rad) of the steering compass, with the mismatch allowed over the
        window (rad, `turn_limit`), the compass's lag to compare through (s, 0: none), and whether its
        value has changed within the window (False: it may be the frozen one, and is not judged)."""
        if source != self._source or card_lag != self._card_lag:
            self._source, self._card_lag = source, card_lag
            self._restart(time)
        turned = self._turned_at(time)
        if turned is None or self._started is None or time < self._started:
            return
        headings = self._headings
        headings.append((time, heading, turned))
        while len(headings) > 1 and time - headings[1][0] >= self.window:
            headings.popleft()
        then, heading_then, turned_then = headings[0]
        span = time - then
        if span < 0.5 * self.window:
            return
        compass_turn = wrap_pi(heading - heading_then)
        raw = compass_turn - (turned - turned_then)
        self._learn_bias(time, raw / span)
        bias, since = self._bias
        mismatch = raw - bias * span
        self.mismatch, self._last_compared = mismatch, time
        judged = compass_moving and time - since >= BIAS_SETTLE_S
        if judged and abs(mismatch) > limit + TURN_SHARE * abs(compass_turn):
            if self._past_limit_since is None:
                self._past_limit_since = time
        else:
            self._past_limit_since = None

    def disagrees(self, now: float) -> bool:
        """The turns have differed past the limit for `persistence`, up to a comparison just made."""
        compared, since = self._last_compared, self._past_limit_since
        return (since is not None and compared is not None and now - compared <= 1.0
                and compared - since >= self.persistence)

    # ------------------------------------------------------------------ bookkeeping

    def _restart(self, time: float) -> None:
        """A new comparison from `time`: after a gap, a change of compass, or of its lag."""
        self._gyro.clear()
        self._headings.clear()
        self._past_limit_since = None
        self.mismatch = None
        self._time = None
        self._interval = None
        self._integral = 0.0
        self._lagged = (self._rate, 0.0)
        # L(r) starts from a guess (the gyro's present rate, not the card's own lagged rate): its error
        # has faded after 3 τ.
        self._started = time + 3.0 * self._card_lag

    def _learn_bias(self, time: float, rate: float) -> None:
        """The slow mean of M/W: a running mean over the first BIAS_TIME_S, then exponential over it."""
        if self._bias is None:
            self._bias = (rate, time)
            self._bias_time = time
            return
        bias, since = self._bias
        dt = time - self._bias_time
        if dt <= 0.0:
            return
        self._bias_time = time
        weight = min(1.0, dt / max(dt, min(BIAS_TIME_S, time - since)))
        self._bias = (bias + weight * (rate - bias), since)

    def _advance(self, time: float) -> None:
        dt = time - self._time
        u = self._rate
        self._integral += u * dt
        tau = self._card_lag
        if tau > 0.0:
            lagged, turned = lag_step(self._lagged[0], u, dt, tau)
            self._lagged = (lagged, self._lagged[1] + turned)

    def _turned_at(self, time: float) -> float | None:
        """∫r (or ∫L(r) for a card) at `time`, between gyro readings as held; None outside the record."""
        record = self._gyro
        if not record or time < record[0][0] or self._time is None:
            return None
        column = 2 if self._card_lag > 0.0 else 1
        latest = record[-1]
        if time >= latest[0]:
            dt = time - latest[0]
            if column == 1:
                return latest[1] + self._rate * dt
            return latest[2] + lag_step(self._lagged[0], self._rate, dt, self._card_lag)[1]
        for index in range(len(record) - 1, 0, -1):
            before, after = record[index - 1], record[index]
            if before[0] <= time <= after[0]:
                span = after[0] - before[0]
                share = 0.0 if span <= 0.0 else (time - before[0]) / span
                return before[column] + share * (after[column] - before[column])
        return None


def turn_limit(heading_noise: float, resolution: float) -> float:
    """The mismatch over the window a healthy gyro and compass stay within (rad), before the turn's share."""
    return max(MIN_LIMIT, NOISE_SIGMAS * heading_noise + 2.0 * resolution)
