"""Hurwitz–Blondel stability conditions of the steered ship (seed §6, §7, §9; DESIGN.md).

Minorsky's normalisation of the Nomoto vessel T·ṙ + n1·r = K·δ + d is
A·α'' + B·α' + ρ = D with A = T/K (s²), B = n1/K (s), ρ = −δ.

Second class, dδ/dt = −(m·α + n·α' + p·α''):   A·s³ + (B + p)·s² + n·s + m = 0.
With transmission lags T1, T2, T3 on the compass, gyrometer and accelerometer paths the
first-order (Taylor) substitution α(t − T) ≈ α − T·α' gives (seed §9)
(A − p·T3)·s³ + (B + p − n·T2)·s² + (n − m·T1)·s + m = 0.

With the optional low-pass on the rate order, τ·u' + u = −(m·α + n·α' + p·α''), δ' = u
(controller.py; the feedforward bypasses it and does not enter the characteristic equation),
the loop is one order higher (docs/stability.md, "The rate-order filter"):
τ·A·s⁴ + (A + τ·B − p·T3)·s³ + (B + p − n·T2)·s² + (n − m·T1)·s + m = 0.

With low-passes on α and α' in front of the law (τ_α, τ_r: `error_filters`, for a quick hull whose
waves stand too close to the loop for the rate filter; docs/stability.md, "The error filters"):
(A·s³ + B·s²)·(τ_α·s + 1)·(τ_r·s + 1) + m·(1 − T1·s)·(τ_r·s + 1) + n·s·(1 − T2·s)·(τ_α·s + 1)
+ p·s²·(1 − T3·s)·(τ_α·s + 1)·(τ_r·s + 1) = 0, a quintic, checked by its Routh array.

First class, δ = −(m·α + n·α' + p·α''):   (A + p)·s² + (B + n)·s + m = 0.

`docs/stability.md` says what the margins mean and for which lags the Taylor form holds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from minorsky.daemon.controller import Gains

__all__ = [
    "Lags",
    "HurwitzCondition",
    "HurwitzMargins",
    "UnstableGainsError",
    "nomoto_to_minorsky",
    "second_class_margins",
    "first_class_margins",
    "second_class_polynomial",
    "second_class_roots",
    "first_class_roots",
    "check_gains_or_raise",
]


@dataclass(frozen=True, slots=True)
class Lags:
    """Transmission lags (s) of the compass (T1), gyrometer (T2) and accelerometer (T3) paths."""

    heading: float = 0.0
    rate: float = 0.0
    accel: float = 0.0

    def __post_init__(self) -> None:
        for name in ("heading", "rate", "accel"):
            value = getattr(self, name)
            if not math.isfinite(value) or value < 0.0:
                raise ValueError(f"lag {name} must be a finite number ≥ 0 s, got {value!r}")

    @property
    def is_zero(self) -> bool:
        return self.heading == 0.0 and self.rate == 0.0 and self.accel == 0.0


@dataclass(frozen=True, slots=True)
class HurwitzCondition:
    """One condition `value > 0`; `relative` is value / (sum of |terms|), in [−1, 1]."""

    name: str
    expression: str
    value: float
    satisfied: bool
    relative: float = math.nan


@dataclass(frozen=True, slots=True)
class HurwitzMargins:
    conditions: tuple[HurwitzCondition, ...]
    control_class: str = "second"
    lags: Lags = Lags()
    rate_filter: float = 0.0  # s, the second class's rate-order low-pass (0: none)
    error_filters: tuple[float, float] = (0.0, 0.0)   # s, the low-passes on α and α' (0: none)

    @property
    def stable(self) -> bool:
        return all(c.satisfied for c in self.conditions)

    @property
    def failing(self) -> tuple[HurwitzCondition, ...]:
        return tuple(c for c in self.conditions if not c.satisfied)

    @property
    def min_relative(self) -> float:
        """The smallest relative margin (negative when a condition fails)."""
        return min(c.relative for c in self.conditions)

    def describe(self) -> str:
        """A table for `minorsky check`."""
        head = f"{self.control_class} class, lags T1={self.lags.heading:g} s " \
               f"T2={self.lags.rate:g} s T3={self.lags.accel:g} s"
        if self.rate_filter > 0.0:
            head += f", rate filter τ={self.rate_filter:g} s"
        if self.error_filters != (0.0, 0.0):
            head += f", error filters τ_α={self.error_filters[0]:g} s τ_r={self.error_filters[1]:g} s"
        rows = [head]
        for c in self.conditions:
            mark = "ok  " if c.satisfied else "FAIL"
            rows.append(f"  {mark} {c.name}: {c.expression} = {c.value:.6g} "
                        f"(relative {c.relative:+.3f})")
        rows.append("  stable" if self.stable else "  UNSTABLE")
        return "\n".join(rows)


class UnstableGainsError(ValueError):
    """Raised when gains fail a stability condition; the daemon refuses to engage."""

    def __init__(self, margins: HurwitzMargins, gains: Gains, when: str = "") -> None:
        """`when`: the circumstance the failing loop is flown in, if not always (appended)."""
        self.margins = margins
        self.gains = gains
        parts = [f"{c.name}: {c.expression} = {c.value:.6g}, must be > 0" for c in margins.failing]
        law = f"{margins.control_class} class"
        if margins.rate_filter > 0.0:
            law += f" with a {margins.rate_filter:.6g} s rate filter"
        if margins.error_filters != (0.0, 0.0):
            law += f" with error filters of {margins.error_filters[0]:.4g} s (α) and {margins.error_filters[1]:.4g} s (α')"
        super().__init__(
            f"gains m={gains.m:.6g}, n={gains.n:.6g}, p={gains.p:.6g} are unstable for the "
            f"{law} ({'; '.join(parts)})" + (f", {when}" if when else "")
        )


def nomoto_to_minorsky(K: float, T: float, n1: float = 1.0) -> tuple[float, float]:
    """(A, B) = (T/K, n1/K) of DESIGN.md; K and T must be positive (starboard rudder turns starboard)."""
    if not (K > 0.0 and math.isfinite(K)):
        raise ValueError(f"Nomoto K must be a finite number > 0 (1/s), got {K!r}")
    if not (T > 0.0 and math.isfinite(T)):
        raise ValueError(f"Nomoto T must be a finite number > 0 (s), got {T!r}")
    if not math.isfinite(n1):
        raise ValueError(f"Norrbin n1 must be finite, got {n1!r}")
    return T / K, n1 / K


def _condition(name: str, expression: str, terms: tuple[float, ...]) -> HurwitzCondition:
    value = math.fsum(terms)
    scale = math.fsum(abs(t) for t in terms)
    relative = value / scale if scale > 0.0 else 0.0
    return HurwitzCondition(name, expression, value, value > 0.0, relative)


def _check_rate_filter(rate_filter: float) -> None:
    if not (math.isfinite(rate_filter) and rate_filter >= 0.0):
        raise ValueError(f"rate_filter must be a finite number >= 0 s, got {rate_filter!r}")


def _check_error_filters(error_filters: tuple[float, float]) -> None:
    if len(error_filters) != 2 or not all(math.isfinite(t) and t >= 0.0 for t in error_filters):
        raise ValueError(f"error_filters must be two finite time constants >= 0 s (α, α'), got {error_filters!r}")


def _error_filtered_polynomial(A: float, B: float, gains: Gains, lags: Lags, rate_filter: float,
                               error_filters: tuple[float, float]) -> tuple[float, ...]:
    """The module doc's quintic (times the rate filter's τ·s + 1 on the hull's part when both are on)."""
    P = np.polynomial.polynomial
    tau_alpha, tau_rate = error_filters
    f_alpha, f_rate = (1.0, tau_alpha), (1.0, tau_rate)   # ascending powers
    hull = P.polymul((0.0, 0.0, B, A), P.polymul(f_alpha, f_rate))
    hull = P.polymul(hull, (1.0, rate_filter))
    heading = P.polymul((gains.m, -gains.m * lags.heading), f_rate)
    rate = P.polymul((0.0, gains.n, -gains.n * lags.rate), f_alpha)
    accel = P.polymul(P.polymul((0.0, 0.0, gains.p, -gains.p * lags.accel), f_alpha), f_rate)
    total = P.polyadd(P.polyadd(hull, heading), P.polyadd(rate, accel))
    # Each τ > 0 raises the order by one; a zero τ leaves no term of that order (trimmed by the τ, not
    # by the value: a leading coefficient that happens to be 0, as A = p·T3, must stay and fail).
    degree = 3 + sum(1 for tau in (tau_alpha, tau_rate, rate_filter) if tau > 0.0)
    ascending = [float(c) for c in total] + [0.0] * (degree + 1)   # numpy trims zero high-order terms: put them back
    return tuple(ascending[degree::-1])


