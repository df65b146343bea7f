"""Sentences read: decoded into SI quantities with DESIGN.md's signs.

Each decoder takes a checked `Sentence` and returns `Quantity`s, the first being the sentence's
primary quantity (what a plain mapping "ROT" → "rate_gyro" publishes). Field layouts follow
IEC 61162-1 as reproduced in manufacturers' manuals (see docs/nmea0183.md). A field that is
present but not a number, or a required field left empty, raises SentenceError("bad_field").
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from minorsky.drivers.nmea0183.framing import Sentence, SentenceError

DEG = math.pi / 180.0
NAUTICAL_MILE_M = 1852.0
PROPRIETARY_RADIO_BEARING = "MNRB"  # $PMNRB: this project's plain radio-bearing form


@dataclass(frozen=True, slots=True)
class Quantity:
    name: str      # "true_heading", "rate_of_turn", "cross_track_error", …
    value: float   # SI: rad, rad/s, m
    valid: bool    # False when the instrument flagged the data (status V, THS mode V, …)


def _field(sentence: Sentence, index: int) -> str:
    return sentence.fields[index] if index < len(sentence.fields) else ""


def _number(sentence: Sentence, index: int, what: str) -> float:
    text = _field(sentence, index)
    if not text:
        raise SentenceError("bad_field", f"{sentence.formatter} {what} empty")
    try:
        value = float(text)
    except ValueError:
        raise SentenceError("bad_field", f"{sentence.formatter} {what} {text!r}") from None
    if not math.isfinite(value):  # float() takes "nan" and "inf"; the standard does not
        raise SentenceError("bad_field", f"{sentence.formatter} {what} {text!r}")
    return value


def _optional_number(sentence: Sentence, index: int, what: str) -> float | None:
    return _number(sentence, index, what) if _field(sentence, index) else None


def _choice(sentence: Sentence, index: int, allowed: str, what: str, default: str | None = None) -> str:
    text = _field(sentence, index)
    if not text and default is not None:
        return default
    if len(text) != 1 or text not in allowed:
        raise SentenceError("bad_field", f"{sentence.formatter} {what} {text!r}")
    return text


def _heading(degrees: float, sentence: Sentence) -> float:
    if not 0.0 <= degrees <= 360.0:
        raise SentenceError("bad_field", f"{sentence.formatter} heading {degrees}")
    return math.radians(degrees) % (2.0 * math.pi)


def _hdt(s: Sentence) -> list[Quantity]:
    # $--HDT,x.x,T
    _choice(s, 1, "T", "reference", default="T")
    return [Quantity("true_heading", _heading(_number(s, 0, "heading"), s), True)]


def _ths(s: Sentence) -> list[Quantity]:
    # $--THS,x.x,a  mode A autonomous, E estimated (dead reckoning), M manual, S simulator, V not valid
    mode = _choice(s, 1, "AEMSV", "mode")
    return [Quantity("true_heading", _heading(_number(s, 0, "heading"), s), mode != "V")]


def _hdm(s: Sentence) -> list[Quantity]:
    # $--HDM,x.x,M
    _choice(s, 1, "M", "reference", default="M")
    return [Quantity("magnetic_heading", _heading(_number(s, 0, "heading"), s), True)]


def _signed_east(s: Sentence, index: int, what: str) -> float | None:
    value = _optional_number(s, index, what)
    if value is None:
        return None
    return value * DEG if _choice(s, index + 1, "EW", what + " E/W") == "E" else -value * DEG


def _hdg(s: Sentence) -> list[Quantity]:
    # $--HDG,x.x,x.x,a,x.x,a  sensor heading, deviation E/W, variation E/W.
    # magnetic = sensor + deviation (E +), true = magnetic + variation (E +): applied here when
    # the sentence carries them, so the primary quantity names what the value has become. The
    # sensor heading itself always follows as `compass_heading` (what the daemon's "magnetic"
    # key takes: the daemon applies its own card and variation, which must not be applied twice).
    sensor = _heading(_number(s, 0, "sensor heading"), s)
    deviation = _signed_east(s, 1, "deviation")
    variation = _signed_east(s, 3, "variation")
    compass = Quantity("compass_heading", sensor, True)
    if deviation is None:
        return [compass]
    magnetic = (sensor + deviation) % (2.0 * math.pi)
    if variation is None:
        return [Quantity("magnetic_heading", magnetic, True), compass]
    return [Quantity("true_heading", (magnetic + variation) % (2.0 * math.pi), True), compass]


def _rot(s: Sentence) -> list[Quantity]:
    # $--ROT,x.x,A  degrees per minute, "-" = bow turns to port; status A valid / V invalid
    rate = _number(s, 0, "rate") * DEG / 60.0
    return [Quantity("rate_of_turn", rate, _choice(s, 1, "AV", "status") == "A")]


def _rsa(s: Sentence) -> list[Quantity]:
    # $--RSA,x.x,A,x.x,A  starboard (or single) sensor, status, port sensor, status; "-" = port.
    # Taken as degrees: the standard only promises "proportional", so calibrate in config if not 1:1.
    out: list[Quantity] = []
    if _field(s, 0):
        out.append(Quantity("rudder_angle", _number(s, 0, "starboard rudder") * DEG,
                            _choice(s, 1, "AV", "starboard status") == "A"))
    if _field(s, 2):
        out.append(Quantity("rudder_angle_port", _number(s, 2, "port rudder") * DEG,
                            _choice(s, 3, "AV", "port status") == "A"))
    if not out:
        raise SentenceError("bad_field", "RSA without a rudder angle")
    return out


def _cross_track(s: Sentence, magnitude_index: int, units: str) -> float:
    # Field "direction to steer": steer L means the vessel is right (starboard) of the track.
    # DESIGN.md's sign (α > 0 head to starboard) gives cross_track_error > 0 right of the track.
    magnitude = _number(s, magnitude_index, "cross-track error")
    steer = _choice(s, magnitude_index + 1, "LR", "direction to steer")
    scale = NAUTICAL_MILE_M if units == "N" else 1000.0
    return magnitude * scale * (1.0 if steer == "L" else -1.0)


def _mode_valid(s: Sentence, index: int) -> bool:
    # NMEA 2.3 positioning mode: N not valid, E estimated, S simulator are not a position to steer by.
    return _field(s, index) not in ("N", "E", "S", "V")


def _xte(s: Sentence) -> list[Quantity]:
    # $--XTE,A,A,x.x,a,N,a  status (Loran blink/SNR), status (cycle lock), magnitude, steer L/R, units, mode
    valid = _choice(s, 0, "AV", "status") == "A" and _choice(s, 1, "AV", "status") == "A"
    units = _choice(s, 4, "NK", "units", default="N")
    return [Quantity("cross_track_error", _cross_track(s, 2, units), valid and _mode_valid(s, 5))]


def _bearing(s: Sentence, index: int, what: str) -> tuple[str, float]:
    reference = _choice(s, index + 1, "TM", what + " reference")
    name = "bearing_to_waypoint" if reference == "T" else "bearing_to_waypoint_magnetic"
    return name, _heading(_number(s, index, what), s)


def _apb(s: Sentence) -> list[Quantity]:
    # $--APB,A,A,x.x,a,N,A,A,x.x,a,c--c,x.x,a,x.x,a,a  statuses, XTE magnitude, steer, units,
    # arrival circle, perpendicular, bearing origin→destination, M/T, destination id,
    # bearing present position→destination, M/T, heading to steer, M/T, mode
    valid = _choice(s, 0, "AV", "status") == "A" and _choice(s, 1, "AV", "status") == "A"
    valid = valid and _mode_valid(s, 14)
    units = _choice(s, 4, "NK", "units", default="N")
    out = [Quantity("cross_track_error", _cross_track(s, 2, units), valid)]
    if _field(s, 10):
        name, value = _bearing(s, 10, "bearing to destination")
        out.append(Quantity(name, value, valid))
    return out


def _rmb(s: Sentence) -> list[Quantity]:
    # $--RMB,A,x.x,a,c--c,c--c,llll.ll,a,yyyyy.yy,a,x.x,x.x,x.x,A,a  status, XTE (n.mi.), steer L/R,
    # origin id, destination id, lat, N/S, lon, E/W, range, bearing to destination (true), …, mode
    valid = _choice(s, 0, "AV", "status") == "A" and _mode_valid(s, 13)
    out = [Quantity("cross_track_error", _cross_track(s, 1, "N"), valid)]
    if _field(s, 10):
        out.append(Quantity("bearing_to_waypoint", _heading(_number(s, 10, "bearing"), s), valid))
    return out


def _radio_bearing(s: Sentence) -> list[Quantity]:
    # $PMNRB,x.x,R,A  bearing of the beacon in degrees, R relative to the bow (clockwise) or T true,
    # status A valid / V invalid (no signal, ambiguous). See docs/nmea0183.md.
    reference = _choice(s, 1, "RT", "reference")
    bearing = _heading(_number(s, 0, "bearing"), s)
    name = "radio_bearing" if reference == "R" else "radio_bearing_true"
    return [Quantity(name, bearing, _choice(s, 2, "AV", "status", default="A") == "A")]


def _target_number(s: Sentence) -> int:
    text = _field(s, 0)
    # Two digits in IEC 61162-1 (00–99); some radars number to 100 or 999, so up to three.
    if not 1 <= len(text) <= 3 or any(c not in "0123456789" for c in text):
        raise SentenceError("bad_field", f"{s.formatter} target number {text!r}")
    return int(text)


def target_bearing_name(number: int, reference: str = "R") -> str:
    """TTM's quantity for one target: "target_07_bearing" (relative) or "target_07_bearing_true"."""
    return f"target_{number:02d}_bearing" + ("" if reference == "R" else "_true")


