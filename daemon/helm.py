"""The helm: commands a daemon takes (engage, standby, set heading, follow-up, jog) and its status.

Commands run on the control thread, between ticks; each either changes the mode or set heading at
once and returns the new status, or raises CommandError with the reason and changes nothing.
"""

from __future__ import annotations

import logging
import math
from enum import Enum
from typing import TYPE_CHECKING, Any

from minorsky.daemon import assemble, commands
from minorsky.daemon.controller import Gains
from minorsky.daemon.stability import UnstableGainsError, check_gains_or_raise
from minorsky.daemon.track import RadioTrack
from minorsky.estimation.angles import wrap_2pi

if TYPE_CHECKING:
    from minorsky.daemon.closed_loop import ClosedLoop
    from minorsky.daemon.runtime import Daemon


log = logging.getLogger(__name__)

MAX_ADJUST_DEG = 180.0  # one adjustment; a larger one has no clear way round


class Mode(str, Enum):
    STANDBY = "standby"              # no orders; the gear released
    AUTO = "auto"                    # heading hold and course changes
    TRACK = "track"                  # follow a radio route (a set bearing to a beacon)
    FOLLOW_UP = "follow_up"          # a set rudder angle
    NON_FOLLOW_UP = "non_follow_up"  # port/starboard jog


class CommandError(ValueError):
    """A command that cannot be carried out now; the reply says why."""


def carry_out(daemon: Daemon, request: dict[str, Any]) -> dict[str, Any]:
    """Carry out one command (on the control thread); raises CommandError with the reason."""
    if not commands.claim(request):
        # Its sender was told "no answer" already: carrying it out now would surprise the helmsman.
        raise CommandError("not carried out: its sender stopped waiting for the reply")
    name = request.get("command")
    now = daemon.clock() - daemon.epoch
    loop = daemon.assembly.loop
    if name == "status":
        return status(daemon)
    if name == "standby":
        # Change-over at any rudder angle, at once: stop ordering and release the gear.
        daemon.mode = Mode.STANDBY
        daemon.track = None
        loop.standby()
        daemon.gear.hold()
        daemon.gear.release()
        return status(daemon)
    if name == "engage":
        if loop.estimator.estimate() is None or not daemon.heading_valid():
            raise CommandError("no valid heading: the autopilot will not engage")
        if not daemon.rate_valid():
            raise CommandError("no valid rate of turn: the autopilot will not engage")
        daemon.mode = Mode.AUTO
        daemon.track = None
        loop.engage(loop.estimator.estimate().heading)  # the present heading becomes the set heading
        return status(daemon)
    if name == "track":
        bearing = _number(request, "bearing_degrees")
        if not 0.0 <= bearing < 360.0:
            raise CommandError(f"bearing must be in [0, 360) degrees, not {bearing}")
        if loop.estimator.estimate() is None or not daemon.heading_valid() or not daemon.rate_valid():
            raise CommandError("no valid heading and rate of turn: the autopilot will not engage")
        if not daemon.radio_fresh(now):
            raise CommandError("no radio bearing: TRACK needs a radio compass (or direction finder) reading")
        d = daemon.assembly.config.daemon
        daemon.track = RadioTrack(math.radians(bearing), gain=d.track_gain,
                                  max_intercept=math.radians(d.track_max_intercept_deg), smoothing=d.track_smoothing_s)
        if daemon.mode not in (Mode.AUTO, Mode.TRACK):
            loop.engage(loop.estimator.estimate().heading)
        daemon.mode = Mode.TRACK
        return status(daemon)
    if name in ("heading", "adjust"):
        if daemon.mode is Mode.TRACK:
            raise CommandError("in TRACK the radio route sets the heading: give track a new bearing, or engage AUTO")
        if daemon.mode is not Mode.AUTO or loop.set_heading_value is None:
            raise CommandError("set heading needs AUTO mode (engage first)")
        value = _number(request, "degrees")
        if name == "heading" and not 0.0 <= value < 360.0:
            raise CommandError(f"heading must be in [0, 360) degrees, not {value}")
        if name == "adjust" and not -MAX_ADJUST_DEG <= value <= MAX_ADJUST_DEG:
            # Beyond half a turn the way round is ambiguous: give a heading (and a direction) instead.
            raise CommandError(f'"degrees" of an adjustment must be in [-{MAX_ADJUST_DEG:g}, {MAX_ADJUST_DEG:g}],'
                               f' not {value}')
        direction = request.get("direction")
        if direction not in (None, "shortest", "starboard", "port"):
            raise CommandError(f'"direction" must be "shortest", "starboard" or "port", not {direction!r}')
        pending = loop.pending_heading  # a target commanded since the last tick, which the tick has not taken yet
        if name == "heading":
            target = math.radians(value)
        else:
            # From the latest commanded target, so that two quick adjustments add up.
            target = (loop.set_heading_value if pending is None else pending[0]) + math.radians(value)
            if direction is None and pending is not None:
                direction = _kept_way_round(loop, pending, wrap_2pi(target), math.radians(value))
        loop.set_heading(wrap_2pi(target), direction)
        return status(daemon)
    if name == "follow_up":
        angle = _number(request, "rudder_degrees")
        limit = daemon.assembly.profile.rudder.max_deg
        if abs(angle) > limit:
            raise CommandError(f"rudder {angle}° is beyond the limit ±{limit}°")
        _manual(daemon, Mode.FOLLOW_UP)
        daemon.follow_up_angle = math.radians(angle)
        return status(daemon)
    if name == "jog":
        side = request.get("side")
        if side not in ("port", "starboard"):
            raise CommandError('jog needs "side": "port" or "starboard"')
        _manual(daemon, Mode.NON_FOLLOW_UP)
        daemon.jog = (1.0 if side == "starboard" else -1.0, now + daemon.assembly.config.daemon.jog_timeout_s)
        return status(daemon)
    if name == "gains":
        return set_gains(daemon, request)
    raise CommandError(f"unknown command {name!r} (status, engage, standby, heading, adjust, track, follow_up, jog, gains)")


