"""Map a validated config and vessel profile (degrees, named units) onto the modules (SI)."""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Iterator
from contextlib import AbstractContextManager, contextmanager

from minorsky.daemon.card_lag import CardLagCompensation
from minorsky.daemon.config import WAVE_YAW_MAX_DEG, Config, ConfigError, VesselProfile
from minorsky.daemon.controller import FirstClassController, Gains, SecondClassController
from minorsky.daemon.course_change import (
    CourseReference,
    ReferenceState,
    nomoto_feedforward,
    turn_limits_for_vessel,
    turn_rate_for_radius,
)
from minorsky.daemon.gains import (
    GainDesign,
    default_bandwidth,
    first_class_gains,
    rate_lag_compensated,
    second_class_gains,
)
from minorsky.daemon.sources import CompassCorrection, ReadingMapper
from minorsky.daemon.lqr import ERROR_FILTER_GAIN_FACTORS, design_for, error_filters_for
from minorsky.daemon.noise_model import calm_water_cost
from minorsky.daemon.sea_state import CALM_HYSTERESIS, SeaStateSchedule
from minorsky.daemon.stability import Lags, UnstableGainsError, check_gains_or_raise, nomoto_to_minorsky
from minorsky.drivers.nmea0183.source import DEFAULT_MAPPING
from minorsky.drivers.sim.params import (
    DisturbanceParams,
    GearParams,
    GyrocompassParams,
    HullParams,
    MagneticCompassParams,
    RadioCompassParams,
    RateGyroParams,
    RudderSensorParams,
    SensorParams,
    SimParams,
)
from minorsky.estimation import EstimatorSettings, HeadingEstimator, NomotoModel

rad = math.radians

log = logging.getLogger(__name__)


@contextmanager
def _attributed(path: str, key: str | None, what: str) -> Iterator[None]:
    """Turn a numerical failure while building from a validated config (a Riccati equation with no
    solution, a settings check) into the ConfigError the callers handle: `check`, `run` and a SIGHUP
    reload then refuse the file with its name and key instead of dying with a traceback. A stability
    failure stays an UnstableGainsError (it has its own exit code and message)."""
    try:
        yield
    except UnstableGainsError:
        raise
    except (ValueError, ArithmeticError) as err:  # LinAlgError is a ValueError
        raise ConfigError(path, key, f"{what} ({type(err).__name__}: {err})") from err


def minorsky_form(profile: VesselProfile) -> tuple[float, float]:
    """(A, B) of the seed's normalisation A·α'' + B·α' + ρ = D (k = 1)."""
    hull = profile.vessel
    return nomoto_to_minorsky(hull.nomoto_K, hull.nomoto_T, hull.norrbin_n1)


def lags(config: Config) -> Lags:
    return Lags(heading=config.lags.heading_s, rate=config.lags.rate_s, accel=config.lags.accel_s)


def nomoto_model(profile: VesselProfile) -> NomotoModel:
    hull = profile.vessel
    return NomotoModel(K=hull.nomoto_K, T=hull.nomoto_T, n1=hull.norrbin_n1)


WAVE_SEPARATION = 8.0  # the closed loop stays this many times slower than the waves


def design_bandwidth(config: Config, profile: VesselProfile, law: str) -> float:
    """ω for the gain design: the configured one, else the fastest the rudder allows.

    Limits: full rudder at `control.full_rudder_error_deg` of heading error, the gear's rate at
    ± half rudder, and WAVE_SEPARATION below the wave encounter frequency so the wave filter
    can tell the ship's yaw from the waves'; never slower than the hull itself (1/T).
    """
    if config.control.bandwidth_rad_s is not None:
        return config.control.bandwidth_rad_s
    hull, rudder = profile.vessel, profile.rudder
    zeta = config.control.damping
    proportional = 1.0 + 2.0 * zeta if law == "second" else 1.0
    rudder_limited, _ = default_bandwidth(
        hull.nomoto_K, hull.nomoto_T, hull.norrbin_n1, max_angle=rad(rudder.max_deg), max_rate=rad(rudder.rate_deg_s),
        proportional_coeff=proportional, hull_factor=math.inf, full_rudder_error=rad(config.control.full_rudder_error_deg))
    wave_limited = config.estimator.wave_frequency_rad_s / WAVE_SEPARATION
    return max(min(rudder_limited, wave_limited), 1.0 / hull.nomoto_T)


