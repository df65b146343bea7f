"""What the helm does with the gear each tick, by mode (on the control thread).

AUTO and TRACK order what the law computed (TRACK first lets a fresh radio bearing move the set
heading); with no valid heading they steer on the rate gyro's dead reckoning for a while, then
hold the rudder, then bring it midships. FOLLOW_UP takes the rudder to a set angle; NON_FOLLOW_UP
jogs it while the jog is renewed. An angle gear is given angles, a rate gear rates toward them.
"""

from __future__ import annotations

import logging
import math
from typing import TYPE_CHECKING

from minorsky.daemon.alarms import AlarmId
from minorsky.daemon.closed_loop import TickResult
from minorsky.daemon.helm import Mode
from minorsky.daemon.supervision import RATE_SOURCE
from minorsky.estimation.angles import wrap_pi

if TYPE_CHECKING:
    from minorsky.daemon.runtime import Daemon

log = logging.getLogger("minorsky.daemon.runtime")  # the same log lines as before the split

TRACK_DEADBAND = math.radians(0.2)  # TRACK: smaller set-heading changes are not worth a new turn
FOLLOW_UP_TIME_CONSTANT_S = 1.0  # a rate gear in follow-up closes on the set angle this fast
FEEDBACK_SOURCE = "rudder_feedback"  # the steering-failure alarm's source when a rate gear has no rudder angle

# What the helm does in AUTO/TRACK without a valid heading (Daemon.no_heading_action), in order.
DEAD_RECKONING = "dead_reckoning"   # the law on the heading the rate gyro dead-reckons
TRIM = "trim"                       # after dead reckoning: the rudder taken to the trim it went straight with, and kept
HOLDING = "holding"                 # without dead reckoning: no rudder movement ordered
MIDSHIPS = "midships"               # the rudder taken midships
NO_HEADING_LOG = {DEAD_RECKONING: "steering on the rate gyro's dead reckoning",
                  TRIM: "taking the rudder to its trim", HOLDING: "holding the rudder",
                  MIDSHIPS: "taking the rudder midships"}
# Dead reckoning while the estimate's own heading σ is within this many off-heading limits: on the
# gyro alone the filter is pessimistic on a quick hull in a calm sea (12 m boat SS2: σ 5° after 47 s
# with the true error 1–3°; ended there, the trim then let it drift 11° off, 4° steered on).
DEAD_RECKONING_STD_FACTOR = 2.0
STUCK_GYRO_S = 2.0  # a rate gyro's value unchanged this long, with no compass to check it by, is not trusted ...
STUCK_GYRO_STEPS = 3.0  # ... if the model expected it to move by more than this many of its resolution steps


def steer(daemon: Daemon, now: float, result: TickResult) -> None:
    """Order the gear for this tick according to the mode (STANDBY orders nothing)."""
    loop = daemon.assembly.loop
    daemon.rudder_feedback_missing = None
    if daemon.no_heading_since is not None and daemon.mode not in (Mode.AUTO, Mode.TRACK):
        clear_heading_loss(daemon)
    if daemon.mode is Mode.TRACK:
        follow_track(daemon, now)
    if daemon.mode in (Mode.AUTO, Mode.TRACK):
        steer_auto(daemon, now, result)
    elif daemon.mode is Mode.FOLLOW_UP:
        order(daemon, towards_angle(daemon, daemon.follow_up_angle, now))
    elif daemon.mode is Mode.NON_FOLLOW_UP:
        steer_jog(daemon, now, loop.rudder_angle)
    report_rudder_feedback(daemon)


def order(daemon: Daemon, value: float) -> None:
    """Order the gear; an angle gear's order is kept as where its rudder stands (closed_loop.present_rudder)."""
    daemon.gear.order(value)
    if daemon.gear.steering == "angle":
        daemon.assembly.loop.ordered_angle = value


def report_rudder_feedback(daemon: Daemon) -> None:
    """Raise (or clear) the steering failure while a rate gear is held for want of a rudder angle."""
    missing = daemon.rudder_feedback_missing
    if (missing is not None) != daemon.rudder_feedback_alarm:
        daemon.rudder_feedback_alarm = missing is not None
        reason = missing if missing is not None else "rudder angle back, or not needed"
        if missing is not None:
            log.error("rate gear held: %s", missing)
        daemon.supervisor.alarms.report(AlarmId.STEERING_FAILURE, FEEDBACK_SOURCE, missing is not None, reason)