def set_gains(daemon: Daemon, request: dict[str, Any]) -> dict[str, Any]:
    """`{"command": "gains", "m": .., "n": .., "p": ..}` (any subset; the others keep their values).

    Checked against the Hurwitz–Blondel conditions (with the configured lags, and the running
    second-class controller's rate filter, which the new gains keep) before they apply;
    refused with the failing conditions named. They hold until a restart or reload (the config
    file is the lasting place for gains).
    """
    loop = daemon.assembly.loop
    present = loop.controller.gains
    values = {key: _number(request, key) if key in request else getattr(present, key) for key in ("m", "n", "p")}
    try:
        gains = Gains(**values)
        A, B = assemble.minorsky_form(daemon.assembly.profile)
        rate_filter = getattr(loop.controller, "rate_filter", 0.0)  # FirstClassController has none
        fade_in = getattr(loop.controller, "rate_filter_fade_in", 0.0) > 0.0
        check_gains_or_raise(A, B, gains, assemble.lags(daemon.assembly.config), daemon.assembly.config.control.law,
                             rate_filter, fade_in=fade_in, error_filters=getattr(loop.controller, "error_filters", (0.0, 0.0)))
    except (ValueError, UnstableGainsError) as err:
        raise CommandError(f"gains refused: {err}") from None
    loop.controller.gains = gains
    if getattr(loop.controller, "schedule", None) is not None:
        loop.controller.schedule = None   # gains by hand hold: the sea-state schedule stops until a restart or reload
        log.info("gains set by command: the sea-state schedule is off until a restart or reload")
    log.info("gains set to m=%g n=%g p=%g", gains.m, gains.n, gains.p)
    return status(daemon)


def _manual(daemon: Daemon, mode: Mode) -> None:
    daemon.mode = mode
    daemon.track = None
    daemon.assembly.loop.standby()


