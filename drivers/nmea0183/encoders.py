"""Sentences written by the autopilot (SI in, NMEA fields out), each with its checksum and CR LF.

Field orders: HDT, ROT, RSA, TTM as IEC 61162-1; HTD and ALR as IEC 61162-1 reproduced in
manufacturers' manuals (Furuno VR-3000, Radio Holland RHRS-2014 for HTD; JRC JR-8600, Furuno
NX-700A for ALR — see docs/nmea0183.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from minorsky.drivers.nmea0183.framing import render

DEFAULT_TALKER = "AG"  # "autopilot - general" in the talker table


def _deg(value: float, digits: int = 1) -> str:
    return f"{math.degrees(value):.{digits}f}"


def _heading_deg(heading: float) -> str:
    text = f"{math.degrees(heading) % 360.0:.1f}"
    return "0.0" if text == "360.0" else text  # 359.96° rounds up to 360.0: the same direction


def _status(valid: bool) -> str:
    return "A" if valid else "V"


def encode_hdt(heading: float, talker: str = DEFAULT_TALKER) -> str:
    """$--HDT,x.x,T — true heading (rad)."""
    return render(talker + "HDT", [_heading_deg(heading), "T"])


def encode_rot(rate: float, valid: bool = True, talker: str = DEFAULT_TALKER) -> str:
    """$--ROT,x.x,A — rate of turn (rad/s, > 0 starboard) as °/min, "-" to port."""
    return render(talker + "ROT", [f"{math.degrees(rate) * 60.0:.1f}", _status(valid)])


def encode_rsa(starboard: float | None, valid: bool = True, port: float | None = None,
               port_valid: bool = True, talker: str = DEFAULT_TALKER) -> str:
    """$--RSA,x.x,A,x.x,A — rudder angle (rad, > 0 starboard), "-" to port; port sensor optional.
    An unknown angle (None) is sent as an empty field, status V: never as a valid 0°."""
    if starboard is None:
        fields = ["", _status(False), "", ""]
    else:
        fields = [_deg(starboard), _status(valid), "", ""]
    if port is not None:
        fields[2:] = [_deg(port), _status(port_valid)]
    return render(talker + "RSA", fields)


@dataclass(frozen=True, slots=True)
class HeadingControlData:
    """HTD's content (SI; None leaves the field empty). steering_mode: M manual, S stand-alone
    (heading control), H heading control (external), T track control, R rudder control."""

    steering_mode: str
    override: bool = False
    rudder_angle: float | None = None         # commanded rudder, rad, > 0 starboard
    turn_mode: str = "N"                      # R radius, T turn rate, N not controlled
    rudder_limit: float | None = None         # rad, unsigned
    off_heading_limit: float | None = None    # rad, unsigned
    turn_radius_nm: float | None = None
    turn_rate: float | None = None            # rad/s, the commanded rate for heading changes
    heading_to_steer: float | None = None     # rad, true unless heading_reference is "M"
    off_track_limit_nm: float | None = None
    track: float | None = None                # rad
    heading_reference: str = "T"
    rudder_within_limits: bool | None = None
    heading_within_limits: bool | None = None
    track_within_limits: bool | None = None
    vessel_heading: float | None = None       # rad


def encode_htd(data: HeadingControlData, talker: str = DEFAULT_TALKER) -> str:
    """$--HTD,A,x.x,a,a,a,x.x,x.x,x.x,x.x,x.x,x.x,x.x,a,A,A,A,x.x — heading/track control data."""
    def opt(value: float | None, fmt: str = "{:.1f}") -> str:
        return "" if value is None else fmt.format(value)

    def flag(value: bool | None) -> str:
        return "" if value is None else _status(value)

    rudder = data.rudder_angle
    fields = [
        "A" if data.override else "V",
        opt(None if rudder is None else abs(math.degrees(rudder))),
        "" if rudder is None else ("R" if rudder >= 0.0 else "L"),
        data.steering_mode,
        data.turn_mode,
        opt(None if data.rudder_limit is None else math.degrees(data.rudder_limit)),
        opt(None if data.off_heading_limit is None else math.degrees(data.off_heading_limit)),
        opt(data.turn_radius_nm, "{:.2f}"),
        opt(None if data.turn_rate is None else math.degrees(data.turn_rate) * 60.0),
        "" if data.heading_to_steer is None else _heading_deg(data.heading_to_steer),
        opt(data.off_track_limit_nm, "{:.2f}"),
        "" if data.track is None else _heading_deg(data.track),
        data.heading_reference,
        flag(data.rudder_within_limits),
        flag(data.heading_within_limits),
        flag(data.track_within_limits),
        "" if data.vessel_heading is None else _heading_deg(data.vessel_heading),
    ]
    return render(talker + "HTD", fields)


def encode_alr(alarm_id: int, active: bool, acknowledged: bool, text: str,
               utc_time: str = "", talker: str = DEFAULT_TALKER) -> str:
    """$--ALR,hhmmss.ss,xxx,A,A,c--c — time of change (UTC, may be empty), alarm number,
    condition (A threshold exceeded / V not), acknowledge state (A acknowledged / V not), text.
    The text is cut to fit the 82 characters and stripped of the reserved characters."""
    if not 0 <= alarm_id <= 999:
        raise ValueError(f"alarm id {alarm_id} outside 0…999")
    clean = "".join(c for c in text if " " <= c <= "~" and c not in "$!*,\\^")
    head = [utc_time, f"{alarm_id:03d}", _status(active), _status(acknowledged)]
    room = 82 - len(render(talker + "ALR", [*head, ""]))
    return render(talker + "ALR", [*head, clean[:max(0, room)]])


def ttm_fields(target: int, bearing: float, relative: bool = True, tracking: bool = True,
               distance_nm: float | None = None) -> list[str]:
    """TTM's 15 fields for a bearing-only target (a direction finder's beacon): target number,
    distance (empty if unknown), bearing (rad, clockwise from the bow if `relative`, else true),
    R/T, speed, course and CPA empty, units N, status T tracking / L lost; IEC 61162-1 order."""
    if not 0 <= target <= 999:
        raise ValueError(f"target number {target} outside 0…999")
    distance = "" if distance_nm is None else f"{distance_nm:.2f}"
    return [f"{target:02d}", distance, _heading_deg(bearing), "R" if relative else "T",
            "", "", "", "", "", "N", "", "T" if tracking else "L", "", "", ""]


def encode_ttm(target: int, bearing: float, relative: bool = True, tracking: bool = True,
               distance_nm: float | None = None, talker: str = "DF") -> str:
    """$--TTM,xx,x.x,x.x,a,x.x,x.x,a,x.x,x.x,a,c--c,a,a,hhmmss.ss,a — tracked target; talker DF
    (direction finder) unless given."""
    return render(talker + "TTM", ttm_fields(target, bearing, relative, tracking, distance_nm))
