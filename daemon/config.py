"""Configuration: TOML files validated on load, every tunable self-describing (units, range, default).

A bad file gives one `ConfigError` naming the file, the key and the reason; nothing is half-applied.
Keys end in their unit (`_deg`, `_deg_s`, `_s`, `_hz`, `_m`); everything is converted to SI where
the config is mapped onto the modules (`daemon/assemble.py`).
"""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any, Literal

from pydantic import ConfigDict, Field, PrivateAttr, ValidationError, model_validator

from minorsky.daemon.schema import Strict
from minorsky.daemon.telemetry.settings import ZenohSection
from minorsky.drivers.mavlink.settings import MavlinkSection
from minorsky.drivers.n2k.settings import CanSection


class ConfigError(Exception):
    """A config or vessel file that cannot be used, with the file, the key and the reason."""

    def __init__(self, path: Path | str, key: str | None, reason: str) -> None:
        self.path = str(path)
        self.key = key
        self.reason = reason
        where = f"{self.path}: {key}" if key else self.path
        super().__init__(f"{where}: {reason}")


_Strict = Strict  # unknown keys are errors; see daemon/schema.py


# --- vessel profile (config/vessels/NAME.toml) -------------------------------------------------


class HullSection(_Strict):
    name: str = Field(description="what the profile describes")
    length_m: float = Field(160.9, gt=0, le=500, description="length between perpendiculars, m")
    speed_mps: float = Field(gt=0, le=40, description="speed the Nomoto parameters hold at, m/s")
    # Lower bounds well below any hull (a loaded VLCC has K ≈ 0.05 1/s, a planing boat T ≈ 1 s) but
    # far above where the gain design's Riccati solution stops existing (K, T ≈ 1e-10).
    nomoto_K: float = Field(ge=1e-3, le=20, description="rudder gain K, 1/s")
    nomoto_T: float = Field(ge=0.1, le=2000, description="first-order time constant T, s")
    nomoto_T1: float | None = Field(None, gt=0, le=2000, description="second order: T1, s")
    nomoto_T2: float | None = Field(None, gt=0, le=2000, description="second order: T2, s")
    nomoto_T3: float | None = Field(None, ge=0, le=2000, description="second order: rudder lead T3, s")
    norrbin_n1: float = Field(1.0, ge=-2, le=2, description="+1 course-stable, −1 course-unstable")
    norrbin_n3: float = Field(0.0, ge=0, le=1e4, description="Norrbin cubic coefficient, s² (r in rad/s)")

    @model_validator(mode="after")
    def _second_order_complete(self) -> HullSection:
        if (self.nomoto_T1 is None) != (self.nomoto_T2 is None):
            raise ValueError("nomoto_T1 and nomoto_T2 go together (second-order model)")
        if self.norrbin_n1 == 0.0:
            raise ValueError("norrbin_n1 = 0 leaves no linear yaw damping; use +1 or −1")
        return self


class RudderSection(_Strict):
    max_deg: float = Field(35.0, gt=0, le=60, description="rudder angle limit, deg each side")
    # SOLAS asks ≥ 2.3°/s; below 0.1°/s no gain design can be solved (LQR: no finite solution).
    rate_deg_s: float = Field(2.5, ge=0.1, le=60, description="steering gear rate limit, deg/s")
    steering: Literal["rate", "angle"] = Field("rate", description="what the gear takes")


class VesselProfile(_Strict):
    vessel: HullSection
    rudder: RudderSection = RudderSection()
    # The file it was read from, so that an error found only when the profile is assembled names it.
    _source: str = PrivateAttr("<vessel>")

    @property
    def source(self) -> str:
        return self._source


# --- the main config (config/default.toml) -----------------------------------------------------


GAIN_LIMIT = 1e6  # |gain| above this is a typo, and its products overflow the stability conditions


class GainsSection(_Strict):
    # nan/inf pass a plain float; the controller refuses them only when it is built (a crash at run).
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    m: float = Field(ge=-GAIN_LIMIT, le=GAIN_LIMIT, description="α gain: 1/s (second class), rad/rad (first class)")
    n: float = Field(ge=-GAIN_LIMIT, le=GAIN_LIMIT, description="α' gain: dimensionless (second class), s (first class)")
    p: float = Field(ge=-GAIN_LIMIT, le=GAIN_LIMIT, description="α'' gain: s (second class), s² (first class)")


