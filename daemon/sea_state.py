"""Sea-state gain schedule: in a heavier sea the second class holds its rudder longer, in calm water
(where a hull's sensors allow it) shorter.

The 'lqr' design's rate horizon τ (lqr.rate_horizon_for) is chosen for the configured wave
frequency; how high the sea runs the design cannot know. The estimator learns it: the wave
model's σ_w (`HeadingEstimate.wave_yaw_std`, `wave_yaw_margin` × the measured RMS wave yaw). Up
to `reference` the designed gains fly; above it the gains of a horizon √(σ_w/reference) times
longer do, up to the largest factor designed. Each level is an LQR design of its own, checked
against the stability conditions when the daemon is assembled (assemble.sea_state_schedule), so
switching only ever picks a checked gain set.

Calm water (`calm_below`): while σ_w sits at the estimator's floor (`wave_yaw_deg`: the sea is
calmer than the narrowest wave model it keeps) one shorter level, `factors[0]` < 1, flies. Only
for a hull whose sensors allow it: the assembly adds that level only where the linear model with
the sensors' noise (daemon/noise_model.py) predicts a lower steady J for it than for the design.
The frigate and the Mariner get it; the tanker does not, whose limit in calm water is the compass
noise its large p passes, not the waves (bench, 3 seeds: frigate SS2 J 0.0551 → 0.0492, the
tanker's cells 1.5–10 % worse with it; docs/steering-benchmark.md). It is left when σ_w rises
above `calm_below` × CALM_HYSTERESIS.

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

__all__ = ["SeaStateSchedule", "HYSTERESIS", "CALM_HYSTERESIS"]

HYSTERESIS = 0.05   # in units of the horizon factor, beyond the midpoint between two levels
CALM_HYSTERESIS = 1.15   # the calm level is left when σ_w exceeds calm_below by this factor


@dataclass(frozen=True, slots=True)
class SeaStateSchedule:
    """Gain sets for rate horizons `factors` × the design's. `factors` ascend and hold 1.0 (the
    design itself); with `calm_below` (rad) the first one is below 1 and is the calm level."""

    reference: float              # rad: σ_w up to which the design's gains fly
    factors: tuple[float, ...]    # ascending; at most one below 1.0 (the calm level), then 1.0
    gains: tuple[Gains, ...]      # one checked gain set per factor
    calm_below: float | None = None   # rad: σ_w at or below which the calm level flies

    def __post_init__(self) -> None:
        if not (math.isfinite(self.reference) and self.reference > 0.0):
            raise ValueError(f"SeaStateSchedule.reference must be > 0 rad, got {self.reference!r}")
        calm = 1 if self.calm_below is not None else 0
        if (not self.factors or list(self.factors) != sorted(set(self.factors)) or len(self.factors) <= calm
                or self.factors[calm] != 1.0 or not all(f > 0.0 for f in self.factors)):
            raise ValueError(f"SeaStateSchedule.factors must ascend from 1.0 (from one calm factor in (0, 1) "
                             f"with calm_below), got {self.factors!r}")
        if self.calm_below is not None and not (math.isfinite(self.calm_below) and self.calm_below > 0.0):
            raise ValueError(f"SeaStateSchedule.calm_below must be > 0 rad, got {self.calm_below!r}")
        if len(self.gains) != len(self.factors):
            raise ValueError(f"SeaStateSchedule: {len(self.factors)} factors but {len(self.gains)} gain sets")

    @property
    def design_level(self) -> int:
        """The index of the design's own gains (factor 1.0)."""
        return 0 if self.calm_below is None else 1

    def wanted_factor(self, wave_yaw_std: float) -> float:
        """The horizon factor the sea asks for: √(σ_w/reference), never below 1."""
        return max(1.0, math.sqrt(max(wave_yaw_std, 0.0) / self.reference))

    def level_for(self, wave_yaw_std: float, present: int) -> int:
        """The level to fly for σ_w (rad), moving from `present` only past the hysteresis band."""
        design = self.design_level
        if self.calm_below is not None:
            if present < design:      # in the calm level: stay until the sea has clearly risen
                if wave_yaw_std <= self.calm_below * CALM_HYSTERESIS:
                    return present
                present = design
            elif wave_yaw_std <= self.calm_below:
                return 0
        wanted, factors, level = self.wanted_factor(wave_yaw_std), self.factors, present
        while level + 1 < len(factors) and wanted >= 0.5 * (factors[level] + factors[level + 1]) + HYSTERESIS:
            level += 1
        while level > design and wanted <= 0.5 * (factors[level - 1] + factors[level]) - HYSTERESIS:
            level -= 1
        return level
