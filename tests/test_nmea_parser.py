"""NMEA 0183 framing, sentences read, sentences written (drivers/nmea0183)."""

from __future__ import annotations

import math
from collections import Counter
from functools import reduce

import pytest

from minorsky.drivers.nmea0183 import (HeadingControlData, LineReader, Nmea0183Source, SentenceError, checksum,
                                       decode, encode_alr, encode_hdt, encode_htd, encode_rot, encode_rsa,
                                       parse_sentence, render)

# Captures from public documentation (checksums as published, checked below):
CAPTURES = {
    "$HEHDT,341.8,T*21": "gpsd driver_nmea0183.c, quoted by the Rust nmea crate's parse_hdt docs",
    "$RCHDT,335.2,T*34": "NAVIS NavDP 4000 operation manual, HDT example",
    "$GPHDT,74.20,T*34": "NOAA PSL ATOMIC 2020 cruise, RV Ronald H. Brown gps raw log 20014",
    "$GPHDT,228.02,T*0F": "NOAA PSL PISTON 2019 cruise, RV Sally Ride gps raw log 19259",
}
# Trimble SPSx80 user guide, table A.14, prints "$GPROT,35.6,A*4E": its checksum is wrong (01).
TRIMBLE_ROT_EXAMPLE = "$GPROT,35.6,A*4E"


def independent_checksum(body: str) -> int:
    return reduce(lambda acc, byte: acc ^ byte, body.encode("ascii"), 0)


def with_checksum(body: str) -> str:
    return f"${body}*{independent_checksum(body):02X}\r\n"


def source() -> Nmea0183Source:
    return Nmea0183Source("test", transport=None, clock=lambda: 0.0)  # type: ignore[arg-type]


@pytest.mark.parametrize("line", sorted(CAPTURES))
def test_published_captures_check_and_parse(line: str) -> None:
    body, given = line[1:].split("*")
    assert checksum(body) == independent_checksum(body) == int(given, 16)
    sentence = parse_sentence(line)
    assert sentence.formatter == "HDT"
    [quantity] = decode(sentence)
    assert quantity.name == "true_heading" and quantity.valid
    assert quantity.value == pytest.approx(math.radians(float(sentence.fields[0])))


def test_checksum_vectors_are_computed_not_trusted() -> None:
    assert checksum("") == 0
    assert checksum("A") == 0x41
    assert checksum("AB") == 0x41 ^ 0x42 == 0x03
    assert checksum("HEHDT,341.8,T") == 0x21


def test_published_example_with_a_wrong_checksum_is_counted_not_raised() -> None:
    assert independent_checksum("GPROT,35.6,A") == 0x01
    src = source()
    assert src.readings_from_line(TRIMBLE_ROT_EXAMPLE, 0.0) == []
    assert src.stats["checksum"] == 1


@pytest.mark.parametrize(("line", "reason"), [
    (with_checksum("HEHDT,12.0,T").replace("*", "*F"), "framing"),
    ("$HEHDT,12.0,T", "no_checksum"),
    ("$HEHDT,12.0,T*00", "checksum"),
    (with_checksum("HEHDT," + "1" * 80 + ",T"), "too_long"),
    ("HEHDT,12.0,T*00", "framing"),
    (with_checksum("HEHDT,abc,T"), "bad_field"),
    (with_checksum("HEHDT,,T"), "bad_field"),
    (with_checksum("HEHDT,nan,T"), "bad_field"),
    (with_checksum("HEHDT,400.0,T"), "bad_field"),
    (with_checksum("HEHDT,12.0,M"), "bad_field"),
    (with_checksum("HEROT,3.0,X"), "bad_field"),
    (with_checksum("HETHS,12.0,Q"), "bad_field"),
    (with_checksum("GPGGA,1,2,3"), "unsupported"),
    (with_checksum("hehdt,12.0,T"), "framing"),
    ("$HEHDT,1\x012.0,T*00", "bad_character"),
])
def test_bad_sentences_are_dropped_by_reason(line: str, reason: str) -> None:
    src = source()
    assert src.readings_from_line(line, 0.0) == []
    assert src.stats == {reason: 1}