class ControlSection(_Strict):
    law: Literal["second", "first"] = Field("second", description="Minorsky's class of control")
    design: Literal["lqr", "poles"] = Field(
        "lqr", description="gain design: 'lqr' the optimum of Koyama's cost (second class), 'poles' pole placement"
    )
    rudder_weight: float = Field(
        0.1, gt=0, le=10, description="λ of Koyama's cost mean(α² + λ·δ²) the 'lqr' design minimises"
    )
    rate_filter_horizon: float = Field(
        2.0, ge=0, le=20, description="'lqr' design: time constant of the low-pass on the rate order in units "
        "of 1/ω_wave (2: corner at half the wave frequency), cutting rudder travel; 0: no filter. None is "
        "designed when the waves are less than 5× faster than the loop"
    )
    rate_filter_s: float | None = Field(
        None, ge=0, le=60, description="time constant of the low-pass on the second-class rate order, s "
        "(None: the 'lqr' design's, else 0 = off)"
    )
    error_filters: bool = Field(
        True, description="'lqr' design on a quick hull (waves less than 5× faster than the loop, so no rate filter): "
        "low-pass the heading error and its rate in front of the law (time constants from the loop's bandwidth, "
        "fading in with rate_filter_fade_in_s) and re-balance the gains for their lag, for a quieter rudder"
    )
    error_filters_full_sea_deg: float = Field(
        4.0, ge=0, le=30, description="with error_filters: the wave model's σ_w (wave_yaw_margin × the RMS wave yaw it "
        "learns) at and above which the filters are whole; in a calmer sea their time constants scale with σ_w, deg "
        "(0: always whole)"
    )
    rate_filter_fade_in_s: float = Field(
        60.0, ge=0, le=600, description="after AUTO is engaged (and after a reload while engaged) the rate "
        "filter's time constant grows from 0 "
        "to its value over this time, s (0: filtered at once): the engage transient is answered without the "
        "filter's lag"
    )
    sea_state_schedule: bool = Field(
        True, description="'lqr' design with a rate filter: in a heavier sea (the wave yaw the estimator learns) "
        "fly the gains of a longer rate horizon, for a quieter rudder"
    )
    sea_state_reference_deg: float = Field(
        2.0, gt=0, le=20, description="with sea_state_schedule: the wave model's RMS yaw (wave_yaw_margin × the "
        "measured) up to which the designed gains fly; above it the horizon grows as √(σ_w/this)"
    )
    sea_state_max_factor: float = Field(
        2.0, ge=1, le=4, description="with sea_state_schedule: the longest rate horizon, as a multiple of the "
        "designed one (levels every 0.25)"
    )
    sea_state_calm_factor: float = Field(
        0.5, ge=0.25, le=1, description="with sea_state_schedule and wave_yaw_tracking: the rate horizon, as a "
        "multiple of the designed one, while the learned wave yaw is at its floor (calm water); only for a hull "
        "whose sensors' noise allows it (predicted at start-up; 1: no calm level)"
    )
    rate_hz: float = Field(20.0, ge=10, le=50, description="control tick rate, Hz")
    bandwidth_rad_s: float | None = Field(
        None, gt=0, le=5, description="'poles' design: closed-loop natural frequency, rad/s (None: from the vessel)"
    )
    damping: float = Field(0.9, ge=0.3, le=2.0, description="'poles' design: closed-loop damping ratio")
    full_rudder_error_deg: float = Field(
        2.5, gt=0, le=45, description="heading error that asks for full rudder in the gain design, deg"
    )
    gains: GainsSection | None = Field(None, description="explicit gains instead of the design")
    turn_rate_deg_s: float = Field(0.5, gt=0, le=20, description="rate of turn for course changes, deg/s")
    turn_radius_m: float | None = Field(
        None, gt=0, le=100_000, description="turn radius for course changes instead of a rate, m (r = U/R)"
    )
    turn_accel_deg_s2: float | None = Field(
        None, gt=0, le=20, description="angular acceleration into a turn, deg/s² (None: from the vessel)"
    )


