"""What the MAVLink drivers refuse or report: out-of-range headings."""

from __future__ import annotations

import math
from typing import Any

import pytest

from minorsky.drivers.base import RawReading
from minorsky.drivers.mavlink.fc import MavlinkDriver
from minorsky.drivers.mavlink.pwm import PwmCalibration
from minorsky.drivers.mavlink.settings import MavlinkSection


class IdleLink:
    def on(self, *args: Any) -> None:
        pass

    def on_idle(self, *args: Any) -> None:
        pass


class ListSink:
    def __init__(self) -> None:
        self.readings: list[RawReading] = []

    def put(self, reading: RawReading) -> None:
        self.readings.append(reading)


class PositionMessage:
    def __init__(self, hdg: int) -> None:
        self.hdg = hdg

    def get_srcSystem(self) -> int:
        return 1

    def get_srcComponent(self) -> int:
        return 1

    def get_type(self) -> str:
        return "GLOBAL_POSITION_INT"


def position_driver() -> tuple[MavlinkDriver, ListSink]:
    section = MavlinkSection(flight_controller=True, component_id=191, position_heading="magnetic")
    driver = MavlinkDriver([IdleLink()], section, PwmCalibration(1100, 1500, 1900, False, 0.6), None,  # type: ignore[list-item]
                           lambda: 1.0, 0.0)
    sink = ListSink()
    driver.sink = sink
    return driver, sink


@pytest.mark.parametrize("hdg", [36000, 40000, 65534])
def test_a_position_heading_beyond_359_99_deg_gives_no_reading(hdg: int) -> None:
    driver, sink = position_driver()
    driver._on_message(PositionMessage(hdg))
    assert sink.readings == []
    assert driver.rejected["out_of_range"] == 1


def test_position_headings_in_range_and_unknown() -> None:
    driver, sink = position_driver()
    for hdg in (0, 9000, 35999, 65535):   # 65535: unknown, no reading and no rejection
        driver._on_message(PositionMessage(hdg))
    assert [r.source for r in sink.readings] == ["magnetic"] * 3
    assert [r.value for r in sink.readings] == pytest.approx([0.0, math.pi / 2, math.radians(359.99)])
    assert driver.rejected["out_of_range"] == 0