def filter_horizon(config: Config) -> float:
    """The 'lqr' design's rate-filter horizon; 0 when the config turns the filter off
    (`rate_filter_s = 0`), so the gains are designed for a law without one."""
    return 0.0 if config.control.rate_filter_s == 0.0 else config.control.rate_filter_horizon


def lqr_design(config: Config, profile: VesselProfile, horizon_factor: float = 1.0) -> GainDesign:
    """Second-class gains from the LQR of Koyama's cost (daemon/lqr.py), checked like any other;
    `horizon_factor` scales the rate horizon of a filtered design (the sea-state schedule's levels)."""
    hull, rudder = profile.vessel, profile.rudder
    # The plain LQR for the rate horizon, and a low-pass on its rate order that cuts rudder travel
    # (lqr.design_for: the filter's time constant from the wave frequency, none for a quick hull).
    design, filter_s = design_for(
        hull.nomoto_K, hull.nomoto_T, hull.norrbin_n1, max_angle=rad(rudder.max_deg), max_rate=rad(rudder.rate_deg_s),
        wave_frequency=config.estimator.wave_frequency_rad_s, wave_filter=config.estimator.wave_filter,
        rudder_weight=config.control.rudder_weight, filter_horizon=filter_horizon(config),
        horizon_factor=horizon_factor)
    A, B = minorsky_form(profile)
    gains = design.minorsky_gains   # the plain LQR's; re-balanced only where error filters fly (`controller`)
    filters = designed_error_filters(config, design.bandwidth) if filter_s == 0.0 else (0.0, 0.0)
    if filters != (0.0, 0.0):
        margins = check_gains_or_raise(A, B, rebalanced(gains), None, "second", error_filters=filters)
    else:
        margins = check_gains_or_raise(A, B, gains, None, "second", rate_filter=filter_s)
    return GainDesign(gains, "second", design.bandwidth, math.nan, math.nan, A, B, "lqr",
                      tuple(complex(p) for p in design.poles), margins, filter_s, filters)


def rebalanced(gains: Gains) -> Gains:
    """The gains for a law behind the error filters: × ERROR_FILTER_GAIN_FACTORS (lqr.error_filters_for)."""
    km, kn, kp = ERROR_FILTER_GAIN_FACTORS
    return Gains(gains.m * km, gains.n * kn, gains.p * kp)


def designed_error_filters(config: Config, loop_bandwidth: float) -> tuple[float, float]:
    """The 'lqr' design's low-passes on α and α' (lqr.error_filters_for): none when the estimator
    has no wave filter, when the config turns them off (`control.error_filters = false`), or when it
    sets a rate filter by hand (`control.rate_filter_s` > 0: one filter on the law, not both)."""
    if not config.control.error_filters or not config.estimator.wave_filter or (config.control.rate_filter_s or 0.0) > 0.0:
        return 0.0, 0.0
    return error_filters_for(config.estimator.wave_frequency_rad_s, loop_bandwidth)


ERROR_FILTER_SHORTENING = 0.1   # the share the error filters are shortened by, step by step, for transmission lags