class LagsSection(_Strict):
    heading_s: float = Field(0.0, ge=0, le=10, description="transmission lag T1 of the heading, s")
    rate_s: float = Field(0.0, ge=0, le=10, description="transmission lag T2 of the rate, s")
    accel_s: float = Field(0.0, ge=0, le=10, description="transmission lag T3 of the acceleration, s")
    magnetic_card_s: float = Field(
        2.0, ge=0, le=30, description="a magnetic compass's card (or fluxgate) damping, s: with a magnetic compass "
        "among the heading sources, the error filters of a quick hull are shortened for it as for a heading lag "
        "T1 (the larger of the two); 0: a card without lag"
    )
    magnetic_card_compensation: Literal["off", "auto", "on"] = Field(
        "off", description="take the card's lag (magnetic_card_s) out of the magnetic heading with the rate gyro: "
        "heading + τ × the gyro's rate through the same lag (12 m boat steering by a 2 s card, SS4: J −60 %, rudder "
        "travel −70 %); the error filters then fly beside the magnetic compass and are held while it steers without a "
        "trusted gyro. auto: when it is the only heading source; on: also beside a gyrocompass. Off by default: with "
        "it a gyro stuck at a large rate took the boat further off course before it was found (docs/steering-benchmark.md)"
    )


WAVE_YAW_MAX_DEG = 20.0  # the top of the range wave_yaw_tracking learns in (assemble.estimator)