def _kept_way_round(loop: ClosedLoop, pending: tuple[float, str | None], target: float,
                    adjustment: float) -> str | None:
    """An adjustment refines the pending course change and keeps its way round, unless it carries
    the target back past where the course reference stands: that way would then be a full turn
    ("heading 350 port" from 0°, then "adjust +20": 10° to starboard, not 350° to port)."""
    way = pending[1]
    if way not in ("port", "starboard") or not loop.reference.engaged:
        return way
    here = loop.reference.state.heading

    def turn(to: float) -> float:
        return wrap_2pi(to - here) if way == "starboard" else wrap_2pi(here - to)

    sense = 1.0 if way == "starboard" else -1.0
    return way if 0.0 <= turn(pending[0]) + sense * adjustment < 2.0 * math.pi else None


def commanded_heading(loop: ClosedLoop) -> float | None:
    """The set heading as commanded: one given since the last tick, else the loop's (rad)."""
    if loop.set_heading_value is None:
        return None  # not engaged: a leftover pending target does not apply
    pending = loop.pending_heading  # ClosedLoop takes it into set_heading_value on its next engaged tick
    return loop.set_heading_value if pending is None else pending[0]


def status(daemon: Daemon) -> dict[str, Any]:
    loop = daemon.assembly.loop
    estimate = loop.estimator.estimate()
    result = daemon.last_result
    stats = daemon.timing.stats()
    return {
        "mode": daemon.mode.value,
        "heading_deg": None if estimate is None else math.degrees(estimate.heading),
        "set_heading_deg": None if (target := commanded_heading(loop)) is None else math.degrees(target),
        "reference_heading_deg": None if result is None or result.reference is None
        else math.degrees(result.reference.heading),
        "turning": bool(result is not None and result.reference is not None and result.reference.turning),
        "rudder_deg": None if loop.rudder_angle is None else math.degrees(loop.rudder_angle),
        "gear_released": daemon.gear.released,
        "no_heading": daemon.no_heading_since is not None,
        "no_heading_action": daemon.no_heading_action,  # dead_reckoning, trim, holding, midships; None: a heading
        "heading_source": daemon.supervisor.selected,
        "alarms": daemon.supervisor.active(),
        "track_bearing_deg": None if daemon.track is None or daemon.track.bearing is None
        else math.degrees(daemon.track.bearing),
        "tick_p99_ms": None if stats is None else 1e3 * stats.duration_p99,
        "jitter_p99_ms": None if stats is None else 1e3 * stats.jitter_p99,
        "ticks": daemon.timing.ticks,
        "gains": {"law": daemon.assembly.config.control.law, "m": loop.controller.gains.m,
                  "n": loop.controller.gains.n, "p": loop.controller.gains.p,
                  "rate_filter_s": getattr(loop.controller, "rate_filter", 0.0),
                  "rate_filter_now_s": getattr(loop.controller, "rate_filter_now", 0.0),
                  "error_filters_s": list(getattr(loop.controller, "error_filters", (0.0, 0.0))),
                  "error_filters_now_s": list(getattr(loop.controller, "error_filters_now", (0.0, 0.0))),
                  "horizon_factor": getattr(loop.controller, "horizon_factor", 1.0),
                  "sea_state_schedule": getattr(loop.controller, "schedule", None) is not None},
    }

def status_line(daemon: Daemon) -> str:
    current = status(daemon)
    heading = current["heading_deg"]
    text = daemon.mode.name + (f" heading {heading:05.1f}°" if heading is not None else " no heading")
    if current["set_heading_deg"] is not None:
        text += f" set {current['set_heading_deg']:05.1f}°"
    if current["rudder_deg"] is not None:
        text += f" rudder {current['rudder_deg']:+.1f}°"
    if current["alarms"]:
        text += " ALARM " + ",".join(current["alarms"])
    return text


def _number(request: dict[str, Any], key: str) -> float:
    value = request.get(key)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise CommandError(f'"{key}" must be a number, not {value!r}')
    try:
        number = float(value)
    except OverflowError:
        # JSON integers have no size limit; one beyond a float's range is no angle or gain.
        raise CommandError(f'"{key}" must be a finite number, not an integer of {value.bit_length()} bits') from None
    if not math.isfinite(number):
        raise CommandError(f'"{key}" must be a finite number, not {value!r}')
    return number
