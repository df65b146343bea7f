"""Gains from the vessel profile by pole placement on the Nomoto model (seed §6–§7, DESIGN.md).

Second class: make A·s³ + (B + p)·s² + n·s + m equal to A·(s + a·ω)·(s² + 2ζω·s + ω²):
    p = A·ω·(a + 2ζ) − B,   n = A·ω²·(1 + 2ζa),   m = A·a·ω³.
Default a = 1, ζ = 1: a triple pole at −ω, Minorsky's "dead beat" steering.

First class: make (A + p)·s² + (B + n)·s + m equal to (A + p)·(s² + 2ζω·s + ω²), p = 0 by default:
    n = 2ζω·(A + p) − B,   m = (A + p)·ω².

Default bandwidth ω (rad/s) = max(ω_floor, min(ω_hull, ω_angle, ω_rate)):
- ω_hull  = hull_factor / T (4/T): a closed loop a few times faster than the hull;
- ω_angle: the proportional-equivalent gain (n for the second class, which acts on the rudder
  angle as n·α; m for the first) must ask for full rudder only at `full_rudder_error` (10°);
- ω_rate  = max_rate / (max_angle / 2): the gear can swing ± half rudder at ω without rate limiting;
- ω_floor = 1 / T: never slower than the hull itself (keeps p ≥ 0, and a course-unstable
  hull, whose open-loop pole is at +1/T, is always overpowered). A floor that overrides a
  rudder limit is logged as a warning: that gear is too slow for the hull.
"""

from __future__ import annotations

import cmath
import logging
import math
from dataclasses import dataclass, replace

from minorsky.daemon.controller import Gains
from minorsky.daemon.stability import (
    HurwitzMargins,
    Lags,
    UnstableGainsError,
    check_gains_or_raise,
    first_class_margins,
    nomoto_to_minorsky,
    second_class_margins,
)

__all__ = ["GainDesign", "default_bandwidth", "second_class_gains", "first_class_gains",
           "gains_with_lag_margin", "effective_time_constant", "rate_lag_compensated"]

log = logging.getLogger(__name__)

HULL_FACTOR = 4.0
FULL_RUDDER_ERROR = math.radians(10.0)


@dataclass(frozen=True, slots=True)
class GainDesign:
    """Gains and how they were obtained."""

    gains: Gains
    control_class: str                  # "second" or "first"
    omega: float                        # rad/s, bandwidth used
    zeta: float
    pole_ratio: float                   # a (second class; 0 for the first class)
    A: float                            # s², T/K
    B: float                            # s, n1/K
    omega_source: str                   # "hull", "rudder_angle", "rudder_rate", "floor", "given", "lag"
    desired_poles: tuple[complex, ...]
    margins: HurwitzMargins
    rate_filter: float = 0.0            # s, low-pass on the second-class rate order (0: none)
    error_filters: tuple[float, float] = (0.0, 0.0)   # s, low-passes on α and α' (a quick hull; 0: none)

    def describe(self) -> str:
        g = self.gains
        return (f"{self.control_class} class: m={g.m:.6g} n={g.n:.6g} p={g.p:.6g} "
                f"(ω={self.omega:.4g} rad/s from {self.omega_source}, ζ={self.zeta:g}, "
                f"a={self.pole_ratio:g}; A={self.A:.6g} s², B={self.B:.6g} s"
                + (f"; rate filter {self.rate_filter:.3g} s" if self.rate_filter > 0.0 else "")
                + (f"; α, α' filters {self.error_filters[0]:.3g} s, {self.error_filters[1]:.3g} s"
                   if self.error_filters != (0.0, 0.0) else "") + ")")


def effective_time_constant(T1: float, T2: float, T3: float = 0.0) -> float:
    """First-order Nomoto T of a second-order model: T = T1 + T2 − T3."""
    return T1 + T2 - T3


def default_bandwidth(
    K: float,
    T: float,
    n1: float = 1.0,
    *,
    max_angle: float,
    max_rate: float,
    proportional_coeff: float = 3.0,
    hull_factor: float = HULL_FACTOR,
    full_rudder_error: float = FULL_RUDDER_ERROR,
) -> tuple[float, str]:
    """ω and which limit chose it; proportional_coeff is n/(A·ω²) (or m/(A·ω²) first class)."""
    A, _ = nomoto_to_minorsky(K, T, n1)
    if not (max_angle > 0.0 and max_rate > 0.0):
        raise ValueError(f"rudder limits must be > 0, got max_angle={max_angle!r} max_rate={max_rate!r}")
    candidates = {
        "hull": hull_factor / T,
        "rudder_angle": math.sqrt(max_angle / full_rudder_error / (A * proportional_coeff)),
        "rudder_rate": max_rate / (0.5 * max_angle),
    }
    source = min(candidates, key=candidates.__getitem__)
    omega = candidates[source]
    floor = 1.0 / T
    if omega < floor:
        log.warning("bandwidth %.4g rad/s set by %s is slower than the hull (1/T = %.4g rad/s); "
                    "using 1/T — the rudder will saturate more often", omega, source, floor)
        omega, source = floor, "floor"
    return omega, source


def _second_class_gains_at(A: float, B: float, omega: float, zeta: float, a: float) -> Gains:
    return Gains(m=A * a * omega**3, n=A * omega**2 * (1.0 + 2.0 * zeta * a),
                 p=A * omega * (a + 2.0 * zeta) - B)