def follow_track(daemon: Daemon, now: float) -> None:
    """TRACK: each new radio bearing may move the set heading (through the course reference)."""
    loop, track = daemon.assembly.loop, daemon.track
    estimate = loop.estimator.estimate()
    if track is None or daemon.radio is None or estimate is None or not daemon.radio_fresh(now):
        return  # no fresh bearing: hold the last set heading (as AUTO) until it returns
    taken, relative = daemon.radio
    if track.last_time is not None and taken <= track.last_time:
        return
    track.observe(taken, relative, estimate.heading)
    desired = track.heading_to_steer()
    current = loop.set_heading_value
    if desired is not None and (current is None or abs(wrap_pi(desired - current)) > TRACK_DEADBAND):
        loop.set_heading(desired)


def steer_auto(daemon: Daemon, now: float, result: TickResult) -> None:
    if daemon.heading_valid() and result.order is not None:
        if daemon.no_heading_since is not None:
            log.warning("heading valid again after %.1f s; steering resumed", now - daemon.no_heading_since)
            clear_heading_loss(daemon)
        order(daemon, result.plant_order)
        return
    if daemon.no_heading_since is None:
        daemon.no_heading_since = now
        estimate = result.estimate
        if estimate is not None and math.isfinite(estimate.disturbance_rudder):
            limit = math.radians(daemon.assembly.profile.rudder.max_deg)
            daemon.no_heading_trim = max(-limit, min(limit, -estimate.disturbance_rudder))
    action, why = no_heading_action(daemon, now, result)
    if action != daemon.no_heading_action:
        log.error("no valid heading for %.1f s: %s%s", now - daemon.no_heading_since, NO_HEADING_LOG[action],
                  f" ({why})" if why else "")
        daemon.no_heading_action, daemon.no_heading_action_since = action, now
    if action == DEAD_RECKONING:
        order(daemon, result.plant_order)
    elif action == HOLDING:
        order(daemon, 0.0 if daemon.gear.steering == "rate" else present_rudder(daemon))
    elif action == TRIM:
        order(daemon, towards_angle(daemon, daemon.no_heading_trim or 0.0, now))
    else:
        order(daemon, towards_angle(daemon, 0.0, now))


def clear_heading_loss(daemon: Daemon) -> None:
    """A heading again, or the helm out of AUTO/TRACK: nothing is being done for the want of one."""
    daemon.no_heading_since = daemon.no_heading_action = daemon.no_heading_action_since = None
    daemon.no_heading_trim = None


def no_heading_action(daemon: Daemon, now: float, result: TickResult) -> tuple[str, str | None]:
    """What the helm does this tick without a valid heading, and why dead reckoning is over (None: it is not).

    The estimator goes on integrating the rate gyro (its bias as learned), so the law can hold the
    set heading on it for a while: a course it was turning through, or the rudder it had on, is not
    simply kept (held mid-turn, the rudder turns the ship in circles). Dead reckoning ends for the
    outage (a gyro that comes back is not trusted again until a heading has been seen) when its time
    is up or it is in doubt (`dead_reckoning_doubt`, also at the loss); the rudder is then taken to
    the trim the ship went straight with when the heading was lost, rather than held where the law
    left it (mid-turn, or hard over on a gyro gone wrong), and kept there: it is this ship's midships
    (a 12 m boat with 1° of weather helm turns 1°/s with the rudder amidships). With dead reckoning
    off (`dead_reckoning_s` 0), or no estimate at the loss, the rudder is held, then taken midships."""
    config = daemon.assembly.config.daemon
    previous, since = daemon.no_heading_action, daemon.no_heading_action_since
    if previous is None and config.dead_reckoning_s <= 0.0:
        return (HOLDING if config.midships_after_s > 0.0 else MIDSHIPS), None
    if previous is None or previous == DEAD_RECKONING:
        why = dead_reckoning_doubt(daemon, now, result)
        if why is None:
            return DEAD_RECKONING, None
        if daemon.no_heading_trim is not None:
            return TRIM, why if previous is None else f"dead reckoning over: {why}"
        return (HOLDING if config.midships_after_s > 0.0 else MIDSHIPS), why
    if previous == TRIM or (previous == HOLDING and since is not None and now - since < config.midships_after_s):
        return previous, None
    return MIDSHIPS, None