def error_filters_within_lags(config: Config, profile: VesselProfile, plain: Gains) -> tuple[tuple[float, float], Gains]:
    """The error filters flown and the gains that go with them: the designed filters, shortened (in
    steps of a tenth) until the loop with the configured transmission lags (T1 at least a listed
    magnetic compass's card lag, unless it is compensated) and the re-balanced gains passes the stability check at every share
    of them; if no share does, none and `plain` (the gains as designed, with the rate-lag
    compensation). The filters add lag to the heading path: with T1 = 1 s and T2 = 0.5 s the fast
    boat's loop fails the check past 30 % of them, which the design without lags cannot know."""
    if config.control.gains is not None or config.control.design != "lqr":
        return (0.0, 0.0), plain
    with _designing(config, profile):
        design = lqr_design(config, profile)
    filters = design.error_filters
    if filters == (0.0, 0.0):
        return filters, plain
    # Re-balanced before the T2 compensation, as designed gains always are (p += n·T2 on the flown n).
    gains = rate_lag_compensated(rebalanced(design.gains), config.lags.rate_s)
    A, B = minorsky_form(profile)
    configured = lags(config)
    checked = [configured]
    if card_lag_compensation(config) is None and "magnetic" in config.daemon.heading_sources \
            and config.lags.magnetic_card_s > configured.heading:
        # The card's damping delays the heading like T1 while it steers (a fail-over may hand it the
        # helm): on the fast boat with the 2 s card the filtered loop swung by ±16° after a fail-over.
        # Compensated, the card is no lag while the gyro is trusted, and the law holds the filters
        # while it steers without one (ControlInput.heading_lagged).
        checked.append(Lags(config.lags.magnetic_card_s, configured.rate, configured.accel))
    why = "the configured transmission lags" + (
        " and the listed magnetic compass's card lag (lags.magnetic_card_s, uncompensated)" if len(checked) > 1 else "")
    steps = round(1.0 / ERROR_FILTER_SHORTENING)
    for k in range(steps, 0, -1):
        share = k / steps
        trial = (filters[0] * share, filters[1] * share)
        try:
            for lagged in checked:
                check_gains_or_raise(A, B, gains, lagged, "second", error_filters=trial)
        except UnstableGainsError:
            continue
        if k < steps:
            log.warning("error filters shortened to %.0f%% (α %.3g s, α' %.3g s) for %s", 100 * share, *trial, why)
        return trial, gains
    log.warning("no error filters: with %s the loop fails the stability check with any share of them; the plain "
                "design's gains fly", why)
    return (0.0, 0.0), plain


def error_filters(config: Config, profile: VesselProfile) -> tuple[float, float]:
    """The second class's low-passes on α and α' (s): the 'lqr' design's (explicit gains and the
    pole placement have none)."""
    if config.control.gains is not None or config.control.design != "lqr":
        return 0.0, 0.0
    with _designing(config, profile):
        return lqr_design(config, profile).error_filters


def _designing(config: Config, profile: VesselProfile) -> AbstractContextManager[None]:
    """Attribute a failure of the gains to `[control.gains]` when they are given, else to the design
    on this vessel (whose numbers are in its own file)."""
    if config.control.gains is not None:
        return _attributed(config.source, "control.gains", "the configured gains cannot be flown")
    hull, rudder = profile.vessel, profile.rudder
    return _attributed(config.source, "control.design",
                       f"the '{config.control.design}' gain design has no solution for the vessel in {profile.source} "
                       f"(nomoto_K = {hull.nomoto_K:g}, nomoto_T = {hull.nomoto_T:g}, "
                       f"rudder rate_deg_s = {rudder.rate_deg_s:g}, max_deg = {rudder.max_deg:g})")


def gain_design(config: Config, profile: VesselProfile, law: str) -> GainDesign:
    """The configured design on the Nomoto model (raises UnstableGainsError if it fails).

    The first class is always pole-placed: the LQR optimum is a rate law (the second class).
    """
    with _designing(config, profile):
        if law == "second" and config.control.design == "lqr":
            return lqr_design(config, profile)
        hull, rudder = profile.vessel, profile.rudder
        design = first_class_gains if law == "first" else second_class_gains
        return design(
            hull.nomoto_K,
            hull.nomoto_T,
            hull.norrbin_n1,
            max_angle=rad(rudder.max_deg),
            max_rate=rad(rudder.rate_deg_s),
            omega=design_bandwidth(config, profile, law),
            zeta=config.control.damping,
        )


def gains(config: Config, profile: VesselProfile, law: str) -> Gains:
    """Explicit gains from the config, else the pole-placement design."""
    if config.control.gains is not None:
        g = config.control.gains
        with _designing(config, profile):
            return Gains(m=g.m, n=g.n, p=g.p)
    return gain_design(config, profile, law).gains