class EstimatorSection(_Strict):
    wave_filter: bool = Field(True, description="estimate wave-frequency yaw so the rudder ignores it")
    wave_frequency_rad_s: float = Field(0.95, gt=0.05, le=5, description="dominant wave encounter frequency, rad/s")
    wave_damping: float = Field(
        0.1, gt=0, le=1, description="relative damping of the wave model; a quick hull (Nomoto T under "
        "~10/ω_wave) does better in a seaway with 0.5 (bench, 12 m boat: SS4 J −60 %, SS6 −35 %) and "
        "answers a sudden wind step more slowly (J +35 %)"
    )
    wave_yaw_deg: float = Field(
        1.0, gt=0, le=30, description="RMS of the wave-frequency yaw the wave model assumes, deg; with "
        "wave_yaw_tracking the least it assumes (the learned value is only ever raised above it)"
    )
    wave_tracking: bool = Field(
        False, description="track the wave frequency and height from the readings (for an unknown seaway)"
    )
    wave_yaw_tracking: bool = Field(
        True, description="learn the RMS wave-frequency yaw online from the compass residual (averaged over "
        "60 s, retuned every 15 s) and set the wave model's to wave_yaw_margin × it, within wave_yaw_deg … 20° "
        "(so wave_yaw_deg ≤ 20 with it); "
        "the wave frequency stays as configured"
    )
    wave_yaw_margin: float = Field(
        2.0, ge=1, le=5, description="with wave_yaw_tracking: the wave model's RMS yaw is this × the measured RMS "
        "(dimensionless; the narrow wave model under-states a broad sea's flanks)"
    )
    wave_yaw_start_deg: float = Field(
        2.0, gt=0, le=20, description="with wave_yaw_tracking: the wave model's RMS yaw until the first estimate "
        "(~18 s), deg; a wide start costs little, a narrow one lets the first minute's wave yaw into the rudder"
    )
    gate_chi2: float = Field(
        100.0, gt=1, le=1000, description="innovation gate: a reading with y²/S above this is rejected (1 dof χ²; "
        "100 is a 10σ innovation: a spike, a swapped or jammed sensor)"
    )
    soft_gate_chi2: float = Field(
        10.83, gt=1, le=1000, description="above this (up to gate_chi2) a reading's variance is raised so that its "
        "y²/S is this: a bounded update (1 dof χ²; 10.83 is p = 0.001). A seaway's large wave groups pass it; "
        "equal to gate_chi2 rejects them instead, as before. With gate_chi2 set and this not, it equals gate_chi2. "
        "The daemon uses the soft zone only while fewer than two listed compasses are healthy"
    )
    bias_drift_deg: float = Field(
        0.5, ge=0, le=5, description="re-learn the rate gyro's bias when a compass's innovation ramps on a steady "
        "course: its 5 s mean past this and 3 × its own RMS for 2.5 s, and growing, deg; 0: off. A step in a "
        "gyro's bias (a knock, a temperature change) otherwise runs the gyro-integrated heading off the compass "
        "(0.3°/s: the Mariner 34° off course, the tanker circling, with the compass healthy)"
    )
    bias_drift_in_turns: bool = Field(
        False, description="with bias_drift_deg: watch a gyrocompass's innovation in turns too (a gyro bias step "
        "mid-turn found in the turn: Mariner +0.3°/s in a 60° change 17° → 0.9° off). Only where the "
        "gyrocompass's latency is known and configured (lags.heading_s): an unconfigured ~2 s lag (a smoothed "
        "satellite compass, a slow multiplexer) re-learned the bias back and forth in a quick hull's calm-water "
        "turns and set it yawing ±6°"
    )
    heading_noise_deg: float = Field(0.2, gt=0, le=20, description="heading measurement noise, deg")
    rate_noise_deg_s: float = Field(0.05, gt=0, le=10, description="rate gyro noise, deg/s")
    rudder_noise_deg: float = Field(0.2, gt=0, le=10, description="rudder feedback noise, deg")
    disturbance_psd_per_T: float = Field(
        5e-6, gt=0, le=1, description="random-walk PSD of the equivalent-rudder disturbance per second of the "
        "hull's Nomoto T, rad²/s² (q_d = value·T rad²/s): a slow hull shows a disturbance change only slowly, "
        "so its filter needs a faster walk to follow one"
    )
    initial_rate_std_deg_s: float = Field(
        0.6, gt=0, le=20, description="prior std of the rate of turn when the filter starts, deg/s; the first "
        "gyro reading is mostly wave rate (0.5–1°/s in sea state 4), which a wide prior books as a turn"
    )
    initial_disturbance_deg: float = Field(
        10.0, gt=0, le=35, description="prior std of the disturbance (equivalent rudder, e.g. weather helm) when "
        "the filter starts, deg"
    )
    initial_disturbance_yaw_accel_deg_s2: float = Field(
        2.0, gt=0, le=100, description="caps that prior at the disturbance that gives this yaw acceleration "
        "(K·δ_d/T), deg/s²: on a quick hull (small T/K) a 10° prior lets the first wave-rate readings pass for "
        "a big disturbance and the autopilot steers for it (bench startup cells: fast boat max |α| 35° → 13°)"
    )
    yaw_accel_psd: float = Field(
        2e-9, ge=0, le=1e-3, description="process-noise PSD on the yaw acceleration, rad²/s³ (unmodelled yaw "
        "moments beyond the disturbance random walk); lower gives a smoother rate estimate"
    )

    @model_validator(mode="before")
    @classmethod
    def _one_gate_when_only_the_gate_is_given(cls, data: Any) -> Any:
        # A config (or a recording) written before the soft gate that sets gate_chi2 keeps its
        # meaning: one gate, readings past it rejected. Both default: the two levels.
        if isinstance(data, dict) and "gate_chi2" in data and "soft_gate_chi2" not in data:
            data = {**data, "soft_gate_chi2": data["gate_chi2"]}
        return data

    @model_validator(mode="after")
    def _soft_gate_inside_gate(self) -> EstimatorSection:
        if self.soft_gate_chi2 > self.gate_chi2:
            raise ValueError(f"soft_gate_chi2 ({self.soft_gate_chi2:g}) must be at most gate_chi2 "
                             f"({self.gate_chi2:g}): readings between the two are down-weighted, above gate_chi2 rejected")
        return self

    @model_validator(mode="after")
    def _learned_range_not_empty(self) -> EstimatorSection:
        # Yaw tracking learns within wave_yaw_deg … 20°: a larger floor leaves it no range at all.
        if self.wave_yaw_tracking and not self.wave_tracking and self.wave_yaw_deg > WAVE_YAW_MAX_DEG:
            raise ValueError(f"wave_yaw_deg ({self.wave_yaw_deg:g}) must be at most {WAVE_YAW_MAX_DEG:g} with "
                             f"wave_yaw_tracking: it is the floor of the range (up to {WAVE_YAW_MAX_DEG:g}°) "
                             "the tracking learns in")
        return self


class SimGearSection(_Strict):
    servo_time_constant_s: float = Field(0.3, ge=0, le=10, description="servo lag of the steering gear, s")
    deadband_deg: float = Field(0.0, ge=0, le=5, description="deadband of an angle-order gear, deg")


class SimGyrocompassSection(_Strict):
    enabled: bool = True
    noise_deg: float = Field(0.1, ge=0, le=10)
    resolution_deg: float = Field(0.1, ge=0, le=5)
    rate_hz: float = Field(10.0, gt=0, le=100)
    latency_s: float = Field(0.05, ge=0, le=5)