def dead_reckoning_doubt(daemon: Daemon, now: float, result: TickResult) -> str | None:
    """Why the rate gyro's dead reckoning cannot (or can no longer) be steered by; None: it can.

    With no compass the gyro's own cross-checks are gone (a stuck or drifting gyro is no longer
    found), so it must also look right by itself: its value moving as the model expects, the
    estimate's own σ within twice the off-heading limit, the law not pinned at the rudder limit."""
    config = daemon.assembly.config.daemon
    estimate = result.estimate
    if result.order is None or estimate is None:
        return "no estimate"
    if not daemon.rate_valid():
        return "the rate gyro is not healthy"
    if now - daemon.no_heading_since >= config.dead_reckoning_s:
        return f"{config.dead_reckoning_s:g} s are up"
    gyro = daemon.supervisor.health[RATE_SOURCE]
    unchanged_since = gyro.unchanged_since
    if unchanged_since is not None and now - unchanged_since >= STUCK_GYRO_S:
        # Only while the model says the rate should have moved by a few of its steps: a quiet,
        # coarse gyro (ROT in 0.1°/min at 1 Hz) on a steady course may repeat itself for seconds.
        expected = abs(estimate.rate_rate) * (now - unchanged_since)
        if expected > STUCK_GYRO_STEPS * gyro.resolution:
            return (f"the rate gyro's value unchanged for {now - unchanged_since:.1f} s "
                    f"where a change of {math.degrees(expected) * 60.0:.1f}°/min was expected")
    limit = DEAD_RECKONING_STD_FACTOR * daemon.supervisor.alarms.limits.off_heading_limit
    if not math.sqrt(max(estimate.heading_var, 0.0)) <= limit:
        return (f"the estimate's heading uncertain by {math.degrees(math.sqrt(estimate.heading_var)):.1f}° "
                f"(limit {math.degrees(limit):g}°, twice the off-heading limit)")
    if daemon.supervisor.is_active(AlarmId.RUDDER_LIMIT):
        return "the rudder at its limit"
    return None


def present_rudder(daemon: Daemon) -> float:
    return daemon.assembly.loop.present_rudder()


def towards_angle(daemon: Daemon, target: float, now: float) -> float:
    """An order that takes the rudder to `target`: the angle itself, or a rate toward it.

    A rate gear needs a fresh rudder angle to close on: with none, or one older than the
    steering alarm's feedback timeout (the sensor died), it is held (rate 0) rather than
    driven by a stale angle into the stop, and the steering failure is raised."""
    if daemon.gear.steering == "angle":
        return target
    rudder = daemon.assembly.loop.rudder_angle
    seen = daemon.supervisor.rudder_time
    timeout = daemon.supervisor.alarms.limits.steering_feedback_timeout
    if rudder is None or seen is None:
        daemon.rudder_feedback_missing = "no rudder angle: a rate gear cannot be taken to a set angle"
        return 0.0
    if now - seen > timeout:
        daemon.rudder_feedback_missing = (f"no rudder angle for {now - seen:.1f} s (limit {timeout:g} s): "
                                          "a rate gear cannot be taken to a set angle")
        return 0.0
    max_rate = math.radians(daemon.assembly.profile.rudder.rate_deg_s)
    return max(-max_rate, min(max_rate, (target - rudder) / FOLLOW_UP_TIME_CONSTANT_S))


def steer_jog(daemon: Daemon, now: float, rudder: float | None) -> None:
    if daemon.jog is None or now > daemon.jog[1]:
        daemon.jog = None
        order(daemon, 0.0 if daemon.gear.steering == "rate" else present_rudder(daemon))
        return
    direction = daemon.jog[0]
    max_rate = math.radians(daemon.assembly.profile.rudder.rate_deg_s)
    if daemon.gear.steering == "rate":
        order(daemon, direction * max_rate)
    else:
        limit = math.radians(daemon.assembly.profile.rudder.max_deg)
        order(daemon, max(-limit, min(limit, present_rudder(daemon) + direction * max_rate * 0.5)))