def rate_filter(config: Config, profile: VesselProfile) -> float:
    """The second-class rate-order filter (s): the configured one, else the 'lqr' design's
    (explicit gains and the pole placement have none)."""
    if config.control.rate_filter_s is not None:
        return config.control.rate_filter_s
    if config.control.gains is not None or config.control.design != "lqr":
        return 0.0
    with _designing(config, profile):
        return lqr_design(config, profile).rate_filter


SEA_STATE_STEP = 0.25   # between the sea-state schedule's horizon factors


class LevelRefused(ValueError):
    """A sea-state level that cannot fly: its design wants another rate filter than the one flown."""


def sea_state_schedule(config: Config, profile: VesselProfile, designed: Gains,
                       filter_s: float) -> SeaStateSchedule | None:
    """The second class's gain sets for heavier seas and calm water (daemon/sea_state.py), or None:
    off in the config, gains by hand, the 'poles' design, or no rate filter (a quick hull, whose
    horizon is not the filtered one). Each level is designed like the base one (with the rate-lag
    compensation) and checked with the lags, the filter and its fade-in; a level that fails, and
    the ones above it, are left out with a warning. The calm level: `calm_level`."""
    c = config.control
    if not c.sea_state_schedule or c.gains is not None or c.design != "lqr" or filter_s <= 0.0:
        return None
    if lqr_design(config, profile).rate_filter <= 0.0:
        return None
    A, B = minorsky_form(profile)

    def checked_level(factor: float) -> Gains:
        design = lqr_design(config, profile, factor)
        if design.rate_filter != filter_s:  # designed for another filter than the one flown: not this level
            raise LevelRefused(f"designed for a {design.rate_filter:.3g} s filter, {filter_s:.3g} s flies")
        level = rate_lag_compensated(design.gains, config.lags.rate_s)
        check_gains_or_raise(A, B, level, lags(config), "second", filter_s, fade_in=c.rate_filter_fade_in_s > 0.0)
        return level

    factors, sets = [1.0], [designed]
    steps = int(math.floor((c.sea_state_max_factor - 1.0) / SEA_STATE_STEP + 1e-9))
    for k in range(1, steps + 1):
        factor = 1.0 + k * SEA_STATE_STEP
        try:
            level = checked_level(factor)
        except (UnstableGainsError, LevelRefused) as err:
            log.warning("sea-state schedule: no rate horizon × %.2f or longer (%s)", factor, err)
            break
        factors.append(factor)
        sets.append(level)
    calm = calm_level(config, profile, filter_s, checked_level)
    if calm is None:
        return SeaStateSchedule(rad(c.sea_state_reference_deg), tuple(factors), tuple(sets))
    return SeaStateSchedule(rad(c.sea_state_reference_deg), (c.sea_state_calm_factor, *factors), (calm, *sets),
                            calm_below=rad(config.estimator.wave_yaw_deg) * CALM_MARGIN)


CALM_MARGIN = 1.05   # σ_w within 5 % of the estimator's floor counts as calm water


def calm_level(config: Config, profile: VesselProfile, filter_s: float,
               checked_level: Callable[[float], Gains]) -> Gains | None:
    """The calm-water level's gains (`control.sea_state_calm_factor` × the horizon), or None.

    Only when the estimator learns σ_w above its floor (`wave_yaw_tracking` without ω0 tracking:
    otherwise σ_w at the floor says nothing about the sea), when that floor is calm water (below
    `sea_state_reference_deg` with both margins, so it never stands in for a heavier sea's level),
    and only where the linear model with the configured sensor noise (daemon/noise_model.
    calm_water_cost; no lags in it, so the gains are compared before the T2 compensation) predicts
    a lower steady J for the shorter horizon than for the design's: the frigate and the Mariner,
    not the tanker, whose compass noise through its large p is what limits it in calm water. A
    level that cannot be designed, predicted or checked is left out with a log line; the rest of
    the schedule flies."""
    c, est = config.control, config.estimator
    factor = c.sea_state_calm_factor
    if factor >= 1.0 or not est.wave_yaw_tracking or est.wave_tracking:
        return None
    if rad(est.wave_yaw_deg) * CALM_MARGIN * CALM_HYSTERESIS >= rad(c.sea_state_reference_deg):
        log.info("sea-state schedule: no calm-water level (the wave model's floor, %g°, is not below the "
                 "schedule's reference, %g°)", est.wave_yaw_deg, c.sea_state_reference_deg)
        return None
    hull = profile.vessel
    settings = estimator(config, profile).settings
    costs = {}
    try:
        for f in (factor, 1.0):
            design = lqr_design(config, profile, f)
            if design.rate_filter != filter_s:
                raise LevelRefused(f"designed for a {design.rate_filter:.3g} s filter, {filter_s:.3g} s flies")
            costs[f] = calm_water_cost(hull.nomoto_K, hull.nomoto_T, hull.norrbin_n1, design.gains, filter_s,
                                       settings, rudder_weight=c.rudder_weight)
        if not costs[factor] < costs[1.0]:
            log.info("sea-state schedule: no calm-water level (predicted steady J %.4f deg² at × %g against %.4f "
                     "as designed: the sensors' noise, not the sea, limits this hull)", costs[factor], factor, costs[1.0])
            return None
        return checked_level(factor)
    except (UnstableGainsError, LevelRefused, ValueError) as err:   # LinAlgError is a ValueError
        log.warning("sea-state schedule: no calm-water level × %.2f (%s)", factor, err)
        return None