def second_class_polynomial(A: float, B: float, gains: Gains, lags: Lags | None = None,
                            rate_filter: float = 0.0,
                            error_filters: tuple[float, float] = (0.0, 0.0)) -> tuple[float, ...]:
    """Coefficients (highest power first) of the closed loop's characteristic polynomial:
    the (Taylor-lagged) cubic, with rate_filter = τ > 0 the quartic of the module doc, with
    error filters the quintic."""
    _check_rate_filter(rate_filter)
    _check_error_filters(error_filters)
    lags = lags or Lags()
    if error_filters != (0.0, 0.0):
        return _error_filtered_polynomial(A, B, gains, lags, rate_filter, error_filters)
    m, n, p = gains.m, gains.n, gains.p
    t1, t2, t3 = lags.heading, lags.rate, lags.accel
    cubic = (A - p * t3, B + p - n * t2, n - m * t1, m)
    if rate_filter == 0.0:
        return cubic
    tau = rate_filter
    # (τ·s + 1)·(A·s³ + B·s²) + feedback: the filter's pole multiplies the hull's part only.
    return (tau * A, A + tau * B - p * t3) + cubic[1:]


def second_class_margins(A: float, B: float, gains: Gains, lags: Lags | None = None,
                         rate_filter: float = 0.0,
                         error_filters: tuple[float, float] = (0.0, 0.0)) -> HurwitzMargins:
    """Hurwitz–Blondel conditions of the (Taylor-lagged) cubic; with lags=None the seed §7 ones.

    Condition 0 (A − p·T3 > 0, the leading coefficient) is implicit in the seed and DESIGN.md;
    it only matters with an acceleration lag, and without it a cubic whose leading coefficient
    has turned negative would pass conditions 1–3. With rate_filter = τ > 0 the conditions are
    those of the quartic (`_filtered_margins`); τ = 0 gives exactly the cubic's. With error
    filters, the Routh array of the quintic (`_routh_margins`).
    """
    _check_rate_filter(rate_filter)
    _check_error_filters(error_filters)
    if error_filters != (0.0, 0.0):
        return _routh_margins(A, B, gains, lags or Lags(), rate_filter, error_filters)
    if rate_filter > 0.0:
        return _filtered_margins(A, B, gains, lags or Lags(), rate_filter)
    lags = lags or Lags()
    m, n, p = gains.m, gains.n, gains.p
    t1, t2, t3 = lags.heading, lags.rate, lags.accel
    b0 = A - p * t3
    b1 = B + p - n * t2
    b2 = n - m * t1
    if lags.is_zero:
        exprs = ("A", "B + p", "(B + p)·n − A·m", "m")
    else:
        exprs = ("A − p·T3", "B + p − n·T2",
                 "(B + p − n·T2)·(n − m·T1) − (A − p·T3)·m", "m")
    conditions = (
        _condition("condition 0 (inertia)", exprs[0], (A, -p * t3)),
        _condition("condition 1 (damping)", exprs[1], (B, p, -n * t2)),
        _condition("condition 2 (gyrometer)", exprs[2], (b1 * b2, -b0 * m)),
        _condition("condition 3 (compass)", exprs[3], (m,)),
    )
    return HurwitzMargins(conditions, "second", lags)