def _ttm(s: Sentence) -> list[Quantity]:
    # $--TTM,xx,x.x,x.x,a,x.x,x.x,a,x.x,x.x,a,c--c,a,a,hhmmss.ss,a  target number, distance,
    # bearing from own ship, T true / R relative (clockwise from the bow), speed, course, T/R,
    # CPA, TCPA, units, name, status (L lost, Q acquiring, T tracking), reference target, UTC,
    # acquisition (the last two from NMEA 3.0 on). A radar sends one per target, so the quantity
    # names the target: only a mapping of that one target can feed "radio_bearing".
    number = _target_number(s)
    distance = _optional_number(s, 1, "target distance")
    if distance is not None and distance < 0.0:
        raise SentenceError("bad_field", f"TTM target distance {distance}")
    bearing = _heading(_number(s, 2, "bearing"), s)
    reference = _choice(s, 3, "TR", "bearing reference")
    tracking = _choice(s, 11, "LQT", "target status") == "T"  # lost or still acquiring: no bearing
    return [Quantity(target_bearing_name(number, reference), bearing, tracking)]


DECODERS: dict[str, Callable[[Sentence], list[Quantity]]] = {
    "HDT": _hdt, "THS": _ths, "HDM": _hdm, "HDG": _hdg, "ROT": _rot, "RSA": _rsa,
    "XTE": _xte, "APB": _apb, "RMB": _rmb, PROPRIETARY_RADIO_BEARING: _radio_bearing,
    "TTM": _ttm,
}


def decode(sentence: Sentence) -> list[Quantity]:
    """The sentence's quantities; SentenceError("unsupported") for formatters not decoded here."""
    decoder = DECODERS.get(sentence.formatter)
    if decoder is None or (sentence.talker == "P") != (sentence.formatter == PROPRIETARY_RADIO_BEARING):
        raise SentenceError("unsupported", sentence.address)
    return decoder(sentence)