def controller(config: Config, profile: VesselProfile, law: str) -> SecondClassController | FirstClassController:
    limits = {"max_angle": rad(profile.rudder.max_deg), "max_rate": rad(profile.rudder.rate_deg_s)}
    with _designing(config, profile):
        if law == "first":
            return FirstClassController(gains(config, profile, law), **limits)
        designed = gains(config, profile, law)
        if config.control.gains is None:  # a designed law undoes the configured rate lag T2 (explicit gains: as given)
            designed = rate_lag_compensated(designed, config.lags.rate_s)
        filter_s = rate_filter(config, profile)
        schedule = sea_state_schedule(config, profile, designed, filter_s)
        # A quick hull's error filters, and the gains re-balanced for them where they fly.
        filters, designed = error_filters_within_lags(config, profile, designed)
        return SecondClassController(designed, **limits, rate_filter=filter_s,
                                     rate_filter_fade_in=config.control.rate_filter_fade_in_s,
                                     schedule=schedule, error_filters=filters,
                                     error_filter_full_sea=rad(config.control.error_filters_full_sea_deg))


def course_reference(config: Config, profile: VesselProfile) -> CourseReference:
    """Turn-rate, acceleration and jerk limits the Nomoto feedforward can meet with a third of
    the rudder, so a course change is steered by the model rather than by the error."""
    hull, rudder = profile.vessel, profile.rudder
    with _attributed(config.source, "control", f"no course-change limits for the vessel in {profile.source}"):
        vessel_rate, vessel_accel, vessel_jerk = turn_limits_for_vessel(
            hull.nomoto_K, hull.nomoto_T, hull.norrbin_n1, rad(rudder.max_deg), rad(rudder.rate_deg_s))
        if config.control.turn_radius_m is not None:
            preset = turn_rate_for_radius(hull.speed_mps, config.control.turn_radius_m)
        else:
            preset = rad(config.control.turn_rate_deg_s)
        turn_rate = min(preset, vessel_rate)
        turn_accel = vessel_accel if config.control.turn_accel_deg_s2 is None else rad(config.control.turn_accel_deg_s2)
        return CourseReference(max_turn_rate=turn_rate, max_turn_accel=turn_accel, max_turn_jerk=vessel_jerk)


def feedforward(profile: VesselProfile):  # -> Feedforward
    hull = profile.vessel

    def rudder_for(reference: ReferenceState) -> tuple[float, float]:
        return nomoto_feedforward(hull.nomoto_K, hull.nomoto_T, hull.norrbin_n1, reference)

    return rudder_for


