"""NMEA 0183 sources: what reaches the daemon's keys (HDG's corrections not applied twice)."""

from __future__ import annotations

import logging
import math

import pytest

from minorsky.drivers.nmea0183 import Nmea0183Source, render
from minorsky.drivers.nmea0183.source import DEFAULT_MAPPING


def source(mapping: dict[str, str] | None = None) -> Nmea0183Source:
    return Nmea0183Source("compass", transport=None, mapping=mapping, clock=lambda: 0.0)  # type: ignore[arg-type]


@pytest.mark.parametrize("fields", [["100.0", "", "", "", ""],          # sensor only
                                    ["100.0", "", "", "7.0", "W"],      # variation only (Navico)
                                    ["100.0", "2.0", "E", "", ""],      # deviation only
                                    ["100.0", "2.0", "E", "7.0", "W"]])  # both
def test_default_mapping_publishes_the_uncorrected_sensor_heading_as_magnetic(fields: list[str]) -> None:
    # The daemon applies its card and variation to "magnetic": anything the sentence already
    # applied would be applied twice (HDG,100,2,E,7,W read as 95° and corrected again to 88°).
    src = source()
    readings = src.readings_from_line(render("HCHDG", fields), 0.0)
    assert [(r.source, r.valid) for r in readings] == [("magnetic", True)]
    assert readings[0].value == pytest.approx(math.radians(100.0))


@pytest.mark.parametrize("mapping", [{"HDG": "magnetic"}, {"HDG.true_heading": "magnetic"},
                                     {"HDG.magnetic_heading": "magnetic"}])
def test_a_corrected_hdg_heading_is_not_published_as_magnetic(
        mapping: dict[str, str], caplog: pytest.LogCaptureFixture) -> None:
    src = source(mapping)
    with caplog.at_level(logging.WARNING):
        for _ in range(3):
            for fields in (["100.0", "2.0", "E", "7.0", "W"], ["100.0", "2.0", "E", "", ""]):
                assert src.readings_from_line(render("HCHDG", fields), 0.0) == []
    assert src.stats["unmapped"] == 6
    warnings = [r for r in caplog.records if r.levelno == logging.WARNING]
    assert 1 <= len(warnings) <= 2 and all("compass_heading" in r.getMessage() for r in warnings)   # once per quantity


def test_an_hdg_without_corrections_still_maps_by_its_primary_quantity() -> None:
    src = source({"HDG": "magnetic"})
    [reading] = src.readings_from_line(render("HCHDG", ["245.1", "", "", "", ""]), 0.0)
    assert reading.source == "magnetic" and reading.value == pytest.approx(math.radians(245.1))


def test_hdg_true_heading_can_go_to_another_key() -> None:
    src = source({"HDG.true_heading": "gyrocompass"})
    [reading] = src.readings_from_line(render("HCHDG", ["100.0", "2.0", "E", "7.0", "W"]), 0.0)
    assert reading.source == "gyrocompass" and reading.value == pytest.approx(math.radians(95.0))


def test_the_default_mapping_names_the_sensor_heading() -> None:
    assert DEFAULT_MAPPING.get("HDG.compass_heading") == "magnetic" and "HDG" not in DEFAULT_MAPPING


# --- corrupt input is logged, rate-limited ------------------------------------------------------
def test_corrupt_sentences_are_warned_about_once_per_reason(caplog: pytest.LogCaptureFixture) -> None:
    src = source()
    bad = [b"$HEHDT,123.4,T*00\r\n",                          # checksum
           b"$HEHDT,123.4,T\r\n",                              # no checksum
           b"$HEHDT,12\xe93.4,T*11\r\n",                       # not ASCII
           render("HEHDT", ["400.0", "T"]).encode(),           # out of range
           b"noise$HEHDT,1.0,T*00\r\n"]                        # garbage before a (bad) sentence
    with caplog.at_level(logging.WARNING, logger="minorsky.drivers.nmea0183.source"):
        for _ in range(20):
            for data in bad:
                src.feed(data, 0.0)
        src.feed(render("HEGGA", ["x"]).encode(), 0.0)         # not ours: counted, not logged
    messages = [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING]
    reasons = {m.split("(")[1].split(")")[0] for m in messages}
    assert reasons == {"checksum", "no_checksum", "encoding", "bad_field", "garbage"}
    assert len(messages) == 5                                  # one each, not 100
    assert any("'$HEHDT,123.4,T*00'" in m for m in messages)   # the line, quoted
    assert src.stats["checksum"] == 40 and src.stats["unsupported"] == 1


def test_the_sentence_s_own_corrections_are_named_in_one_warning(caplog: pytest.LogCaptureFixture) -> None:
    # A daemon left at variation 0 would steer off by the sentence's 7°: that must be loud.
    src = source()
    with caplog.at_level(logging.WARNING):
        for _ in range(3):
            src.readings_from_line(render("HCHDG", ["100.0", "2.0", "E", "7.0", "W"]), 0.0)
    warnings = [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING]
    assert len(warnings) == 1
    assert "deviation + variation -5.0°" in warnings[0] and "variation_deg" in warnings[0]