class SimMagneticSection(_Strict):
    enabled: bool = False
    noise_deg: float = Field(0.5, ge=0, le=20)
    deviation_deg: tuple[float, float, float, float, float] = Field(
        (0.0, 0.0, 0.0, 0.0, 0.0), description="deviation A, B, C, D, E (A + B sinψ + C cosψ + D sin2ψ + E cos2ψ), deg"
    )
    variation_deg: float = Field(0.0, ge=-180, le=180, description="magnetic variation, east positive, deg")
    lag_s: float = Field(2.0, ge=0, le=60, description="compass card lag, s")
    rate_hz: float = Field(5.0, gt=0, le=100)


class SimRadioCompassSection(_Strict):
    enabled: bool = False
    noise_deg: float = Field(2.0, ge=0, le=45)
    rate_hz: float = Field(1.0, gt=0, le=20)
    beacon_north_m: float = 50_000.0
    beacon_east_m: float = 0.0


class SimRateGyroSection(_Strict):
    enabled: bool = True
    noise_deg_s: float = Field(0.03, ge=0, le=10)
    bias_deg_s: float = Field(0.03, ge=-10, le=10)
    bias_random_walk_deg_s_sqrt_s: float = Field(0.0001, ge=0, le=1)
    rate_hz: float = Field(20.0, gt=0, le=200)


class SimRudderSensorSection(_Strict):
    enabled: bool = True
    noise_deg: float = Field(0.1, ge=0, le=10)
    rate_hz: float = Field(10.0, gt=0, le=100)


class SimSection(_Strict):
    seed: int = Field(1, ge=0, description="seed of every random stream")
    duration_s: float = Field(900.0, gt=0, le=7 * 86400, description="simulated time, s")
    initial_heading_deg: float = Field(45.0, ge=0, lt=360)
    sea_state: int = Field(4, ge=0, le=7, description="WMO sea state 0–7")
    wave_direction_deg: float = Field(45.0, ge=0, le=180, description="wave direction relative to the bow (0 head seas)")
    wind_rudder_deg: float = Field(
        5.0, ge=-35, le=35, description="steady wind torque as the rudder that balances it (weather helm), deg"
    )
    wind_step_time_s: float = Field(120.0, ge=0, description="when the wind torque steps on, s")
    gauss_markov_rudder_deg: float = Field(0.5, ge=0, le=20, description="slowly varying torque std, equivalent deg")
    gauss_markov_time_constant_s: float = Field(300.0, gt=0, le=1e5)
    course_change_deg: float = Field(30.0, ge=-180, le=180, description="commanded course change, deg (0: none)")
    course_change_time_s: float = Field(480.0, ge=0, description="when the course change is commanded, s")
    engage_time_s: float = Field(
        0.0, ge=0, description="when AUTO is engaged, s (0: at the first estimate; later: as an owner engages a "
        "running system, after the estimator has settled)")
    gear: SimGearSection = SimGearSection()
    gyrocompass: SimGyrocompassSection = SimGyrocompassSection()
    magnetic: SimMagneticSection = SimMagneticSection()
    radio_compass: SimRadioCompassSection = SimRadioCompassSection()
    rate_gyro: SimRateGyroSection = SimRateGyroSection()
    rudder_sensor: SimRudderSensorSection = SimRudderSensorSection()

    @model_validator(mode="after")
    def _engaged_in_time(self) -> SimSection:
        if self.engage_time_s >= self.duration_s:
            raise ValueError(f"engage_time_s ({self.engage_time_s:g} s) must be before the run ends "
                             f"(duration_s {self.duration_s:g} s)")
        if self.course_change_deg != 0.0 and self.engage_time_s >= self.course_change_time_s:
            raise ValueError(f"engage_time_s ({self.engage_time_s:g} s) must be before the course change "
                             f"(course_change_time_s {self.course_change_time_s:g} s): a course change needs AUTO")
        return self


