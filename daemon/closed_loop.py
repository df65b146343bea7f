"""One control tick: readings → estimator → course reference → controller → order.

The same tick runs faster than real time under `minorsky sim` and on the monotonic clock under
the daemon: time is passed in, never read here.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field
from typing import Protocol

from minorsky.daemon.controller import ControlInput, RudderOrder
from minorsky.daemon.course_change import CourseReference, ReferenceState
from minorsky.daemon.sources import ReadingMapper
from minorsky.estimation.angles import wrap_pi
from minorsky.estimation import HeadingEstimate, HeadingEstimator, UpdateResult
from minorsky.estimation.readings import Measures, Reading

log = logging.getLogger(__name__)


class Plant(Protocol):
    """DESIGN.md's plant protocol (the simulated vessel, or a user's own)."""

    steering: str

    def step(self, dt: float, order: float) -> None: ...

    def readings(self) -> dict[str, float]: ...


class Controller(Protocol):
    def step(self, inp: ControlInput, dt: float) -> RudderOrder: ...

    def reset(self, rudder_angle: float = 0.0) -> None: ...


class Feedforward(Protocol):
    def __call__(self, reference: ReferenceState) -> tuple[float, float]: ...


@dataclass(slots=True)
class TickResult:
    """What one tick decided; `estimate`/`order` are None while the loop has nothing to act on."""

    time: float
    estimate: HeadingEstimate | None
    reference: ReferenceState | None
    control_input: ControlInput | None
    order: RudderOrder | None
    plant_order: float            # what was sent to the gear (rad/s or rad)
    updates: list[tuple[Reading, UpdateResult]] = field(default_factory=list)  # what became of each reading


class ClosedLoop:
    """Heading hold and course changes on one estimator, one reference and one controller."""

    def __init__(
        self,
        estimator: HeadingEstimator,
        controller: Controller,
        reference: CourseReference,
        feedforward: Feedforward,
        mapper: ReadingMapper,
        steering: str,
    ) -> None:
        if steering not in ("rate", "angle"):
            raise ValueError(f"steering must be 'rate' or 'angle', not {steering!r}")
        self.estimator = estimator
        self.controller = controller
        self.reference = reference
        self.feedforward = feedforward
        self.mapper = mapper
        self.steering = steering
        self.engaged = False
        self._reference_engaged = False
        self.rudder_angle: float | None = None
        # The last angle ordered to an angle gear (steering_modes records it): where the rudder
        # stands when no rudder sensor says, so a change-over without one does not jump it midships.
        self.ordered_angle: float | None = None
        self._pending_heading: tuple[float, str | None] | None = None
        self.set_heading_value: float | None = None  # the commanded course, once engaged
        self.heading_source: str | None = None      # of the latest heading reading the estimator was given

    def engage(self, heading: float | None = None) -> None:
        """AUTO: the present heading (given, or the next estimate's) becomes the set heading."""
        self.engaged = True
        self._reference_engaged = False
        self._pending_heading = None
        self.set_heading_value = heading

    def standby(self) -> None:
        self.engaged = False
        self._reference_engaged = False
        self.set_heading_value = None
        self._pending_heading = None

    @property
    def pending_heading(self) -> tuple[float, str | None] | None:
        """A course change commanded since the last tick, (heading rad, direction), not yet taken."""
        return self._pending_heading

    def reference_target(self) -> float | None:
        return self.set_heading_value

    def set_heading(self, heading: float, direction: str | None = None) -> None:
        """A course change; applied once engaged (the set heading changes only by command)."""
        self._pending_heading = (heading, direction)

    def present_rudder(self) -> float:
        """The rudder as measured, else as last ordered to an angle gear, else midships."""
        if self.rudder_angle is not None:
            return self.rudder_angle
        return self.ordered_angle if self.ordered_angle is not None else 0.0

    def _hold_order(self) -> float:
        # No movement: zero rate for a rate gear, the present rudder for an angle gear.
        if self.steering == "rate":
            return 0.0
        return self.present_rudder()

    def tick(self, now: float, dt: float, raw_readings: dict[str, float]) -> TickResult:
        """A tick on the plant protocol's readings, all stamped with the tick time."""
        return self.tick_readings(now, dt, self.mapper.readings(raw_readings, now))

    def tick_readings(self, now: float, dt: float, readings: list[Reading]) -> TickResult:
        """A tick on typed readings, each applied at its own time (oldest first)."""
        updates = []
        for reading in readings:
            updates.append((reading, self.estimator.update(reading)))
            if reading.measures is Measures.RUDDER_ANGLE:
                self.rudder_angle = reading.value
            elif reading.measures is Measures.HEADING:
                self.heading_source = reading.source
        self.estimator.predict(now)
        estimate = self.estimator.estimate()
        if estimate is None or not self.engaged:
            return TickResult(now, estimate, None, None, None, self._hold_order(), updates)

        if not self._reference_engaged:
            self.reference.engage(estimate.heading)
            self._reference_engaged = True
            if self.set_heading_value is None:
                self.set_heading_value = estimate.heading
            elif self._pending_heading is None:
                self._pending_heading = (self.set_heading_value, None)
            self.controller.reset(self.present_rudder())
        if self._pending_heading is not None:
            self.reference.set_heading(*self._pending_heading)
            self.set_heading_value = self._pending_heading[0]
            self._pending_heading = None
        reference = self.reference.step(dt)
        feedforward_angle, feedforward_rate = self.feedforward(reference)
        control_input = ControlInput(
            heading_error=wrap_pi(estimate.heading - reference.heading),
            heading_error_rate=estimate.rate - reference.rate,
            heading_error_accel=estimate.rate_rate - reference.rate_rate,
            rudder_angle=self.rudder_angle,
            feedforward_rate=feedforward_rate,
            feedforward_angle=feedforward_angle,
            wave_yaw_std=estimate.wave_yaw_std,
            heading_lagged=self.heading_source == "magnetic" and self.mapper.card_uncompensated(now),
        )
        order = self.controller.step(control_input, dt)
        plant_order = order.rate if self.steering == "rate" else order.angle
        if not math.isfinite(plant_order):
            # Defence in depth: a NaN must never reach the gear.
            log.error("non-finite rudder order %r; holding the rudder", plant_order)
            plant_order = self._hold_order()
        return TickResult(now, estimate, reference, control_input, order, plant_order, updates)