def _filtered_margins(A: float, B: float, gains: Gains, lags: Lags, tau: float) -> HurwitzMargins:
    """Hurwitz conditions of a4·s⁴ + a3·s³ + a2·s² + a1·s + a0 (second class behind the filter).

    Complete set: a4 > 0, Δ1 = a3 > 0, Δ2 = a3·a2 − a4·a1 > 0, Δ3 = a1·Δ2 − a3²·a0 > 0, a0 > 0
    (Δ4 = a0·Δ3). a2 > 0 follows from them but is kept as condition 1, the cubic's damping
    condition (and with it Δ2 > 0 follows from conditions 1 and 2: a1 ≤ 0 would make Δ2 > 0 and
    Δ3 < 0); Δ2 is still reported, as the Hurwitz determinant the filter adds. Numbering follows
    the cubic: as τ → 0, condition 4 → condition 0 (a3 → A − p·T3) and Δ3 / a3 → the cubic's
    condition 2; condition 0 (τ·A) only fails for a hull with A ≤ 0.
    """
    m, n, p = gains.m, gains.n, gains.p
    t2, t3 = lags.rate, lags.accel
    a4, a3, a2, a1, a0 = second_class_polynomial(A, B, gains, lags, tau)
    if lags.is_zero:
        e3, e2, e1 = "A + τ·B", "B + p", "n"
    else:
        e3, e2, e1 = "A + τ·B − p·T3", "B + p − n·T2", "(n − m·T1)"
    delta2 = f"({e3})·({e2}) − τ·A·{e1}"
    conditions = (
        _condition("condition 0 (inertia)", "τ·A", (a4,)),
        _condition("condition 1 (damping)", e2, (B, p, -n * t2)),
        _condition("condition 2 (gyrometer)", f"{e1}·[{delta2}] − ({e3})²·m",
                   (a1 * a3 * a2, -a4 * a1 * a1, -a3 * a3 * a0)),
        _condition("condition 3 (compass)", "m", (m,)),
        _condition("condition 4 (filter inertia)", e3, (A, tau * B, -p * t3)),
        _condition("condition 5 (filter damping)", delta2, (a3 * a2, -a4 * a1)),
    )
    return HurwitzMargins(conditions, "second", lags, tau)