class AlarmsSection(_Strict):
    off_heading_limit_deg: float = Field(5.0, gt=0, le=90, description="off-heading alarm limit, deg")
    off_heading_delay_s: float = Field(10.0, ge=0, le=600, description="off-heading held this long before the alarm, s")
    heading_monitor_limit_deg: float = Field(5.0, gt=0, le=90, description="two heading sources disagreeing by, deg")
    heading_monitor_delay_s: float = Field(10.0, ge=0, le=600, description="... for this long, s")
    heading_monitor_lag_s: float = Field(
        2.5, ge=0, le=30, description="lag difference allowed between the two compasses: in a turn at r the limit grows by |r| × this, s")
    heading_monitor_filter_s: float = Field(
        2.0, ge=0, le=30, description="the two sources' difference is low-passed over this before the comparison "
        "(a magnetic card's damping makes it differ from a gyrocompass by the wave yaw's fast part), s; 0: off")
    steering_response_time_s: float = Field(5.0, gt=0, le=60, description="the rudder must follow an order within, s")
    rudder_limit_margin_deg: float = Field(1.0, ge=0, le=10, description="rudder within this of its limit, deg")
    rudder_limit_delay_s: float = Field(5.0, ge=0, le=600, description="... for this long, s")
    overrun_count: int = Field(3, ge=1, le=1000, description="control ticks longer than their period ...")
    overrun_window_s: float = Field(10.0, gt=0, le=600, description="... within this window raise loop overrun, s")
    startup_time_s: float = Field(10.0, ge=0, le=600, description="no source alarms while sources first report, s")
    frozen_time_s: float = Field(10.0, gt=0, le=600, description="a value unchanged this long while turning is frozen, s")
    max_consecutive_rejects: int = Field(20, ge=1, le=10000, description="a source gated out this many times running")
    recovery_time_s: float = Field(2.0, ge=0, le=600, description="a failed source must be good this long to return, s")
    readmit_filter_s: float = Field(
        10.0, ge=0, le=120, description="a gated-out compass preferred to the steering one is compared with it through "
        "a low-pass of this time constant before it may return (a damped magnetic card differs from a gyrocompass by "
        "the wave yaw's fast part), s; 0: the raw difference"
    )
    readmit_hold_s: float = Field(
        30.0, ge=0, le=600, description="... and must agree with it (within the heading monitor's limit) this long "
        "without a break, s; 0: a moment's agreement within half that limit (as a witness ranked below the steering "
        "compass always returns)"
    )

    @model_validator(mode="after")
    def _a_hold_needs_a_filter(self) -> AlarmsSection:
        if self.readmit_hold_s > 0.0 and self.readmit_filter_s == 0.0:
            raise ValueError("readmit_hold_s > 0 needs readmit_filter_s > 0: the raw difference between a gyrocompass "
                             "and a damped magnetic card in a seaway never stays within the limit for the hold "
                             "(readmit_hold_s = 0 for a moment's agreement)")
        return self


READING_KEYS = Literal["gyrocompass", "magnetic", "rate_gyro", "rudder_angle", "radio_bearing",
                       "cross_track_error", "bearing_to_waypoint"]


class NmeaSourceSection(_Strict):
    """One NMEA 0183 instrument (or multiplexer) on a serial port, UDP or TCP."""

    name: str = Field(description="what the log and the stats call it, e.g. 'gyro'")
    transport: Literal["serial", "udp", "tcp"]
    device: str | None = Field(None, description="serial: the port, e.g. /dev/ttyUSB0")
    baud: Literal[4800, 9600, 19200, 38400, 57600, 115200] = Field(4800, description="serial: baud rate")
    host: str = Field("127.0.0.1", description="tcp: the server; udp: the address to listen on")
    port: int = Field(10110, ge=1, le=65535, description="tcp/udp port (10110 is NMEA over IP)")
    sentences: dict[str, READING_KEYS] | None = Field(
        None, description="sentence (or SENTENCE.value) → reading key; None: every sentence the driver knows"
    )
    talkers: list[str] | None = Field(None, description="accept only these talker ids (e.g. ['HE', 'GP'])")
    heading_noise_deg: float | None = Field(
        None, gt=0, le=20, description="noise of the headings it gives, deg (None: the estimator's heading_noise_deg)"
    )
    rate_noise_deg_s: float | None = Field(
        None, gt=0, le=10, description="noise of the rate of turn it gives, deg/s (None: the estimator's)"
    )

    @model_validator(mode="after")
    def _serial_needs_device(self) -> NmeaSourceSection:
        if self.transport == "serial" and not self.device:
            raise ValueError("a serial NMEA source needs device = '/dev/...'")
        return self