def test_82_characters_is_the_limit() -> None:
    def sentence_of(total: int) -> str:
        # $HEHDT,1…1,T*hh\r\n: 1 + 6 + n + 2 + 3 + 2 = total
        return with_checksum("HEHDT," + "1" * (total - 14) + ",T")
    assert len(sentence_of(82)) == 82 and len(sentence_of(83)) == 83
    parse_sentence(sentence_of(82))
    with pytest.raises(SentenceError) as error:
        parse_sentence(sentence_of(83))
    assert error.value.reason == "too_long"


def test_true_heading_ths_mode_v_is_invalid() -> None:
    [ok] = decode(parse_sentence(with_checksum("HETHS,123.4,A")))
    [bad] = decode(parse_sentence(with_checksum("HETHS,123.4,V")))
    assert ok.valid and not bad.valid
    assert ok.value == pytest.approx(math.radians(123.4)) == bad.value


def test_heading_360_wraps_to_0() -> None:
    [q] = decode(parse_sentence(with_checksum("HEHDT,360.0,T")))
    assert q.value == pytest.approx(0.0)


def test_hdm_and_raw_hdg_are_compass_for_the_daemon_to_correct() -> None:
    [hdm] = decode(parse_sentence(with_checksum("HCHDM,245.1,M")))
    [hdg] = decode(parse_sentence(with_checksum("HCHDG,245.1,,,,")))
    assert hdm.name == "magnetic_heading" and hdg.name == "compass_heading"
    assert hdm.value == pytest.approx(math.radians(245.1)) == hdg.value


def test_hdg_deviation_and_variation_are_applied_east_positive() -> None:
    q, sensor = decode(parse_sentence(with_checksum("HCHDG,100.0,2.0,W,5.0,E")))
    assert q.name == "true_heading"
    assert q.value == pytest.approx(math.radians(100.0 - 2.0 + 5.0))
    assert sensor.name == "compass_heading" and sensor.value == pytest.approx(math.radians(100.0))
    q, _ = decode(parse_sentence(with_checksum("HCHDG,1.0,2.0,W,5.0,W")))
    assert q.value == pytest.approx(math.radians(360.0 + 1.0 - 2.0 - 5.0))
    q, sensor = decode(parse_sentence(with_checksum("HCHDG,100.0,3.0,E,,")))
    assert q.name == "magnetic_heading" and q.value == pytest.approx(math.radians(103.0))
    assert sensor.name == "compass_heading" and sensor.value == pytest.approx(math.radians(100.0))


def test_rot_sign_units_and_status() -> None:
    [port] = decode(parse_sentence(with_checksum("TIROT,-30.0,A")))
    [stbd] = decode(parse_sentence(with_checksum("TIROT,12.0,V")))
    assert port.value == pytest.approx(-math.radians(30.0) / 60.0) and port.valid
    assert stbd.value == pytest.approx(math.radians(12.0) / 60.0) and stbd.value > 0 and not stbd.valid


def test_rsa_sign_status_and_port_sensor() -> None:
    [single] = decode(parse_sentence(with_checksum("AGRSA,-10.5,A,,")))
    assert single.name == "rudder_angle" and single.value == pytest.approx(math.radians(-10.5)) and single.valid
    stbd, port = decode(parse_sentence(with_checksum("AGRSA,5.0,V,-4.0,A")))
    assert not stbd.valid and stbd.value > 0
    assert port.name == "rudder_angle_port" and port.value == pytest.approx(math.radians(-4.0)) and port.valid


def test_cross_track_error_is_positive_right_of_track_from_the_steer_indicator() -> None:
    # Steer L: the vessel is to starboard (right) of the track.
    [right] = decode(parse_sentence(with_checksum("GPXTE,A,A,0.10,L,N,A")))
    [left] = decode(parse_sentence(with_checksum("GPXTE,A,A,0.10,R,N,D")))
    [lost] = decode(parse_sentence(with_checksum("GPXTE,V,A,0.10,R,N,N")))
    assert right.value == pytest.approx(185.2) and left.value == pytest.approx(-185.2)
    assert right.valid and left.valid and not lost.valid


