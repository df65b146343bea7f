"""Sea-state gain schedule: in a heavier sea the second class holds its rudder longer.

The 'lqr' design's rate horizon τ (lqr.rate_horizon_for) is chosen for the configured wave
frequency; how high the sea runs the design cannot know. The estimator learns it: the wave
model's σ_w (`HeadingEstimate.wave_yaw_std`, `wave_yaw_margin` × the measured RMS wave yaw). Up
to `reference` the designed gains fly; above it the gains of a horizon √(σ_w/reference) times
longer do, up to the largest factor designed. Each level is an LQR design of its own, checked
against the stability conditions when the daemon is assembled (assemble.sea_state_schedule), so
switching only ever picks a checked gain set. Only lengthening: a scan that also shortened the
horizon in calm water (3 seeds) helped the frigate and the Mariner and cost the tanker, whose
limit is the compass noise its large p passes, not the waves (docs/steering-benchmark.md).

A level is left only when the wanted factor is past the midpoint to the next one by `HYSTERESIS`,
so σ_w wandering about a boundary does not toggle the gains (σ_w itself changes only at the
wave model's retunes, every 15 s).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # the controller imports this module
    from minorsky.daemon.controller import Gains

__all__ = ["SeaStateSchedule", "HYSTERESIS"]

HYSTERESIS = 0.05   # in units of the horizon factor, beyond the midpoint between two levels


@dataclass(frozen=True, slots=True)
class SeaStateSchedule:
    """Gain sets for rate horizons `factors` × the design's; `factors[0]` = 1 is the design itself."""

    reference: float              # rad: σ_w up to which the design's gains fly
    factors: tuple[float, ...]    # ascending, starting at 1.0
    gains: tuple[Gains, ...]      # one checked gain set per factor

    def __post_init__(self) -> None:
        if not (math.isfinite(self.reference) and self.reference > 0.0):
            raise ValueError(f"SeaStateSchedule.reference must be > 0 rad, got {self.reference!r}")
        if not self.factors or self.factors[0] != 1.0 or list(self.factors) != sorted(set(self.factors)):
            raise ValueError(f"SeaStateSchedule.factors must ascend from 1.0, got {self.factors!r}")
        if len(self.gains) != len(self.factors):
            raise ValueError(f"SeaStateSchedule: {len(self.factors)} factors but {len(self.gains)} gain sets")

    def wanted_factor(self, wave_yaw_std: float) -> float:
        """The horizon factor the sea asks for: √(σ_w/reference), never below 1."""
        return max(1.0, math.sqrt(max(wave_yaw_std, 0.0) / self.reference))

    def level_for(self, wave_yaw_std: float, present: int) -> int:
        """The level to fly for σ_w (rad), moving from `present` only past the hysteresis band."""
        wanted, factors, level = self.wanted_factor(wave_yaw_std), self.factors, present
        while level + 1 < len(factors) and wanted >= 0.5 * (factors[level] + factors[level + 1]) + HYSTERESIS:
            level += 1
        while level > 0 and wanted <= 0.5 * (factors[level - 1] + factors[level]) - HYSTERESIS:
            level -= 1
        return level
