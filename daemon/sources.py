"""Plant readings (DESIGN.md's keys) to typed readings for the estimator.

A magnetic compass shows compass heading: magnetic = compass + deviation(magnetic) and
true = magnetic + variation (east positive). The deviation card is the five-coefficient curve
A + B·sinψm + C·cosψm + D·sin2ψm + E·cos2ψm. The radio bearing is not a heading by itself (it
needs the radio route), so heading hold does not use it.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

from minorsky.daemon.card_lag import CardLagCompensation
from minorsky.estimation.angles import wrap_2pi
from minorsky.estimation.readings import Measures, Reading

log = logging.getLogger(__name__)


@dataclass(frozen=True, slots=True)
class CompassCorrection:
    deviation: tuple[float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0)  # rad
    variation: float = 0.0  # rad, east positive

    def deviation_at(self, magnetic: float) -> float:
        a, b, c, d, e = self.deviation
        return a + b * math.sin(magnetic) + c * math.cos(magnetic) + d * math.sin(2 * magnetic) + e * math.cos(2 * magnetic)

    def true_heading(self, compass: float) -> float:
        # The card is a function of magnetic heading, so solve magnetic = compass + dev(magnetic)
        # by fixed-point iteration (a contraction for any real card, |dev'| ≪ 1).
        magnetic = compass
        for _ in range(4):
            magnetic = compass + self.deviation_at(magnetic)
        return wrap_2pi(magnetic + self.variation)


_MEASURES = {
    "gyrocompass": Measures.HEADING,
    "magnetic": Measures.HEADING,
    "rate_gyro": Measures.RATE,
    "rudder_angle": Measures.RUDDER_ANGLE,
}

# Values no instrument on a ship can give: a reading beyond them is a fault (a garbled field, a
# wrong unit), refused rather than fed to the estimator, where one absurd rudder or rate value
# swings the estimate and the rudder with it. A heading must lie in [0°, 360°]; no rudder stands at
# 60°; a rate gyro's 250°/s is the usual MEMS full scale (a 12 m boat's wave yaw in a heavy sea
# reaches 60°/s in the simulation, so the bound is the sensor's, not the hull's).
MAX_RATE = math.radians(250.0)    # rad/s
MAX_RUDDER = math.radians(60.0)   # rad
_LIMITS = {
    Measures.HEADING: (0.0, 2.0 * math.pi),
    Measures.RATE: (-MAX_RATE, MAX_RATE),
    Measures.RUDDER_ANGLE: (-MAX_RUDDER, MAX_RUDDER),
}


class ReadingMapper:
    """Turns one tick's `readings()` dict into `Reading`s stamped with the tick time."""

    def __init__(self, compass: CompassCorrection | None = None, noise: dict[str, float] | None = None,
                 latency: dict[str, float] | None = None, card: CardLagCompensation | None = None) -> None:
        self.compass = compass or CompassCorrection()
        # The magnetic compass's card lag taken out with the rate gyro (None: the card as it reads).
        self.card = card
        self.noise = noise or {}
        # Known transmission lag per source (s): a reading is stamped when it was true, not when it
        # arrived, so the estimator back-dates it (seed §9: a lag left uncompensated costs damping).
        self.latency = latency or {}
        self.ignored: dict[str, int] = {}
        self.out_of_range: dict[str, int] = {}

    def impossible(self, source: str, value: float) -> bool:
        """A finite value of a known source outside what its instrument can read (see _LIMITS)."""
        measures = _MEASURES.get(source)
        if measures is None or not math.isfinite(value):
            return False
        low, high = _LIMITS[measures]
        return not low <= value <= high

    def map_one(self, source: str, value: float, time: float) -> Reading | None:
        """One raw value as a typed reading; None for what heading control does not use, or cannot be."""
        measures = _MEASURES.get(source)
        if measures is None or not math.isfinite(value):
            self.ignored[source] = self.ignored.get(source, 0) + 1
            return None
        if self.impossible(source, value):
            count = self.out_of_range[source] = self.out_of_range.get(source, 0) + 1
            if count in (1, 10, 100) or count % 1000 == 0:
                log.warning("%s: %.6g is outside what the instrument can read (%d refused so far)",
                            source, value, count)
            return None
        if measures is Measures.HEADING:
            value = wrap_2pi(value)  # 360° is 0°
        valid_at = time - self.latency.get(source, 0.0)
        if source == "magnetic":
            value = self.compass.true_heading(value)
            if self.card is not None:
                value = self.card.heading(value, valid_at)
        elif source == "rate_gyro" and self.card is not None:
            self.card.rate(value, valid_at)
        return Reading(source, measures, value, valid_at, self.noise.get(source))

    def card_uncompensated(self, now: float) -> bool:
        """A card-lag compensation is configured and out now (no trusted rate gyro)."""
        return self.card is not None and not self.card.active(now)

    def readings(self, raw: dict[str, float], time: float) -> list[Reading]:
        mapped: list[Reading] = []
        for source, value in raw.items():
            reading = self.map_one(source, value, time)
            if reading is not None:
                mapped.append(reading)
        return mapped