def test_apb_cross_track_and_bearing_to_waypoint() -> None:
    line = with_checksum("GPAPB,A,A,0.05,R,N,V,V,011.0,T,WPT1,012.5,T,013.0,T,A")
    xte, bearing = decode(parse_sentence(line))
    assert xte.value == pytest.approx(-0.05 * 1852.0) and xte.valid
    assert bearing.name == "bearing_to_waypoint" and bearing.value == pytest.approx(math.radians(12.5))
    _, magnetic = decode(parse_sentence(with_checksum("GPAPB,A,A,0.05,R,N,V,V,011.0,M,WPT1,012.5,M,013.0,M")))
    assert magnetic.name == "bearing_to_waypoint_magnetic"


def test_rmb_cross_track_and_bearing_to_waypoint() -> None:
    line = with_checksum("GPRMB,A,0.66,L,003,004,4917.24,N,12309.57,W,001.3,052.5,000.5,V,A")
    xte, bearing = decode(parse_sentence(line))
    assert xte.value == pytest.approx(0.66 * 1852.0) and xte.valid
    assert bearing.value == pytest.approx(math.radians(52.5)) and bearing.valid
    xte, _ = decode(parse_sentence(with_checksum("GPRMB,V,0.66,L,003,004,4917.24,N,12309.57,W,001.3,052.5,000.5,V,A")))
    assert not xte.valid


def test_radio_bearing_plain_form() -> None:
    [q] = decode(parse_sentence(with_checksum("PMNRB,350.0,R,A")))
    assert q.name == "radio_bearing" and q.value == pytest.approx(math.radians(350.0)) and q.valid
    [q] = decode(parse_sentence(with_checksum("PMNRB,12.0,T,V")))
    assert q.name == "radio_bearing_true" and not q.valid
    with pytest.raises(SentenceError):
        decode(parse_sentence(with_checksum("DFMNRB,1,R,A")))  # not a proprietary address: framing


def test_mapping_and_talker_filter() -> None:
    src = Nmea0183Source("t", transport=None, mapping={"HDT": "gyrocompass", "APB.bearing_to_waypoint": "btw"},  # type: ignore[arg-type]
                         talkers={"HE"}, clock=lambda: 0.0)
    [r] = src.readings_from_line(with_checksum("HEHDT,90.0,T"), 7.5)
    assert (r.source, r.time, r.valid) == ("gyrocompass", 7.5, True)
    assert r.value == pytest.approx(math.pi / 2)
    assert src.readings_from_line(with_checksum("GPHDT,90.0,T"), 0.0) == []
    assert src.stats["talker"] == 1
    src.talkers = None
    [r] = src.readings_from_line(with_checksum("GPAPB,A,A,0.05,R,N,V,V,011.0,T,WPT1,012.5,T,013.0,T,A"), 0.0)
    assert r.source == "btw"
    assert src.readings_from_line(with_checksum("TIROT,1.0,A"), 0.0) == []
    assert src.stats["unmapped"] == 1


def test_line_reader_survives_garbage_partial_lines_and_non_ascii() -> None:
    drops: Counter[str] = Counter()
    reader = LineReader(drops)
    good = with_checksum("HEHDT,10.0,T").encode()
    assert reader.feed(b"\xff\xfe\x00junk" + good[:7]) == []
    assert reader.feed(good[7:]) == [good.decode().rstrip("\r\n")]
    assert drops["garbage"] == 1
    assert reader.feed(b"$HEHDT,1\xe9.0,T*00\r\n") == [] and drops["encoding"] == 1
    assert reader.feed(b"x" * 2000) == [] and drops["too_long"] == 1
    assert reader.feed(b"tail of the long line\r\n" + good) == [good.decode().rstrip("\r\n")]
    # a sentence cut off by another start character: the later one wins
    lines = reader.feed(b"$HEHDT,1" + good)
    assert lines == [good.decode().rstrip("\r\n")] and drops["garbage"] == 2
    assert reader.feed(b"$HEHDT,10.0,T*00", end_of_message=True) == ["$HEHDT,10.0,T*00"]


