"""Per-source health and heading-source selection: pure logic on an injected time.

A source is unhealthy for one of five reasons, checked in this order:

- "timeout": no reading (valid or not) for `timeout` s;
- "invalid status": the latest reading carried the source's own invalid flag (NMEA status V,
  THS mode V, ...);
- "frozen value": the value has been bit-identical for `frozen_time` s while other evidence says
  it should have changed. The caller passes that evidence to `status()` as
  `expected_change_rate`, in the source's unit per second: |r̂| (rad/s) for a heading, |ṙ̂|
  (rad/s²) for a rate gyro. A run is called frozen only when the expected change rate is at
  least `frozen_min_rate` *and* `expected_change_rate · frozen_time > resolution`: a steady
  ship's heading legitimately repeats to the last digit, and the noise on r̂ must not be taken
  for a turn. That evidence comes from the estimate, which a stuck source pulls towards itself;
  so the caller may also pass `moved` (the other instrument — the rate gyro's integral for a
  heading, the compass for the rate gyro — shows the quantity changed beyond this source's
  noise during its present unchanged run), which calls the run frozen once it is `frozen_time`
  long. Once a run is called frozen it stays frozen until the value changes (the ship
  steadying up does not make a stuck compass good again);
- "disagrees with the compass": (a rate gyro) its turn and the steering compass's have differed
  past their noise for longer than one compass step could make them (the caller's verdict,
  `disagreeing`; daemon/gyro_check.py);
- "gated out repeatedly": the estimator rejected `max_consecutive_rejects` of its readings in a
  row. The default (20) is above the estimator's `reacquire_after` (10): a lone source that
  jumps is re-acquired by the estimator and stays healthy here, one that a second source keeps
  out is flagged.

A fault is reported at once; recovery has hysteresis: the source is healthy again only after
`recovery_time` s with no evidence of any fault, so it does not flap. A source that has never
been seen is unhealthy ("timeout"), and becoming healthy at start-up also takes `recovery_time`.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

from .readings import Measures
from .results import UpdateResult

log = logging.getLogger(__name__)

TIMEOUT = "timeout"
INVALID_STATUS = "invalid status"
FROZEN_VALUE = "frozen value"
GATED_OUT = "gated out repeatedly"
DISAGREES = "disagrees with the compass"
REASONS = (TIMEOUT, INVALID_STATUS, FROZEN_VALUE, DISAGREES, GATED_OUT)

# Per-quantity defaults: (resolution, frozen_min_rate). Heading: 0.1° (NMEA HDT/THS), and a
# turn of 0.2°/s (12°/min) is well above r̂'s noise. Rate: 0.1°/min (NMEA ROT), and 0.05°/s².
_DEFAULTS: dict[Measures, tuple[float, float]] = {
    Measures.HEADING: (math.radians(0.1), math.radians(0.2)),
    Measures.RATE: (math.radians(0.1) / 60.0, math.radians(0.05)),
}


@dataclass(frozen=True, slots=True)
class SourceStatus:
    """healthy, or the reason why not (one of REASONS); since: when this state began (s)."""

    healthy: bool
    reason: str | None = None
    since: float | None = None


class SourceHealth:
    """Health of one heading or rate source from its readings and the estimator's verdicts."""

    def __init__(
        self,
        name: str,
        measures: Measures,
        timeout: float = 1.0,
        frozen_time: float = 10.0,
        frozen_min_rate: float | None = None,
        max_consecutive_rejects: int = 20,
        *,
        resolution: float | None = None,
        recovery_time: float = 5.0,
    ) -> None:
        if measures not in _DEFAULTS:
            raise ValueError(f"{name}: health is for heading or rate sources, not {measures.value}")
        for label, value in (("timeout", timeout), ("frozen_time", frozen_time)):
            if not value > 0.0:
                raise ValueError(f"{name}: {label} must be > 0 s, got {value!r}")
        if max_consecutive_rejects < 1:
            raise ValueError(f"{name}: max_consecutive_rejects must be >= 1, got {max_consecutive_rejects!r}")
        if not recovery_time >= 0.0:
            raise ValueError(f"{name}: recovery_time must be >= 0 s, got {recovery_time!r}")
        default_resolution, default_min_rate = _DEFAULTS[measures]
        self.name = name
        self.measures = measures
        self.timeout = timeout
        self.frozen_time = frozen_time
        self.frozen_min_rate = default_min_rate if frozen_min_rate is None else frozen_min_rate
        self.max_consecutive_rejects = max_consecutive_rejects
        self.resolution = default_resolution if resolution is None else resolution
        self.recovery_time = recovery_time
        self._last_seen: float | None = None
        self._invalid_since: float | None = None   # start of the present run of invalid readings
        self._value: float | None = None           # latest valid value and since when it is unchanged
        self._value_since: float | None = None
        self._frozen = False                       # the present run of identical values was called frozen
        self._evidence_since: float | None = None  # since when the expected change has said "should move", this run
        self._rejects = 0
        self._last_innovation: float | None = None  # of the latest compared reading
        self._gated_since: float | None = None     # when the reject run reached the limit
        self._disagrees_since: float | None = None  # since when the caller says it disagrees (a rate gyro)
        self._last_bad: float | None = None        # latest evidence of a fault (or of not yet proven)
        self._bad_reason = TIMEOUT
        self._last_status: float | None = None
        self._first_status: float | None = None
        self._healthy = False
        self._reason: str | None = TIMEOUT
        self._since: float | None = None

    # ------------------------------------------------------------------ evidence

    def observe(self, time: float, value: float, valid: bool = True) -> None:
        """A reading arrived at `time` (valid=False: the source flagged it invalid)."""
        if self._last_seen is None or time - self._last_seen > self.timeout:
            self._bad(time, TIMEOUT)  # first reading, or the end of an outage: prove it again from here
        self._last_seen = time
        if not valid or not math.isfinite(value):
            if self._invalid_since is None:
                self._invalid_since = time
            self._bad(time, INVALID_STATUS)
            return
        self._invalid_since = None
        if self._value is not None and value == self._value:
            return
        if self._frozen:
            log.info("%s: value moving again after being frozen at %.6g", self.name, self._value)
            self._frozen = False
            self._bad(time, FROZEN_VALUE)
        self._value = value
        self._value_since = time
        self._evidence_since = None

    def gated(self, time: float) -> None:
        """The estimator rejected one of this source's readings."""
        self._rejects += 1
        if self._rejects >= self.max_consecutive_rejects:
            if self._gated_since is None:
                self._gated_since = time
            self._bad(time, GATED_OUT)

    def accepted(self, time: float) -> None:
        """The estimator used one of this source's readings."""
        if self._gated_since is not None:
            self._bad(time, GATED_OUT)
        self._rejects = 0
        self._gated_since = None

    def disagreeing(self, time: float, disagrees: bool) -> None:
        """The caller's cross-check of this source against another instrument, at `time`."""
        if disagrees:
            if self._disagrees_since is None:
                log.warning("%s: disagrees with the steering compass", self.name)
                self._disagrees_since = time
            self._bad(time, DISAGREES)
        else:
            self._disagrees_since = None

    def update_result(self, time: float, result: UpdateResult) -> None:
        """Feed the estimator's verdict; a reading that was not compared (innovation None) says nothing."""
        if result.innovation is not None:
            self._last_innovation = result.innovation
        if result.accepted:
            self.accepted(time)
        elif result.innovation is not None:
            self.gated(time)

    def _bad(self, time: float, reason: str) -> None:
        if self._last_bad is None or time >= self._last_bad:
            self._last_bad = time
            self._bad_reason = reason

    # ------------------------------------------------------------------ verdict

    @property
    def rejecting(self) -> bool:
        """The estimator rejected this source's latest compared reading."""
        return self._rejects > 0

    @property
    def last_innovation(self) -> float | None:
        """The innovation of the latest compared reading (the source's unit), None before one."""
        return self._last_innovation

    @property
    def last_seen(self) -> float | None:
        """When the source last reported (a reading, valid or not), s; None before the first."""
        return self._last_seen

    @property
    def gated_out(self) -> bool:
        """Failed for "gated out repeatedly", until a reading of it is accepted (or `accepted` is called)."""
        return self._gated_since is not None

    @property
    def unchanged_since(self) -> float | None:
        """When the latest valid value began its present unchanged run (None: no valid value yet)."""
        return self._value_since

    def fault(self, time: float, expected_change_rate: float | None = None,
              moved: bool = False) -> tuple[str, float] | None:
        """The present fault and when it began, without hysteresis; None if there is none."""
        if self._last_seen is None:
            return TIMEOUT, self._first_status if self._first_status is not None else time
        if time - self._last_seen > self.timeout:
            return TIMEOUT, self._last_seen + self.timeout
        if self._invalid_since is not None:
            return INVALID_STATUS, self._invalid_since
        if self._is_frozen(time, expected_change_rate, moved):
            return FROZEN_VALUE, time
        if self._disagrees_since is not None:
            return DISAGREES, self._disagrees_since
        if self._gated_since is not None:
            return GATED_OUT, self._gated_since
        return None

    def _is_frozen(self, time: float, expected_change_rate: float | None, moved: bool = False) -> bool:
        if self._frozen:
            return True
        if self._value_since is None:
            return False
        if moved and time - self._value_since >= self.frozen_time:
            log.warning("%s: value %.6g unchanged for %.1f s while the other instrument shows it changed",
                        self.name, self._value, time - self._value_since)
            self._frozen = True
            return True
        if expected_change_rate is None:
            return False
        rate = abs(expected_change_rate)
        # The evidence must have held for a whole frozen_time within the run: a turn that has just
        # begun has not yet moved a coarse compass by one step.
        if rate >= self.frozen_min_rate and rate * self.frozen_time > self.resolution:
            if self._evidence_since is None:
                self._evidence_since = time
        else:
            self._evidence_since = None
        if (self._evidence_since is not None and time - self._evidence_since >= self.frozen_time
                and time - self._value_since >= self.frozen_time):
            log.warning("%s: value %.6g unchanged for %.1f s at an expected change of %.3g/s",
                        self.name, self._value, time - self._value_since, rate)
            self._frozen = True
        return self._frozen

    def status(self, time: float, expected_change_rate: float | None = None, moved: bool = False) -> SourceStatus:
        """Healthy or not at `time` (monotonic; call it every tick), with recovery hysteresis."""
        if self._first_status is None:
            self._first_status = time
            self._since = time
        previous, self._last_status = self._last_status, time
        found = self.fault(time, expected_change_rate, moved)
        if (found is None and self._healthy and self._last_bad is not None and previous is not None
                and self._last_bad > previous):
            found = self._bad_reason, self._last_bad  # a fault that came and went between two calls
        if found is not None:
            reason, onset = found
            self._bad(time, reason)
            if self._healthy:
                log.warning("%s: unhealthy (%s)", self.name, reason)
                self._healthy = False
                self._since = min(onset, time)
            self._reason = reason
            return SourceStatus(False, reason, self._since)
        if not self._healthy:
            if self._last_bad is not None and time - self._last_bad < self.recovery_time:
                return SourceStatus(False, self._reason, self._since)
            log.info("%s: healthy (good for %.1f s)", self.name, self.recovery_time)
            self._healthy = True
            self._reason = None
            self._since = time
        return SourceStatus(True, None, self._since)