def estimator(config: Config, profile: VesselProfile, initial_gyro_bias: float = 0.0) -> HeadingEstimator:
    """The Kalman filter; `initial_gyro_bias` is a learned bias from an earlier run (rad/s)."""
    with _attributed(config.source, "estimator", f"the estimator cannot be built for the vessel in {profile.source}"):
        est = config.estimator
        settings = EstimatorSettings(
            heading_std=rad(est.heading_noise_deg),
            rate_std=rad(est.rate_noise_deg_s),
            rudder_std=rad(est.rudder_noise_deg),
            yaw_accel_noise=est.yaw_accel_psd,
            initial_rate_std=rad(est.initial_rate_std_deg_s),
            initial_disturbance_std=rad(min(est.initial_disturbance_deg, est.initial_disturbance_yaw_accel_deg_s2
                                            * profile.vessel.nomoto_T / profile.vessel.nomoto_K)),
            # ∝ T: the Kalman scan in docs/steering-benchmark.md (J is lowest near 1e-5·T on all four hulls).
            disturbance_noise=est.disturbance_psd_per_T * profile.vessel.nomoto_T,
            gate=est.gate_chi2,
            soft_gate=est.soft_gate_chi2,
            wave_filter=est.wave_filter,
            wave_frequency=est.wave_frequency_rad_s,
            wave_damping=est.wave_damping,
            wave_yaw_std=rad(est.wave_yaw_start_deg if est.wave_yaw_tracking else est.wave_yaw_deg),
            wave_adaptation=est.wave_tracking or est.wave_yaw_tracking,
            wave_frequency_adaptation=est.wave_tracking,
            wave_yaw_margin=est.wave_yaw_margin if est.wave_yaw_tracking else 1.0,
            # Yaw tracking alone only raises σ_w above wave_yaw_deg: a wave model that is too wide costs
            # the ships little, one that is too narrow lets the wave yaw into the rudder (see the docs).
            **({"wave_yaw_std_limits": (rad(est.wave_yaw_deg), rad(WAVE_YAW_MAX_DEG))}
               if est.wave_yaw_tracking and not est.wave_tracking else {}),
            initial_gyro_bias=initial_gyro_bias,
            drift_floor=rad(est.bias_drift_deg),  # 0: the drift check off
            drift_sources=frozenset({"gyrocompass", "magnetic"}),
            # A magnetic compass read through an uncompensated card: its turn against the gyro's through
            # the card's lag (compensated, the reading mapper has taken the lag out already).
            drift_card_lags=((("magnetic", config.lags.magnetic_card_s),)
                             if "magnetic" in config.daemon.heading_sources and config.lags.magnetic_card_s > 0.0
                             and card_lag_compensation(config) is None else ()),
            # No card's lag: watched in a turn too, if asked (an unconfigured lag there is a false drift).
            drift_in_turns=frozenset({"gyrocompass"}) if est.bias_drift_in_turns else frozenset(),
            # Back-dated readings (known latency) must stay within the filter's retrodiction window.
            max_reading_age=max(1.0, 2.0 * heading_latency(config) + 0.5),
        )
        return HeadingEstimator(nomoto_model(profile), settings)


def heading_latency(config: Config) -> float:
    """The heading's known delay (s): the configured transmission lag T1, plus the simulated
    gyrocompass's own latency when the simulated vessel is the instrument."""
    instrument = config.sim.gyrocompass.latency_s if config.daemon.drivers == "sim" else 0.0
    return config.lags.heading_s + instrument


def reading_mapper(config: Config) -> ReadingMapper:
    magnetic = config.sim.magnetic
    return ReadingMapper(
        CompassCorrection(
            deviation=tuple(rad(c) for c in magnetic.deviation_deg),  # type: ignore[arg-type]
            variation=rad(magnetic.variation_deg),
        ),
        latency={"gyrocompass": heading_latency(config)},
        noise=source_noise(config),
        card=card_lag_compensation(config),
    )


def card_lag_compensation(config: Config) -> CardLagCompensation | None:
    """The magnetic card's lag taken out with the rate gyro, when a magnetic compass is listed and its
    card has a lag (lags.magnetic_card_s) — "auto": when it is the only heading source
    (lags.magnetic_card_compensation)."""
    lags_, sources = config.lags, config.daemon.heading_sources
    mode = lags_.magnetic_card_compensation
    wanted = mode == "on" or (mode == "auto" and sources == ["magnetic"])
    if not (wanted and lags_.magnetic_card_s > 0.0 and "magnetic" in sources):
        return None
    return CardLagCompensation(lags_.magnetic_card_s, config.daemon.rate_timeout_s)