def test_random_bytes_never_raise() -> None:
    import random
    rng = random.Random(4)
    src = source()
    good = with_checksum("HEHDT,10.0,T").encode()
    for _ in range(2000):
        data = bytearray(good)
        for _ in range(rng.randint(0, 3)):
            data[rng.randrange(len(data))] = rng.randrange(256)
        src.feed(bytes(data) + bytes(rng.randrange(256) for _ in range(rng.randint(0, 5))), 0.0)
    stats = src.stats
    assert stats["sentences"] > 0 and sum(v for k, v in stats.items() if k not in ("sentences", "readings")) > 0


@pytest.mark.parametrize("value", [0.0, 1.0, math.radians(359.96), 2 * math.pi - 1e-9, 4.0])
def test_hdt_round_trip(value: float) -> None:
    [q] = decode(parse_sentence(encode_hdt(value)))
    assert abs(math.remainder(q.value - value, 2 * math.pi)) < math.radians(0.05)


@pytest.mark.parametrize(("rate", "valid"), [(-0.01, True), (0.02, False), (0.0, True)])
def test_rot_round_trip(rate: float, valid: bool) -> None:
    line = encode_rot(rate, valid)
    [q] = decode(parse_sentence(line))
    assert q.value == pytest.approx(rate, abs=math.radians(0.05) / 60) and q.valid == valid


def test_rsa_round_trip() -> None:
    stbd, port = decode(parse_sentence(encode_rsa(math.radians(-12.3), True, math.radians(4.0), False)))
    assert stbd.value == pytest.approx(math.radians(-12.3)) and stbd.valid
    assert port.value == pytest.approx(math.radians(4.0)) and not port.valid
    [only] = decode(parse_sentence(encode_rsa(0.1)))
    assert only.value == pytest.approx(math.radians(round(math.degrees(0.1), 1)))


def test_htd_field_order() -> None:
    data = HeadingControlData(steering_mode="S", rudder_angle=math.radians(-5.0), turn_mode="T",
                              rudder_limit=math.radians(35.0), off_heading_limit=math.radians(10.0),
                              turn_rate=math.radians(30.0) / 60.0, heading_to_steer=math.radians(270.0),
                              rudder_within_limits=True, heading_within_limits=False,
                              vessel_heading=math.radians(268.5))
    sentence = parse_sentence(encode_htd(data))
    assert sentence.address == "AGHTD" and len(sentence.fields) == 17
    assert sentence.fields == ("V", "5.0", "L", "S", "T", "35.0", "10.0", "", "30.0", "270.0", "", "", "T",
                               "A", "V", "", "268.5")


def test_alr_fields_and_text_fit() -> None:
    sentence = parse_sentence(encode_alr(7, active=True, acknowledged=False, text="Off heading, 12*3"))
    assert sentence.fields == ("", "007", "A", "V", "Off heading 123")
    long = encode_alr(123, active=False, acknowledged=True, text="x" * 200, utc_time="120000.00")
    assert len(long) == 82 and parse_sentence(long).fields[1:4] == ("123", "V", "A")
    with pytest.raises(ValueError):
        encode_alr(1000, True, False, "")


def test_render_refuses_reserved_characters_and_overlength() -> None:
    with pytest.raises(ValueError):
        render("AGTXT", ["a*b"])
    with pytest.raises(ValueError):
        render("AGTXT", ["x" * 80])
    assert parse_sentence(render("AGTXT", ["ok"])).fields == ("ok",)


def test_an_unknown_rudder_angle_is_sent_as_no_data_not_as_midships() -> None:
    sentence = encode_rsa(None)
    assert sentence.split("*")[0].split(",")[1:3] == ["", "V"]
    with pytest.raises(SentenceError, match="without a rudder angle"):  # a receiver takes no angle from it
        decode(parse_sentence(sentence))