class NmeaOutputSection(_Strict):
    """HDT, ROT, RSA, HTD and ALR for a chartplotter (OpenCPN) or a Signal K server."""

    host: str = Field("127.0.0.1", description="address to serve on (0.0.0.0: the boat LAN)")
    port: int = Field(10110, ge=0, le=65535, description="TCP port (0: any free one)")
    serial_device: str | None = Field(None, description="also write to this serial port")
    baud: Literal[4800, 9600, 19200, 38400, 57600, 115200] = 4800
    rate_hz: float = Field(2.0, gt=0, le=20, description="sentences per second of each kind")


class DaemonSection(_Strict):
    drivers: Literal["sim", "hardware"] = Field(
        "sim", description="'sim': the simulated vessel in real time (instruments and gear); "
                           "'hardware': no simulation, the gear is `steering_gear`")
    steering_gear: Literal["can", "mavlink"] | None = Field(
        None, description="with drivers = 'hardware': the gear is on the CAN bus ([daemon.can]) "
                          "or behind a flight controller ([daemon.mavlink])")
    can: CanSection | None = Field(None, description="NMEA 2000 on CAN: instruments, gear, the node; None: none")
    mavlink: MavlinkSection | None = Field(None, description="a MAVLink link (flight controller, ground station)")
    zenoh: ZenohSection | None = Field(None, description="telemetry and commands over Zenoh; None: none")
    nmea: list[NmeaSourceSection] = Field([], description="NMEA 0183 instruments, beside the drivers")
    nmea_output: NmeaOutputSection | None = Field(None, description="NMEA 0183 out; None: none")
    control_socket: str | None = Field(
        None, description="unix socket for local commands (minorsky ctl); None: none"
    )
    state_dir: str | None = Field(None, description="where learned values persist (/var/lib/minorsky); None: nowhere")
    record_dir: str | None = Field(None, description="MCAP flight recordings (/var/lib/minorsky/log); None: none")
    record_file_mb: float = Field(64.0, gt=0, le=4096, description="a recording file rotates at this size, MB")
    record_budget_mb: float = Field(1024.0, gt=0, le=10**6, description="oldest recordings go beyond this, MB")
    record_flush_s: float = Field(
        5.0, gt=0, le=60, description="a crash loses at most about this much, s (each flush costs ~300 B of chunk "
                                      "overhead: 5 s keeps a day within 50 MB)")
    record_file_s: float = Field(3600.0, ge=60, le=7 * 86400, description="a recording file rotates at this age too, s")
    record_state_s: float = Field(
        10.0, ge=0, le=600, description="the full state every this often (and at every command, mode change and "
                                        "alarm), s; 0: every tick. `minorsky replay --out` rebuilds every tick exactly")
    heading_sources: list[Literal["gyrocompass", "magnetic"]] = Field(  # reading keys, from any driver
        ["gyrocompass"], min_length=1, description="heading sources in priority order (failover)"
    )
    heading_timeout_s: float = Field(1.0, gt=0, le=30, description="a heading source silent this long has failed, s")
    rate_timeout_s: float = Field(1.0, gt=0, le=30, description="a rate gyro silent this long has failed, s")
    dead_reckoning_s: float = Field(
        120.0, ge=0, le=600, description="with no valid heading but a healthy rate gyro: steer on the heading it "
                                        "dead-reckons up to this long (less if it is in doubt), then keep the rudder "
                                        "at the trim it went straight with (0: hold the rudder at once), s")
    gyro_fault_rewind: bool = Field(
        True, description="when the rate gyro is dropped for a frozen value or for disagreeing with the compass, "
        "take the estimate back to before it went wrong and give it the compass and rudder readings since (what "
        "the gyro pulled — the rate, the disturbance balancing it, the heading — is undone at once)"
    )
    midships_after_s: float = Field(
        30.0, ge=0, le=600, description="with no valid heading and no dead reckoning (off, or no estimate): hold the "
                                        "rudder this long, then midships, s"
    )
    status_interval_s: float = Field(1.0, gt=0, le=60, description="systemd STATUS= and log interval, s")
    jog_timeout_s: float = Field(0.5, gt=0, le=5, description="a non-follow-up jog stops unless renewed, s")
    radio_timeout_s: float = Field(5.0, gt=0, le=120, description="TRACK: a radio bearing older than this is lost, s")
    track_gain: float = Field(2.0, gt=0, le=20, description="TRACK: heading change per unit bearing offset")
    track_max_intercept_deg: float = Field(45.0, gt=0, le=90, description="TRACK: largest intercept angle, deg")
    track_smoothing_s: float = Field(5.0, gt=0, le=120, description="TRACK: radio bearing filter time constant, s")

    @model_validator(mode="after")
    def _gear_is_named(self) -> "DaemonSection":
        if self.drivers == "hardware" and self.steering_gear is None:
            raise ValueError("drivers = 'hardware' needs steering_gear = 'can' or 'mavlink'")
        if self.drivers == "sim" and self.steering_gear is not None:
            raise ValueError("steering_gear is for drivers = 'hardware' (the simulated vessel has its own gear)")
        if self.steering_gear == "can" and self.can is None:
            raise ValueError("steering_gear = 'can' needs a [daemon.can] section")
        if self.steering_gear == "mavlink" and self.mavlink is None:
            raise ValueError("steering_gear = 'mavlink' needs a [daemon.mavlink] section")
        return self


