"""Each baseline's tuning for a vessel, scaled from its K, T like the product's own design.

All of them start from the product's design bandwidth ω (`assemble.design_bandwidth`: full rudder
at the configured heading error, the gear rate at ± half rudder, 8× below the wave frequency,
never below 1/T), so that no law is handicapped by being slower or faster than the others'
natural choice for the hull. Where a rule below names m, n, p they are the pole-placement second
class at ω (`gains.second_class_gains`), not the product's LQR gains, so that a change to the
product's design leaves the baselines where they are.

- pypilot basic: pypilot's published default *shape* (D/P = 30 s, DD/D = 0.83 s, PR/P = 5/3) with its
  time ratios scaled by ω_ref/ω (ω_ref = 0.5 rad/s: the 12 m boat's design bandwidth, the size
  pypilot's defaults are for), and the level set so the D path, which acts on the rudder angle
  like n·α, is as stiff as the pole-placement n.
- pypilot absolute: P and D from the product's first-class pole placement (m, n), pypilot's I
  path switched on with an integral time 10/ω (its default I = 0 would leave the wind's α₁ = D/m).
- ArduPilot Rover: ANG_P = ω; FF = 1/(K·δ_max) (the Rover guide: the feed-forward alone should
  give the target rate, here from the Nomoto steady turn); rate P = p/δ_max (the second class's
  rudder per unit of rate error) and I = m/(ω·δ_max) (its integral action on α once the cascade
  is expanded); D = 0 as the default; the rate target limited to the vessel's turn rate.
  (Placing the rate loop 1.5–3× faster than ω by pole placement, the Rover guide's advice, is
  stable in calm water but goes unstable in sea state 4 on the ships: the residual wave rate
  drives the rudder into its rate limit.)
- LQG: the product's plain LQR (`lqr.design_for`: ρ = λ·τ², τ = `lqr.rate_horizon_for`, half rudder
  at the gear rate and at least 10/ω_wave, scaled by separation/15 where the product filters its rate order),
  without the product's rate filter.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from minorsky.daemon import assemble
from minorsky.daemon.comparison.baselines import (
    DEG,
    ArduRoverGains,
    PypilotAbsoluteGains,
    PypilotBasicGains,
)
from minorsky.daemon.comparison.lqg import LqgDesign, koyama_lqr
from minorsky.daemon.lqr import design_for
from minorsky.daemon.config import Config, VesselProfile
from minorsky.daemon.course_change import turn_limits_for_vessel
from minorsky.daemon.metrics import KOYAMA_RUDDER_WEIGHT

__all__ = ["Tuning", "tuning_for", "PYPILOT_REFERENCE_BANDWIDTH"]

PYPILOT_REFERENCE_BANDWIDTH = 0.5   # rad/s
ABSOLUTE_INTEGRAL_TIME = 10.0       # in units of 1/ω


@dataclass(frozen=True, slots=True)
class Tuning:
    """Every law's gains for one vessel and config."""

    omega: float
    pypilot_basic: PypilotBasicGains
    pypilot_absolute: PypilotAbsoluteGains
    ardupilot: ArduRoverGains
    lqg: LqgDesign

    def describe(self) -> dict[str, dict[str, float]]:
        basic, absolute, ardu, lqg = self.pypilot_basic, self.pypilot_absolute, self.ardupilot, self.lqg
        g = lqg.minorsky_gains
        return {
            "pypilot_basic": {"P": basic.P, "D": basic.D, "DD": basic.DD, "PR": basic.PR},
            "pypilot_absolute": {"P": absolute.P, "I": absolute.I, "D": absolute.D},
            "ardupilot": {"ANG_P": ardu.ANG_P, "RATE_MAX_deg_s": math.degrees(ardu.RATE_MAX), "FF": ardu.FF,
                          "P": ardu.P, "I": ardu.I, "IMAX": ardu.IMAX},
            "lqg": {"m": g.m, "n": g.n, "p": g.p, "rate_weight": lqg.rate_weight,
                    "slowest_pole_rad_s": lqg.bandwidth},
        }


def tuning_for(config: Config, profile: VesselProfile, *, rate_horizon: float | None = None) -> Tuning:
    hull, rudder = profile.vessel, profile.rudder
    K, T, n1 = hull.nomoto_K, hull.nomoto_T, hull.norrbin_n1
    max_angle, max_rate = math.radians(rudder.max_deg), math.radians(rudder.rate_deg_s)
    omega = assemble.design_bandwidth(config, profile, "second")
    # The baselines are scaled from the pole-placement second class at ω, not from the product's
    # LQR gains: a better product design must not move its competitors.
    poles = config.model_copy(update={"control": config.control.model_copy(update={"design": "poles", "gains": None})})
    second = assemble.gain_design(poles, profile, "second").gains
    first = assemble.gain_design(config, profile, "first").gains

    scale = PYPILOT_REFERENCE_BANDWIDTH / omega       # pypilot's time ratios, stretched to this hull
    default = PypilotBasicGains()
    d_gain = second.n / (max_rate * DEG)                # motor fraction per °/s; R·D·DEG = n
    p_gain = d_gain * (default.P / default.D) / scale
    basic = PypilotBasicGains(P=p_gain, D=d_gain, DD=d_gain * (default.DD / default.D) * scale,
                              PR=p_gain * default.PR / default.P)

    full_deg = rudder.max_deg
    abs_p = first.m / full_deg                          # command per °: range·P = m (rad/rad)
    absolute = PypilotAbsoluteGains(P=abs_p, I=abs_p * omega / ABSOLUTE_INTEGRAL_TIME, D=first.n / full_deg)

    turn_rate, _, _ = turn_limits_for_vessel(K, T, n1, max_angle, max_rate)
    ardupilot = ArduRoverGains(
        ANG_P=omega,
        RATE_MAX=min(turn_rate, math.radians(config.control.turn_rate_deg_s) * 4.0),
        FF=1.0 / (K * max_angle),
        P=second.p / max_angle,
        I=second.m / omega / max_angle,
        IMAX=1.0,
    )

    if rate_horizon is not None:
        lqg = koyama_lqr(K, T, n1, rate_weight=KOYAMA_RUDDER_WEIGHT * rate_horizon**2)
    else:  # the product's own plain LQR (the same rate horizon), without its rate filter
        lqg, _ = design_for(K, T, n1, max_angle=max_angle, max_rate=max_rate,
                            wave_frequency=config.estimator.wave_frequency_rad_s,
                            wave_filter=config.estimator.wave_filter, rudder_weight=KOYAMA_RUDDER_WEIGHT,
                            filter_horizon=assemble.filter_horizon(config))  # the bound is for the metric's λ
    return Tuning(omega, basic, absolute, ardupilot, lqg)