def _routh_margins(A: float, B: float, gains: Gains, lags: Lags, rate_filter: float,
                   error_filters: tuple[float, float]) -> HurwitzMargins:
    """Routh–Hurwitz: every coefficient and the first column of the Routh array positive.

    Row k+1's first entry is r[k−1][1] − r[k−1][0]·r[k][1]/r[k][0] (the two terms are the condition's,
    for its relative margin); with all coefficients positive, the loop is stable exactly when the
    first column is (a zero or negative entry fails, and the rows after it are not meaningful)."""
    coefficients = second_class_polynomial(A, B, gains, lags, rate_filter, error_filters)
    degree = len(coefficients) - 1
    conditions = [_condition(f"coefficient of s^{degree - k}", f"a{degree - k}", (c,))
                  for k, c in enumerate(coefficients)]
    rows = [list(coefficients[0::2]), list(coefficients[1::2])]
    width = len(rows[0])
    rows = [row + [0.0] * (width + 1 - len(row)) for row in rows]
    for k in range(2, degree + 1):
        upper, lower = rows[k - 2], rows[k - 1]
        pivot = lower[0]
        if not pivot > 0.0:
            break   # already failed (its own condition says so)
        row = [0.0] * (width + 1)
        for j in range(width):
            row[j] = upper[j + 1] - upper[0] * lower[j + 1] / pivot
        conditions.append(_condition(f"Routh row {k}", f"r{k}", (upper[1], -upper[0] * lower[1] / pivot)))
        rows.append(row)
    return HurwitzMargins(tuple(conditions), "second", lags, rate_filter, tuple(error_filters))