class Config(_Strict):
    vessel: str = Field(description="a profile name in vessels/ beside this file, or a path to a profile")
    control: ControlSection = ControlSection()
    lags: LagsSection = LagsSection()
    estimator: EstimatorSection = EstimatorSection()
    sim: SimSection = SimSection()
    daemon: DaemonSection = DaemonSection()
    alarms: AlarmsSection = AlarmsSection()
    _source: str = PrivateAttr("<config>")  # the file it was read from (see VesselProfile._source)

    @property
    def source(self) -> str:
        return self._source


# --- loading -----------------------------------------------------------------------------------


def _read_toml(path: Path) -> dict[str, Any]:
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(path, None, "no such file") from None
    except IsADirectoryError:
        raise ConfigError(path, None, "is a directory, not a TOML file") from None
    except PermissionError:
        raise ConfigError(path, None, "permission denied") from None
    except UnicodeDecodeError as err:
        raise ConfigError(path, None, f"not UTF-8 text ({err.reason} at byte {err.start})") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(path, None, f"not valid TOML: {err}") from None


def _validation_error(path: Path, err: ValidationError) -> ConfigError:
    # One clear error: the first problem, with how many more there are.
    first = err.errors()[0]
    key = ".".join(str(part) for part in first["loc"]) or None
    reason = first["msg"]
    if first["type"] == "extra_forbidden":
        reason = "unknown key"
    elif first["type"] == "missing":
        reason = "required key is missing"
    elif "input" in first and not isinstance(first["input"], dict):
        reason = f"{reason} (got {first['input']!r})"
    more = err.error_count() - 1
    if more:
        reason += f" (and {more} more problem{'s' if more > 1 else ''})"
    return ConfigError(path, key, reason)


def parse_config(data: dict[str, Any], path: Path | str = "<config>") -> Config:
    try:
        config = Config.model_validate(data)
    except ValidationError as err:
        raise _validation_error(Path(path), err) from None
    config._source = str(path)
    return config


def parse_vessel(data: dict[str, Any], path: Path | str = "<vessel>") -> VesselProfile:
    try:
        profile = VesselProfile.model_validate(data)
    except ValidationError as err:
        raise _validation_error(Path(path), err) from None
    profile._source = str(path)
    return profile


def load_config(path: Path | str) -> Config:
    path = Path(path)
    return parse_config(_read_toml(path), path)


def load_vessel(path: Path | str) -> VesselProfile:
    path = Path(path)
    return parse_vessel(_read_toml(path), path)


DEFAULT_CONFIGS = (Path("config/default.toml"), Path("/etc/minorsky/minorsky.toml"))


def find_config(given: str | None) -> Path:
    """The config file named, else the first of DEFAULT_CONFIGS that exists."""
    if given is not None:
        return Path(given)
    for candidate in DEFAULT_CONFIGS:
        if candidate.is_file():
            return candidate
    raise ConfigError(DEFAULT_CONFIGS[0], None, "no such file (give --config FILE)")


def vessel_path(config: Config, config_path: Path | str) -> Path:
    """A bare name is a profile in `vessels/` beside the config file; anything else is a path."""
    name = config.vessel
    base = Path(config_path).parent
    if "/" in name or name.endswith(".toml"):
        candidate = Path(name)
        return candidate if candidate.is_absolute() else base / candidate
    return base / "vessels" / f"{name}.toml"

