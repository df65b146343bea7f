"""Sentences read, checked against real captures from public sources (issue 4: "every sentence from
real device captures found in public documentation, cite them").

Only the sentence strings are taken from these sources (data, not code). Every checksum below was
recomputed here (`independent_checksum`) and matches the one published. "Device" says what the
source says emitted the line; "not named" means the source is a parser's test fixture or a comment
that does not say where the line came from. Sources without a repository are named by their file
id in the public code index used to find them (the index did not show the repository).

| id | sentence | source | device |
|---|---|---|---|
| NBP-gyro | HDT | OceanDataTools/openrvdas test/NBP1406/gyr1/raw/NBP1406_gyr1-2014-08-01 | RVIB Nathaniel B. Palmer gyrocompass "gyr1", cruise NBP1406, 2014-08-01 (lower-case checksum as logged) |
| NBP-s330 | HDT | OceanDataTools/openrvdas test/NBP1406/data/s330/raw/NBP1406_s330-2014-08-01 | same ship, Seapath 330 ("s330") |
| ACE | HDT, ROT | cpina/ace-it-presentation, Spanish deck (contents-es.md), slide "Strings NMEA" | Trimble GPS of RV Akademik Tryoshnikov, ACE expedition, 2016-12-31 |
| HHI | HDT, RSA, TTM | Hyundai Heavy Industries VAAS VDM parser test, NMEA0183ParserTest.java (code index id 10456275936) | ship lines (ALR/XDR/TTM/HTD of one bridge, 2015-02-28), device not named |
| GN9999 | THS, ROT | pynmea2 script with an IEC 61162-450 datagram "UdPbC…s:GN9999…", sent_at 2022-10-19 (code index id 772661705) | a GNSS heading receiver (talker GN, 57°42'N 11°57'E), model not named |
| SK-THS | THS | SignalK/nmea0183-signalk test/THS.ts | not named (fixture) |
| Merrimac-n2kd | HDM, HDG | SignalK/signalk-server samples/n2kd-183-merrimac.log | yacht Merrimac's NMEA 2000 bus converted by canboat n2kd (numeric talkers "04", "24") |
| Merrimac-GoFree | HDG; empty APB/RMB/XTE | SignalK/signalk-server samples/gofree-merrimac.log | Navico GoFree on the yacht Merrimac, no route active |
| Plaka | empty HDT/HDM/XTE | SignalK/signalk-server samples/plaka.log | a sailing boat's NMEA 0183 log (60°N 23°E), device not named |
| SK-RSA | RSA | SignalK/nmea0183-signalk test/RSA.js | not named (fixture) |
| SK-XTE, SK-APB | XTE, APB | SignalK/nmea0183-signalk test/XTE.js, test/APB.js | not named (fixture; the APB is the example widely quoted with a wrong "*82") |
| E80 | RMB; APB and RMB published with wrong checksums | phorton1/Arduino-NMEA0183 encode0183.cpp (comments) | Raymarine E80 chartplotter ("E80 … starts sending out these messages") |
| OpenCPN? | APB, RMB, XTE | Ruby TCP logger, example output 2015-12-15 (code index id 38307364230) | talker EC, "nan" fields, device not named |
| Fenix | APB | "Fenix Autopilot" MacuaAutopilot.cpp comment (code index id 12983124866) | talker EC, device not named |
| OlivSoft | RMB | Java test utils/AutoParse.java of nmea.parser.StringParsers (code index id 9020078588) | log from a passage (waypoint HAKAAU, Marquesas), device not named |

Not found: RSA from a named rudder-angle sensor (only fixtures and one unnamed ship line), and a
valued XTE from a named device. A THS with mode "D" (seen in a README, `$HETHS,327,D*30`, not in
the standard's A/E/M/S/V) is dropped as bad_field, by design.

Findings recorded by these tests (no parser change needed): HDG with deviation empty but variation
present (`$SDHDG,181.7,,,0.6,E`, Navico) is published as compass_heading and the variation is
left to the daemon's configuration; RMB's closing-velocity field "nan" (unread) does not drop it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import reduce

import pytest

from minorsky.drivers.nmea0183 import Nmea0183Source, decode, parse_sentence

NM = 1852.0


def deg(value: float) -> float:
    return math.radians(value) % (2.0 * math.pi)


def per_minute(degrees: float) -> float:
    return math.radians(degrees) / 60.0


@dataclass(frozen=True)
class Capture:
    line: str
    source: str                                   # an id of the docstring's table
    expected: tuple[tuple[str, float, bool], ...]  # (quantity, SI value, valid), read off the fields by hand


CAPTURES = [
    # HDT: heading, T
    Capture("$HEHDT,218.19,T*1c", "NBP-gyro", (("true_heading", deg(218.19), True),)),
    Capture("$HEHDT,217.05,T*1e", "NBP-gyro", (("true_heading", deg(217.05), True),)),
    Capture("$INHDT,218.26,T*1A", "NBP-s330", (("true_heading", deg(218.26), True),)),
    Capture("$GPHDT,232.39,T*0C", "ACE", (("true_heading", deg(232.39), True),)),
    Capture("$HEHDT,084.2,T*21", "HHI", (("true_heading", deg(84.2), True),)),
    # THS: heading, mode (V = not valid)
    Capture("$GNTHS,337.80,V*01", "GN9999", (("true_heading", deg(337.80), False),)),
    Capture("$GPTHS,123.456,A*30", "SK-THS", (("true_heading", deg(123.456), True),)),
    # ROT: °/min, "-" = bow to port; status
    Capture("$GPROT,-000.16,A*2B", "ACE", (("rate_of_turn", -per_minute(0.16), True),)),
    Capture("$GNROT,0.0,V*38", "GN9999", (("rate_of_turn", 0.0, False),)),
    # HDM: magnetic heading
    Capture("$04HDM,186.5,M*2C", "Merrimac-n2kd", (("magnetic_heading", deg(186.5), True),)),
    # HDG: sensor, deviation E/W, variation E/W
    Capture("$24HDG,182.1,00.0,E,00.0,E*45", "Merrimac-n2kd", (("true_heading", deg(182.1 + 0.0 + 0.0), True),
                                                                ("compass_heading", deg(182.1), True))),
    Capture("$SDHDG,181.7,,,0.6,E*3C", "Merrimac-GoFree", (("compass_heading", deg(181.7), True),)),
    # RSA: starboard (single) angle, status, port angle, status; "-" = port
    Capture("$IIRSA,10.5,A,,V*4D", "SK-RSA", (("rudder_angle", math.radians(10.5), True),)),
    Capture("$RIRSA,10.0,V*12", "SK-RSA", (("rudder_angle", math.radians(10.0), False),)),
    Capture("$AGRSA,-32.0,A,0.0,A*5A", "HHI", (("rudder_angle", math.radians(-32.0), True),
                                               ("rudder_angle_port", 0.0, True))),
    # XTE: statuses, magnitude, steer L/R, units; steer L = right of track = positive
    Capture("$GPXTE,A,A,0.67,L,N*6F", "SK-XTE", (("cross_track_error", 0.67 * NM, True),)),
    Capture("$ECXTE,A,A,0.000,L,N*4F", "OpenCPN?", (("cross_track_error", 0.0, True),)),
    # APB: statuses, XTE, steer, units, arrival, perpendicular, origin→dest bearing, dest id,
    # present position→dest bearing (field 11) and its reference, heading to steer, [mode]
    Capture("$GPAPB,A,A,0.10,R,N,V,V,011,M,DEST,011,M,011,M*3C", "SK-APB",
            (("cross_track_error", -0.10 * NM, True), ("bearing_to_waypoint_magnetic", deg(11.0), True))),
    Capture("$ECAPB,A,A,0.00,L,N,V,V,291.27,T,002,291.36,T,291.36,T*3E", "OpenCPN?",
            (("cross_track_error", 0.0, True), ("bearing_to_waypoint", deg(291.36), True))),
    Capture("$ECAPB,A,A,0.00,L,N,V,V,312.23,M,001,312.34,M,312.34,M*2A", "Fenix",
            (("cross_track_error", 0.0, True), ("bearing_to_waypoint_magnetic", deg(312.34), True))),
    # RMB: status, XTE (n.mi.), steer, origin, destination, lat, N/S, lon, E/W, range,
    # bearing to destination (true), closing velocity, arrival, [mode]
    Capture("$ECRMB,A,0.000,R,,Waypoint 8,0920.044,N,08214.648,W,0.12,269.8,,V,A*5B", "E80",
            (("cross_track_error", 0.0, True), ("bearing_to_waypoint", deg(269.8), True))),
    Capture("$ECRMB,A,0.000,L,001,002,3609.727,N,00522.316,W,0.821,291.359,nan,V*48", "OpenCPN?",
            (("cross_track_error", 0.0, True), ("bearing_to_waypoint", deg(291.359), True))),
    Capture("$IIRMB,A,0.00,L,,HAKAAU  ,,,,,026.60,173,,V,A*67", "OlivSoft",
            (("cross_track_error", 0.0, True), ("bearing_to_waypoint", deg(173.0), True))),
    # TTM: target 08, distance, bearing 52.19 T, …, status T (tracking)
    Capture("$RATTM,08,17.38,52.19,T,16.9,77.2,T,17.01,84.04,N,,T,,145934.00,M*0C", "HHI",
            (("target_08_bearing_true", deg(52.19), True),)),
]

# Real lines a device sent with no data in the fields we need: dropped as bad_field, never a reading.
EMPTY_CAPTURES = {
    "$IIHDT,,T*0C": "Plaka",
    "$IIHDM,,M*0C": "Plaka",
    "$GPXTE,A,A,,R,N,D*06": "Plaka",
    "$GPXTE,,,,,N,N*5E": "Merrimac-GoFree",
    "$GPAPB,,,,,,,,,,,,,,,N*26": "Merrimac-GoFree",
    "$GPRMB,,,,,,,,,,,,,,N*04": "Merrimac-GoFree",
    "$HETHS,327,D*30": "README (mode D is not a THS mode)",
}

# Published with a checksum that does not match their text: counted as checksum drops.
WRONG_CHECKSUM = {
    "$GPAPB,A,A,0.10,R,N,V,V,011,M,DEST,011,M,011,M*82": 0x3C,    # the widely quoted APB example
    "$ECAPB,A,A,0.010,R,N,V,V,,,Popa1,000.0,T,,,A*67": 0x6E,        # E80 comment
    "$ECRMB,A,0.010,R,,Popa1,0926.245,N,08214.523,W,6.20,000.0,,V,A*7E": 0x77,  # E80 comment
}


def independent_checksum(line: str) -> int:
    body = line[1:line.index("*")]
    return reduce(lambda acc, byte: acc ^ byte, body.encode("ascii"), 0)


def source() -> Nmea0183Source:
    # Every formatter mapped, so a good sentence always yields a reading.
    mapping = {name: name for name in ("HDT", "THS", "HDM", "HDG", "ROT", "RSA", "XTE", "APB", "RMB", "TTM")}
    return Nmea0183Source("captures", transport=None, mapping=mapping, clock=lambda: 0.0)  # type: ignore[arg-type]


def ids(captures: list[Capture]) -> list[str]:
    return [c.line.split(",")[0][1:] + "-" + c.source for c in captures]


def test_every_sentence_read_has_a_capture() -> None:
    formatters = {parse_sentence(c.line).formatter for c in CAPTURES}
    assert formatters == {"HDT", "THS", "HDM", "HDG", "ROT", "RSA", "XTE", "APB", "RMB", "TTM"}


@pytest.mark.parametrize("capture", CAPTURES, ids=ids(CAPTURES))
def test_capture_checksum_is_the_published_one(capture: Capture) -> None:
    assert independent_checksum(capture.line) == int(capture.line[-2:], 16)


@pytest.mark.parametrize("capture", CAPTURES, ids=ids(CAPTURES))
def test_capture_decodes_to_what_its_fields_say(capture: Capture) -> None:
    quantities = decode(parse_sentence(capture.line))
    assert [(q.name, q.valid) for q in quantities] == [(name, valid) for name, _, valid in capture.expected]
    for quantity, (_, value, _) in zip(quantities, capture.expected):
        assert quantity.value == pytest.approx(value, abs=1e-12)


@pytest.mark.parametrize("capture", CAPTURES, ids=ids(CAPTURES))
def test_capture_read_as_bytes_becomes_a_reading(capture: Capture) -> None:
    src = source()
    readings = src.feed((capture.line + "\r\n").encode("ascii"), 3.0)
    name, value, valid = capture.expected[0]
    formatter = parse_sentence(capture.line).formatter
    assert [(r.source, r.time, r.valid) for r in readings] == [(formatter, 3.0, valid)]
    assert readings[0].value == pytest.approx(value, abs=1e-12)
    assert src.stats == {"sentences": 1, "readings": 1}


@pytest.mark.parametrize("capture", CAPTURES, ids=ids(CAPTURES))
def test_capture_with_any_one_character_changed_is_dropped_and_counted(capture: Capture) -> None:
    for index in range(len(capture.line)):
        # Flipping the low bit always changes the character (and a hex digit's value, whatever its case).
        mutated = capture.line[:index] + chr(ord(capture.line[index]) ^ 1) + capture.line[index + 1:]
        src = source()
        assert src.readings_from_line(mutated, 0.0) == [], mutated
        stats = src.stats
        assert sum(stats.values()) == 1 and "sentences" not in stats, (mutated, stats)


@pytest.mark.parametrize("line", sorted(EMPTY_CAPTURES))
def test_captures_without_data_are_dropped_as_bad_field(line: str) -> None:
    assert independent_checksum(line) == int(line[-2:], 16)
    src = source()
    assert src.readings_from_line(line, 0.0) == []
    assert src.stats == {"bad_field": 1}


@pytest.mark.parametrize("line", sorted(WRONG_CHECKSUM))
def test_published_lines_with_a_wrong_checksum_are_counted(line: str) -> None:
    assert independent_checksum(line) == WRONG_CHECKSUM[line] != int(line[-2:], 16)
    src = source()
    assert src.readings_from_line(line, 0.0) == []
    assert src.stats == {"checksum": 1}