def source_noise(config: Config) -> dict[str, float]:
    """Measurement noise per reading key (rad, rad/s), as each NMEA instrument declares it."""
    noise: dict[str, float] = {}
    for source in config.daemon.nmea:
        for key in (source.sentences or DEFAULT_MAPPING).values():
            if key in ("gyrocompass", "magnetic") and source.heading_noise_deg is not None:
                noise[key] = rad(source.heading_noise_deg)
            elif key == "rate_gyro" and source.rate_noise_deg_s is not None:
                noise[key] = rad(source.rate_noise_deg_s)
    if config.daemon.mavlink is not None:  # a flight controller's EKF heading and yaw rate
        from minorsky.drivers.mavlink.settings import reading_noise
        noise.update(reading_noise(config.daemon.mavlink))
    return noise


def sim_params(config: Config, profile: VesselProfile) -> SimParams:
    hull, rudder, sim = profile.vessel, profile.rudder, config.sim
    return SimParams(
        hull=HullParams(
            nomoto_K=hull.nomoto_K,
            nomoto_T=hull.nomoto_T,
            norrbin_n1=hull.norrbin_n1,
            norrbin_n3=hull.norrbin_n3,
            nomoto_T1=hull.nomoto_T1,
            nomoto_T2=hull.nomoto_T2,
            nomoto_T3=hull.nomoto_T3,
            speed=hull.speed_mps,
            length=hull.length_m,
        ),
        gear=GearParams(
            steering=rudder.steering,
            max_angle=rad(rudder.max_deg),
            max_rate=rad(rudder.rate_deg_s),
            servo_time_constant=sim.gear.servo_time_constant_s,
            deadband=rad(sim.gear.deadband_deg),
        ),
        disturbances=DisturbanceParams(
            wind_rudder=rad(sim.wind_rudder_deg),
            wind_step_time=sim.wind_step_time_s,
            gauss_markov_std=rad(sim.gauss_markov_rudder_deg),
            gauss_markov_time_constant=sim.gauss_markov_time_constant_s,
            sea_state=sim.sea_state,
            wave_encounter_angle=rad(sim.wave_direction_deg),
        ),
        sensors=SensorParams(
            gyrocompass=GyrocompassParams(
                enabled=sim.gyrocompass.enabled,
                noise_std=rad(sim.gyrocompass.noise_deg),
                resolution=rad(sim.gyrocompass.resolution_deg),
                rate_hz=sim.gyrocompass.rate_hz,
                latency=sim.gyrocompass.latency_s + config.lags.heading_s,
            ),
            magnetic=MagneticCompassParams(
                enabled=sim.magnetic.enabled,
                noise_std=rad(sim.magnetic.noise_deg),
                deviation=tuple(rad(c) for c in sim.magnetic.deviation_deg),  # type: ignore[arg-type]
                variation=rad(sim.magnetic.variation_deg),
                lag_time_constant=sim.magnetic.lag_s,
                rate_hz=sim.magnetic.rate_hz,
            ),
            radio_compass=RadioCompassParams(
                enabled=sim.radio_compass.enabled,
                noise_std=rad(sim.radio_compass.noise_deg),
                rate_hz=sim.radio_compass.rate_hz,
                beacon_north=sim.radio_compass.beacon_north_m,
                beacon_east=sim.radio_compass.beacon_east_m,
            ),
            rate_gyro=RateGyroParams(
                enabled=sim.rate_gyro.enabled,
                noise_std=rad(sim.rate_gyro.noise_deg_s),
                bias=rad(sim.rate_gyro.bias_deg_s),
                bias_random_walk=rad(sim.rate_gyro.bias_random_walk_deg_s_sqrt_s),
                rate_hz=sim.rate_gyro.rate_hz,
            ),
            rudder_angle=RudderSensorParams(
                enabled=sim.rudder_sensor.enabled,
                noise_std=rad(sim.rudder_sensor.noise_deg),
                rate_hz=sim.rudder_sensor.rate_hz,
            ),
        ),
        initial_heading=rad(sim.initial_heading_deg),
    )