def _quadratic_poles(omega: float, zeta: float) -> tuple[complex, complex]:
    """Roots of s² + 2ζω·s + ω²."""
    spread = omega * cmath.sqrt(zeta * zeta - 1.0)
    return complex(-zeta * omega + spread), complex(-zeta * omega - spread)


def _bandwidth(K: float, T: float, n1: float, omega: float | None, max_angle: float, max_rate: float,
               proportional_coeff: float) -> tuple[float, str]:
    """The given ω (checked), else the default from the vessel and rudder; with where it came from."""
    if omega is None:
        return default_bandwidth(K, T, n1, max_angle=max_angle, max_rate=max_rate,
                                 proportional_coeff=proportional_coeff)
    if not (omega > 0.0 and math.isfinite(omega)):
        raise ValueError(f"omega must be a finite number > 0 rad/s, got {omega!r}")
    return omega, "given"


def second_class_gains(
    K: float,
    T: float,
    n1: float = 1.0,
    *,
    max_angle: float = math.radians(35.0),
    max_rate: float = math.radians(2.5),
    omega: float | None = None,
    zeta: float = 1.0,
    pole_ratio: float = 1.0,
    lags: Lags | None = None,
) -> GainDesign:
    """Pole-placed second-class gains; raises UnstableGainsError if they fail the conditions."""
    if not (zeta > 0.0 and pole_ratio > 0.0):
        raise ValueError(f"zeta and pole_ratio must be > 0, got {zeta!r}, {pole_ratio!r}")
    A, B = nomoto_to_minorsky(K, T, n1)
    omega, source = _bandwidth(K, T, n1, omega, max_angle, max_rate, 1.0 + 2.0 * zeta * pole_ratio)
    gains = _second_class_gains_at(A, B, omega, zeta, pole_ratio)
    poles = (complex(-pole_ratio * omega), *_quadratic_poles(omega, zeta))
    margins = check_gains_or_raise(A, B, gains, lags, "second")
    return GainDesign(gains, "second", omega, zeta, pole_ratio, A, B, source, poles, margins)


def first_class_gains(
    K: float,
    T: float,
    n1: float = 1.0,
    *,
    max_angle: float = math.radians(35.0),
    max_rate: float = math.radians(2.5),
    omega: float | None = None,
    zeta: float = 1.0,
    p: float = 0.0,
    lags: Lags | None = None,
) -> GainDesign:
    """Pole-placed first-class gains (angle control, kept for comparison)."""
    if not zeta > 0.0:
        raise ValueError(f"zeta must be > 0, got {zeta!r}")
    A, B = nomoto_to_minorsky(K, T, n1)
    inertia = A + p
    if not inertia > 0.0:
        raise ValueError(f"A + p must be > 0, got A={A!r} p={p!r}")
    omega, source = _bandwidth(K, T, n1, omega, max_angle, max_rate, inertia / A)
    gains = Gains(m=inertia * omega**2, n=2.0 * zeta * omega * inertia - B, p=p)
    margins = check_gains_or_raise(A, B, gains, lags, "first")
    return GainDesign(gains, "first", omega, zeta, 0.0, A, B, source,
                      _quadratic_poles(omega, zeta), margins)


def gains_with_lag_margin(
    design: GainDesign,
    lags: Lags,
    *,
    min_relative_margin: float = 0.2,
    shrink: float = 0.95,
    min_omega_fraction: float = 0.2,
) -> GainDesign:
    """The design, re-placed at a lower ω until every lagged condition has the given margin.

    Lowering ω lowers n relative to B + p (condition 1: ω·T2 < (a + 2ζ)/(1 + 2ζa)) and the
    product in condition 2, so the search is a simple descent. Raises UnstableGainsError when
    even min_omega_fraction·ω is not enough.
    """
    if design.control_class != "second":
        margins_of = first_class_margins
    else:
        margins_of = second_class_margins
    omega = design.omega
    floor = design.omega * min_omega_fraction
    gains = design.gains
    while True:
        margins = margins_of(design.A, design.B, gains, lags)
        if margins.stable and margins.min_relative >= min_relative_margin:
            break
        omega *= shrink
        if omega < floor:
            raise UnstableGainsError(margins, gains)
        if design.control_class == "second":
            gains = _second_class_gains_at(design.A, design.B, omega, design.zeta, design.pole_ratio)
        else:
            inertia = design.A + gains.p
            gains = Gains(inertia * omega**2, 2.0 * design.zeta * omega * inertia - design.B, gains.p)
    if omega == design.omega:
        return replace(design, margins=margins)
    log.info("bandwidth lowered from %.4g to %.4g rad/s for lags %s", design.omega, omega, lags)
    if design.control_class == "second":
        poles = (complex(-design.pole_ratio * omega), *_quadratic_poles(omega, design.zeta))
    else:
        poles = _quadratic_poles(omega, design.zeta)
    return replace(design, gains=gains, omega=omega, omega_source="lag",
                   desired_poles=poles, margins=margins)


def rate_lag_compensated(gains: Gains, rate_lag: float) -> Gains:
    """Second-class gains that undo a known transmission lag T2 on α' (seed §9) to first order.

    α'(t) ≈ α'(t − T2) + T2·α''(t), and α'' is computed from the model and the present rudder
    (not delayed), so n·α'(t) = n·α'(t − T2) + n·T2·α'': the lag moves n·T2 onto p.
    """
    if not (rate_lag >= 0.0 and math.isfinite(rate_lag)):
        raise ValueError(f"rate_lag must be a finite number >= 0 s, got {rate_lag!r}")
    return gains if rate_lag == 0.0 else replace(gains, p=gains.p + gains.n * rate_lag)
