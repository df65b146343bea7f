"""A magnetic compass card's lag taken out with the rate gyro (seed §9: a lag in the heading costs damping).

A card, or a fluxgate's damping filter, shows ψ_c with τ·ψ̇_c = ψ − ψ_c, so ψ = ψ_c + τ·ψ̇_c exactly.
ψ̇_c is ψ̇ through the same lag, and the rate gyro measures ψ̇ (the wave yaw's rate with it), so

    ψ ≈ ψ_c + τ·L(r_gyro),    L: the card's first-order lag, run on the gyro's readings,

which needs no derivative of the card's noisy reading. What is left: τ·L(bias + noise) of the gyro
(0.2° for a 0.1°/s bias on a 2 s card), and the start: L starts from rest, so the first τ or so after
the gyro's first reading carries τ × the lagged rate the card had then (a few degrees in a seaway,
where L(r) of the wave yaw is 1–2°/s). On the 12 m boat steering by a 2 s card alone in sea state 4
(bench scenario, 3 seeds) it brings J from 1.17 to 0.49 deg² and the rudder travel from 42 to 10.7 °/min,
with the error filters it lets fly (0.43 and 32 °/min without them; a card without lag: 0.42 and 33).

The card itself checks the gyro: its own turn over the last CHECK_WINDOW_S is ∫L(r_gyro) over it
(ψ̇_c = L(ψ̇) exactly), so a gyro that disagrees with it by more than CHECK_LIMIT (a stuck or biased
gyro) is not used until the two have agreed again for CHECK_RECOVERY_S: a gyro stuck at −10°/s is out
of the correction within ~2 s, not after the 10 s the daemon's health needs to find it frozen. What
the check cannot mend is the estimator, which follows a stuck gyro against a lone compass for those
10 s: the boat ran 35° off course uncompensated and further with the correction's first seconds in
(fake-clock daemon), which is why the config's default is off (docs/steering-benchmark.md).

While the gyro is silent past its timeout, disagrees with the card, or is not trusted (the daemon's
health found it stuck, flagged or wrong), L runs on a zero rate: the correction decays with τ, as smoothly as the card
itself, to the card's own reading — no jump in the heading when the gyro goes. `active` says whether
the correction is in; the law holds its error filters while a card steers uncompensated.
"""

from __future__ import annotations

import math
from collections import deque

from minorsky.daemon.first_order_lag import lag_step
from minorsky.estimation.angles import wrap_2pi, wrap_pi

__all__ = ["CardLagCompensation", "CHECK_WINDOW_S", "CHECK_LIMIT", "CHECK_RECOVERY_S"]

CHECK_WINDOW_S = 2.0                 # s, the card's turn compared with the gyro's through the card's lag
CHECK_LIMIT = math.radians(5.0)      # rad over the window: 7σ of a 0.5° card's noise (2.5° tripped in a seaway)
CHECK_RECOVERY_S = 10.0              # s of agreement before a gyro that disagreed is used again


class CardLagCompensation:
    """ψ_c + τ·L(r_gyro) for a card of time constant τ, fed the gyro's and the card's readings in time order."""

    __slots__ = ("time_constant", "rate_timeout", "_lagged_rate", "_input", "_time", "_last_rate_time", "_trusted",
                 "_check_rate", "_check_input", "_check_integral", "_history", "_suspended", "_agreeing_since")

    def __init__(self, time_constant: float, rate_timeout: float) -> None:
        if not (math.isfinite(time_constant) and time_constant > 0.0):
            raise ValueError(f"time_constant must be a finite number > 0 s, got {time_constant!r}")
        if not (math.isfinite(rate_timeout) and rate_timeout > 0.0):
            raise ValueError(f"rate_timeout must be a finite number > 0 s, got {rate_timeout!r}")
        self.time_constant = time_constant
        self.rate_timeout = rate_timeout
        self._lagged_rate = 0.0        # L(r), rad/s
        self._input = 0.0              # the rate L runs on now (held between gyro readings), rad/s
        self._time: float | None = None           # the time L stands at
        self._last_rate_time: float | None = None  # the latest trusted gyro reading's
        self._trusted = True
        # The check's own L(r_gyro), always on the gyro, and its integral; (time, card, integral) per card reading.
        self._check_rate = 0.0
        self._check_input = 0.0
        self._check_integral = 0.0
        self._history: deque[tuple[float, float, float]] = deque()
        self._suspended = False                        # the gyro disagreed with the card: not used
        self._agreeing_since: float | None = None      # while suspended, since when they agree again

    @property
    def correction(self) -> float:
        """τ·L(r) as it stands (rad): what is added to the card's reading."""
        return self.time_constant * self._lagged_rate

    def active(self, now: float) -> bool:
        """The correction runs on the gyro: a trusted reading within its timeout, agreeing with the card."""
        return (self._trusted and not self._suspended and self._last_rate_time is not None
                and now - self._last_rate_time <= self.rate_timeout)

    def trust_rate(self, trusted: bool) -> None:
        """Whether the gyro may be used (the daemon's health of it); untrusted, L runs on zero."""
        if self._trusted and not trusted and self._time is not None:
            self._input = self._check_input = 0.0
        self._trusted = trusted

    def rate(self, value: float, time: float) -> None:
        """A rate-gyro reading (rad/s) valid at `time`."""
        if not (self._trusted and math.isfinite(value)):
            return
        self._advance(time)
        self._check_input = value
        self._input = 0.0 if self._suspended else value
        self._last_rate_time = time if self._last_rate_time is None else max(self._last_rate_time, time)

    def heading(self, card: float, time: float) -> float:
        """The card's reading (rad, true) at `time` with its lag taken out (rad, [0, 2π))."""
        if self._time is None:
            return card     # no gyro heard yet: the card as it reads
        self._advance(time)
        self._check(card, time)
        return wrap_2pi(card + self.time_constant * self._lagged_rate)

    def _check(self, card: float, time: float) -> None:
        """The card's turn over the window against ∫L(r_gyro) over it."""
        history = self._history
        history.append((time, card, self._check_integral))
        while len(history) > 1 and time - history[1][0] >= CHECK_WINDOW_S:
            history.popleft()
        then, card_then, integral_then = history[0]
        if time - then < CHECK_WINDOW_S:
            return
        mismatch = wrap_pi(card - card_then) - (self._check_integral - integral_then)
        if abs(mismatch) > CHECK_LIMIT:
            self._suspended, self._agreeing_since, self._input = True, None, 0.0
        elif self._suspended:
            if self._agreeing_since is None:
                self._agreeing_since = time
            elif time - self._agreeing_since >= CHECK_RECOVERY_S:
                self._suspended, self._agreeing_since = False, None
    def _advance(self, time: float) -> None:
        if self._time is None:
            self._time = time
            return
        last = self._last_rate_time
        if (self._input != 0.0 or self._check_input != 0.0) and last is not None and time - last > self.rate_timeout:
            # The gyro went silent: its last rate held until its timeout, nothing after it.
            self._step(last + self.rate_timeout)
            self._input = self._check_input = 0.0
        self._step(time)

    def _step(self, time: float) -> None:
        # Exact for the held input; a reading older than L's time (out of order) does not turn it back.
        dt = time - self._time
        if dt > 0.0:
            tau = self.time_constant
            self._lagged_rate, _ = lag_step(self._lagged_rate, self._input, dt, tau)
            self._check_rate, turned = lag_step(self._check_rate, self._check_input, dt, tau)
            self._check_integral += turned
            self._time = time
