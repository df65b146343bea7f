"""A step in the rate gyro's bias, found from a compass's innovations (HeadingEstimator._watch_drift).

The bias's random walk follows a step in minutes; meanwhile ψ̂, integrated from the biased gyro,
runs off the compass, and covariance matching (adaptation.NoiseScale) books the growing one-way
innovation as compass noise, so the estimate follows the gyro: with the compass healthy a 0.3°/s step
took the Mariner 34° off course and the tanker circling. `HeadingDrift` watches one compass's
innovations for the ramp such a step makes; `holding_a_course` says when to watch.
"""

from __future__ import annotations

import math
from collections import deque

from .angles import wrap_pi

__all__ = ["CONFIRM_SHARE", "GROWTH_SHARE", "HeadingDrift", "holding_a_course"]

GROWTH_SHARE = 0.6   # of the limit, the fast mean's growth a drift needs
CONFIRM_SHARE = 0.5  # of a card's first verdict's correction, the one given again needs (HeadingDrift.arm)


class HeadingDrift:
    """A heading source's innovations watched while the ship holds a course (`holding_a_course`), for
    a drift of the gyro-integrated heading — a step in the gyro's bias, after which ψ̂ runs off the
    compass at about Δb while the gyro is trusted, so the innovation *ramps*.

    Three averages in time: the mean ȳ over `time_constant` (exponential, bias-corrected for its
    start as in adaptation._Moments), a fast mean over the last FAST_S (a box: an exponential one
    creeps towards a jump's value for seconds, which reads as growth), and over SPREAD_S the RMS of
    the innovation and of ȳ. ȳ's RMS sets the limit max(sigmas·RMS(ȳ), floor): white noise, however
    wide, averages out of ȳ, a wander or a wave residual does not. The innovation's RMS sets how ȳ is
    fed (clipped at twice max(sigmas·RMS, floor): a jump counts as no more) and when the RMSs are:
    not while ȳ is past half that or the fast mean past it (a drift must not raise its own bar), ȳ's
    not while past its own limit either; each fed clipped at twice itself. The verdict: ȳ past the
    limit, of one sign, for half `time_constant` (after a first `time_constant` of steady readings
    and 15 s of the RMS), and the fast mean grown meanwhile, from the innovations' mean over the
    last FAST_S/2 when ȳ went past (a step's edge is then behind it), by more than GROWTH_SHARE of
    the limit in ȳ's direction. Not drifts: noise (zero mean); a wave (ȳ swings about zero); a noisy
    or lagging card (its spread raises the limit); a compass's step or jump, a coarse compass's
    resolution steps (the innovation stays or decays, it does not grow). A gap longer than
    `time_constant` starts over."""

    FAST_S = 2.0
    SLOPE_S = 3.0
    SPREAD_S = 60.0
    SPREAD_WARM_S = 10.0   # s of RMS before any verdict (with the mean's own time_constant): 15 s

    __slots__ = ("_time_constant", "_sigmas", "_floor", "_time", "_since", "_mean_sum", "_weight", "_fast",
                 "_square_sum", "_square_weight", "_spread_since", "_past", "_noise_scale_before", "_headings",
                 "_recent", "_recent_sum", "_mean_square_sum", "_refused", "_first_verdict")

    def __init__(self, time_constant: float, sigmas: float, floor: float) -> None:
        self._time_constant = time_constant
        self._sigmas = sigmas
        self._floor = floor
        self._headings: deque[tuple[float, float]] = deque()  # (time, reading) over the last SLOPE_S
        self.forget()

    def heading(self, time: float, value: float) -> None:
        """The source's reading (rad), for its own rate of turn."""
        self._headings.append((time, value))
        while self._headings and time - self._headings[0][0] > self.SLOPE_S:
            self._headings.popleft()

    def compass_rate(self, least_squares: bool = False) -> float | None:
        """The source's turn over the last SLOPE_S (rad/s), from its end readings, or with
        `least_squares` the slope of them all (a magnetic compass's 0.5° of noise puts ±0.24°/s on the
        end readings' turn, ±0.16°/s on the slope at 5 Hz); None before half of SLOPE_S is read."""
        if self.compass_window() is None:
            return None
        headings = self._headings
        (t0, first), (t1, last) = headings[0], headings[-1]
        if not least_squares:
            return wrap_pi(last - first) / (t1 - t0)
        return sum(c * wrap_pi(value - first) for c, (_, value) in zip(self._slope_coefficients(), headings))

    def _slope_coefficients(self) -> list[float]:
        times = [time for time, _ in self._headings]
        mean = sum(times) / len(times)
        spread = sum((time - mean) ** 2 for time in times)
        return [(time - mean) / spread for time in times]

    def turn_weights(self) -> list[tuple[float, float]] | None:
        """How `compass_rate(least_squares=True)` weighs the ship's rate in time, for the gyro's turn to
        be taken alike (the wave yaw in both the same): the slope is ∫ r(t)·W(t) dt, W(t) = W_j for
        t_(j−1) < t ≤ t_j, as [(t_j, W_j)] for j ≥ 1 (W_j = Σ_(k ≥ j) c_k, c_k the slope's coefficient
        of reading k). None before half of SLOPE_S is read."""
        if self.compass_window() is None:
            return None
        coefficients = self._slope_coefficients()
        weights, remaining = [], 0.0
        for (time, _), c in zip(reversed(self._headings), reversed(coefficients)):
            remaining += c
            weights.append((time, remaining))
        weights.reverse()
        return weights[1:]

    def compass_window(self) -> tuple[float, float] | None:
        """The times of the readings `compass_rate` is taken between (the gyro's turn is taken over the
        same, for the wave yaw to be in both alike); None before half of SLOPE_S is read."""
        if len(self._headings) < 2:
            return None
        t0, t1 = self._headings[0][0], self._headings[-1][0]
        return None if t1 - t0 < 0.5 * self.SLOPE_S else (t0, t1)

    def forget(self, spread: bool = True) -> None:
        """Drop the means (and with `spread` the RMS too: a turn keeps it, a new state does not)."""
        self._time: float | None = None
        self._since = 0.0
        self._mean_sum = self._weight = self._fast = self._recent_sum = 0.0
        self._recent: deque[tuple[float, float]] = deque()  # (time, innovation) over the last FAST_S
        if spread:
            self._square_sum = self._square_weight = self._spread_since = self._mean_square_sum = 0.0
        # While ȳ is past the limit: (since when, the fast mean then, ȳ's sign).
        self._past: tuple[float, float, float] | None = None
        self._refused = False
        self._first_verdict: tuple[float, float] | None = None   # (time, correction), see `arm`
        self._noise_scale_before = 1.0

    @property
    def limit(self) -> float:
        """What ȳ must pass: max(sigmas × ȳ's own RMS, floor). The mean's spread, not the innovation's:
        a known latency's retrodicted innovation is wide but white (frigate SS4, 1 s: RMS 0.70°, ȳ's
        0.095°), and 3 × the innovation's RMS (2°) let a 0.3°/s step run the ship 10° off unfound."""
        if self._square_weight <= 0.0:
            return self._floor
        return max(self._sigmas * math.sqrt(self._mean_square_sum / self._square_weight), self._floor)

    @property
    def _spread_limit(self) -> float:
        """max(sigmas × the innovation's RMS, floor): ȳ is fed the innovation clipped at twice this,
        and the RMSs are fed while ȳ is within half of it."""
        if self._square_weight <= 0.0:
            return self._floor
        return max(self._sigmas * math.sqrt(self._square_sum / self._square_weight), self._floor)

    def observe(self, time: float, innovation: float, noise_scale: float = 1.0) -> None:
        """One innovation y (rad) and the source's present noise scale (the latest while the
        innovation looked normal is given back by `noise_scale_before` after a verdict)."""
        if self._time is not None and time - self._time > self._time_constant:
            self.forget()  # a gap: what was averaged is not this run's
        first = self._time is None
        if first:
            self._time = self._since = time
            if self._square_weight <= 0.0:
                self._spread_since = time
        dt = max(0.0, time - self._time)
        self._time = max(self._time, time)
        limit, spread_limit = self.limit, self._spread_limit
        y = min(max(innovation, -2.0 * spread_limit), 2.0 * spread_limit)
        a = min(1.0, max(dt, 0.01) / self._time_constant)  # the first reading: the weight of 10 ms
        self._mean_sum += a * (y - self._mean_sum)
        self._weight += a * (1.0 - self._weight)
        # The fast mean is a box over FAST_S: an exponential one still creeps towards a jump's value
        # seconds later, which read as growth.
        recent = self._recent
        recent.append((self._time, innovation))
        self._recent_sum += innovation
        while self._time - recent[0][0] > self.FAST_S:
            self._recent_sum -= recent.popleft()[1]
        self._fast = self._recent_sum / len(recent)
        mean = self._mean_sum / self._weight
        if abs(mean) <= 0.5 * spread_limit and abs(self._fast) <= spread_limit:
            self._noise_scale_before = noise_scale  # before a ramp has raised it
            # Each clipped at twice the RMS it has: a noisier compass still raises it (to ~0.93 of its
            # true RMS), a ramp's first seconds hardly do.
            least = self._floor / self._sigmas
            b = min(1.0, max(dt, 0.01) / self.SPREAD_S)
            if self._square_weight > 0.0:
                rms = math.sqrt(self._square_sum / self._square_weight)
                mean_rms = math.sqrt(self._mean_square_sum / self._square_weight)
            else:
                rms = mean_rms = least
            spread = min(abs(innovation), 2.0 * max(rms, least))
            self._square_sum += b * (spread * spread - self._square_sum)
            # ȳ's own, not while past its limit (a drift must not raise its own bar); not within
            # half of it, as the innovation's is: that bar, set by ȳ's spread, shrinks to the floor.
            mean_spread = min(abs(mean), 2.0 * max(mean_rms, least)) if abs(mean) <= limit else mean_rms
            self._mean_square_sum += b * (mean_spread * mean_spread - self._mean_square_sum)
            self._square_weight += b * (1.0 - self._square_weight)
        warm = min(self._time - self._since, self._time - self._spread_since - self.SPREAD_WARM_S)
        if warm < self._time_constant or abs(mean) <= limit:
            self._past, self._refused, self._first_verdict = None, False, None
        elif self._past is None or self._past[2] * mean < 0.0:
            self._past, self._refused = (self._time, self._latest(), math.copysign(1.0, mean)), False
            self._first_verdict = None

    def _latest(self) -> float:
        """The innovations' mean over the last half of FAST_S: what growth is measured from. (From the
        fast mean, a coarse compass's 2° step, ȳ past the 0.5° floor 1.7 s after it, still grew.)"""
        since = self._time - 0.5 * self.FAST_S
        latest = [y for t, y in self._recent if t >= since]
        return sum(latest) / len(latest)

    def mean(self, now: float) -> float | None:
        """ȳ (rad), if the readings are recent (within `time_constant` of `now`); else None."""
        if self._time is None or now - self._time > self._time_constant:
            return None
        return self._mean_sum / self._weight

    def drifting(self) -> bool:
        if self._past is None or self._refused or self._time - self._past[0] < 0.5 * self._time_constant:
            return False
        return self._past[2] * (self._fast - self._past[1]) > GROWTH_SHARE * self.limit

    def refuse(self) -> None:
        """This excursion is not a drift (the gyro's turn does not explain it): no verdict until ȳ is
        back within the limit, or past it the other way. Asked again on every reading, the gyro's
        3 s turn (a fresh draw of the compass's noise each time) and a ramp rate that falls as the
        excursion lasts would let a persisting one through in the end."""
        self._refused = True

    @property
    def first_verdict(self) -> tuple[float, float] | None:
        """(time, correction rad/s) of the verdict a card's compass waits to see again (`arm`); None."""
        return self._first_verdict

    def arm(self, time: float, correction: float) -> None:
        """A verdict for a card's compass, to be given again a while later (HeadingEstimator's
        CARD_CONFIRM_LAGS of the card's τ): a step in the gyro's bias leaves an excess turn that
        lasts, a compass's step read through the card (a deviation change) one that decays with the
        card's lag — within its first τ or two the two look the same (review: 2–4° steps re-learned
        in 16 of 24 runs, 2 s card, the ship up to 14° off). Forgotten with the excursion."""
        self._first_verdict = (time, correction)

    @property
    def since(self) -> float | None:
        """When ȳ went past the limit (None: it is not past it)."""
        return None if self._past is None else self._past[0]

    def ramp_rate(self) -> float:
        """How fast the innovation grew while past the limit (rad/s; 0 when not past it)."""
        if self._past is None or self._time <= self._past[0]:
            return 0.0
        return abs(self._fast - self._past[1]) / (self._time - self._past[0])

    @property
    def noise_scale_before(self) -> float:
        """The source's noise scale when the innovation last looked normal (before a ramp raised it)."""
        return self._noise_scale_before


def holding_a_course(estimated_rate: float, compass_rate: float, steady_rate: float) -> bool:
    """The ship holds a course by the estimate or by the compass (its turn less the wave yaw the gyro
    saw meanwhile: HeadingEstimator._watch_drift; the slower one turns under steady_rate), or the two
    disagree on the turn by more than half of it: a real turn shows in both, alike (a card's lag
    delays it a little); a step in the gyro's bias shows in one — the compass
    turns while the law holds the biased estimate steady, or the estimate turns while the compass
    does not — or in both at rates Δb apart."""
    slower, faster = sorted((abs(estimated_rate), abs(compass_rate)))
    return slower < steady_rate or abs(estimated_rate - compass_rate) > max(0.5 * faster, steady_rate)