@dataclass(frozen=True, slots=True)
class SourceSwitch:
    """The selector changed heading source at `time` (old/new None: there was/is none)."""

    time: float
    old: str | None
    new: str | None
    reason: str


class SourceSelector:
    """The highest-priority healthy heading source.

    With `return_to_preferred` (the default) a higher-priority source is taken back once it is
    healthy again; its recovery hysteresis keeps that from flapping. `switch` is the switch made
    by the latest `select()` call, None if it kept the source.
    """

    def __init__(self, priorities: list[str], return_to_preferred: bool = True) -> None:
        if not priorities:
            raise ValueError("SourceSelector needs at least one heading source")
        if len(set(priorities)) != len(priorities):
            raise ValueError(f"heading source priorities repeat a name: {priorities!r}")
        self.priorities = list(priorities)
        self.return_to_preferred = return_to_preferred
        self.selected: str | None = None
        self.switch: SourceSwitch | None = None

    def select(self, time: float, statuses: dict[str, SourceStatus]) -> str | None:
        """Choose a source from the statuses (a missing status counts as unhealthy)."""
        healthy = [name for name in self.priorities if name in statuses and statuses[name].healthy]
        old = self.selected
        new = healthy[0] if healthy else None
        if old is not None and old in healthy and not self.return_to_preferred:
            new = old
        self.switch = None
        if new == old:
            return new
        if old is not None and old not in healthy:
            status = statuses.get(old)
            why = status.reason if status is not None and status.reason else "no status"
            reason = f"{old} failed ({why})"
        elif old is not None:
            reason = f"{new} is healthy again and preferred to {old}"
        else:
            reason = f"{new} is the first healthy heading source"
        if new is None:
            reason += "; no healthy heading source left"
        elif old is not None and old not in healthy:
            reason += f"; switched to {new}"
        self.switch = SourceSwitch(time, old, new, reason)
        # Taking the first healthy source is normal start-up; losing or changing one is news.
        level = logging.INFO if old is None and new is not None else logging.WARNING
        log.log(level, "heading source %s → %s: %s", old, new, reason)
        self.selected = new
        return new