def first_class_margins(A: float, B: float, gains: Gains, lags: Lags | None = None) -> HurwitzMargins:
    """All coefficients of (A + p − n·T2)·s² + (B + n − m·T1)·s + m positive.

    The accelerometer lag T3 is not represented: its Taylor term −p·T3·s³ would make the
    first class third order with a negative leading coefficient, outside what the first-order
    approximation can say (the first class is kept for comparison only).
    """
    lags = lags or Lags()
    m, n, p = gains.m, gains.n, gains.p
    t1, t2 = lags.heading, lags.rate
    if lags.heading == 0.0 and lags.rate == 0.0:
        exprs = ("A + p", "B + n", "m")
    else:
        exprs = ("A + p − n·T2", "B + n − m·T1", "m")
    conditions = (
        _condition("condition 1 (inertia)", exprs[0], (A, p, -n * t2)),
        _condition("condition 2 (damping)", exprs[1], (B, n, -m * t1)),
        _condition("condition 3 (compass)", exprs[2], (m,)),
    )
    return HurwitzMargins(conditions, "first", lags)


def second_class_roots(A: float, B: float, gains: Gains, rate_filter: float = 0.0) -> np.ndarray:
    """Exact roots of the lag-free cubic A·s³ + (B + p)·s² + n·s + m (with τ > 0: the quartic)."""
    return np.roots(second_class_polynomial(A, B, gains, None, rate_filter))


def first_class_roots(A: float, B: float, gains: Gains) -> np.ndarray:
    """Exact roots of the lag-free quadratic (A + p)·s² + (B + n)·s + m."""
    return np.roots([A + gains.p, B + gains.n, gains.m])


ERROR_FILTER_SHARE_STEPS = 50   # points between no error filters and full ones the stability check visits (and the end)


def check_gains_or_raise(
    A: float,
    B: float,
    gains: Gains,
    lags: Lags | None = None,
    control_class: str = "second",
    rate_filter: float = 0.0,
    *,
    fade_in: bool = False,
    error_filters: tuple[float, float] = (0.0, 0.0),
) -> HurwitzMargins:
    """Return the margins, or raise UnstableGainsError naming every failing condition.

    `rate_filter` is the second class's rate-order low-pass (s); the first class has none.
    `fade_in`: the filter fades in after an engage (its τ grows from 0), so the loop without it
    is checked too. That covers every τ in between: of the quartic's conditions, the filter
    inertia and damping are linear in τ and the gyrometer one (Δ3) is a quadratic in τ with
    leading coefficient −B²·m < 0, so each is positive between two τ where it is (docs/stability.md).
    `error_filters` (τ_α, τ_r) are flown anywhere between none and their full value, both in
    proportion (they fade in after an engage and scale with the sea, controller.py), whatever
    `fade_in` says; the quintic's conditions are no such simple functions of that share, so the
    loop is checked at ERROR_FILTER_SHARE_STEPS + 1 points of it (both ends included).
    """
    if control_class == "second" and error_filters != (0.0, 0.0):
        _check_error_filters(error_filters)
        for k in range(ERROR_FILTER_SHARE_STEPS):
            share = k / ERROR_FILTER_SHARE_STEPS
            partial = (error_filters[0] * share, error_filters[1] * share)
            filter_now = rate_filter * share if fade_in else rate_filter
            margins = second_class_margins(A, B, gains, lags, filter_now, partial)
            if not margins.stable:
                raise UnstableGainsError(margins, gains, f"with the error filters at {share:.0%} of their time "
                                         "constants (as while they fade in after an engage, or in a calm sea)")
        margins = second_class_margins(A, B, gains, lags, rate_filter, error_filters)
    elif control_class == "second":
        if fade_in and rate_filter > 0.0:
            unfiltered = second_class_margins(A, B, gains, lags, 0.0)
            if not unfiltered.stable:
                raise UnstableGainsError(unfiltered, gains, "the loop flown right after an engage while the rate "
                                         "filter fades in (control.rate_filter_fade_in_s; 0 filters from the first tick)")
        margins = second_class_margins(A, B, gains, lags, rate_filter)
    elif control_class == "first":
        if rate_filter != 0.0:
            raise ValueError(f"the first class has no rate filter, got rate_filter={rate_filter!r}")
        margins = first_class_margins(A, B, gains, lags)
    else:
        raise ValueError(f"control_class must be 'second' or 'first', got {control_class!r}")
    if not margins.stable:
        raise UnstableGainsError(margins, gains)
    return margins
