"""What the MAVLink drivers refuse or report: out-of-range headings, unacknowledged rudder orders."""

from __future__ import annotations

import math
from typing import Any

import pytest

from minorsky.drivers.base import RawReading
from minorsky.drivers.mavlink.fc import MavlinkDriver
from minorsky.drivers.mavlink.gear import ACK_TIMEOUT_S, MavlinkGear
from minorsky.drivers.mavlink.link import mavlink
from minorsky.drivers.mavlink.pwm import PwmCalibration
from minorsky.drivers.mavlink.settings import MavlinkSection, RudderOutputSection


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


# --- a flight controller that never acknowledges DO_SET_ACTUATOR --------------------------------
class CapturingLink:
    """Stands in for MavlinkLink: encodes each message with a real MAVLink encoder and keeps it."""

    system_id, component_id = 1, 191

    def __init__(self) -> None:
        self.mav = mavlink.MAVLink(None, 1, 191)
        self.sent: list[Any] = []

    def on(self, kind: str, handler: Any) -> None:
        pass

    def send(self, encode: Any) -> bool:
        self.sent.append(encode(self.mav))
        return True


class Ack:
    def __init__(self, result: int, system: int = 1, component: int = 1,
                 command: int = mavlink.MAV_CMD_DO_SET_ACTUATOR) -> None:
        self.command, self.result = command, result
        self._source = (system, component)

    def get_srcSystem(self) -> int:
        return self._source[0]

    def get_srcComponent(self) -> int:
        return self._source[1]


class GearRig:
    def __init__(self) -> None:
        self.now = 0.0
        self.reports: list[tuple[bool, str]] = []
        self.link = CapturingLink()
        settings = RudderOutputSection(method="actuator")
        calibration = PwmCalibration(settings.pwm_min_us, settings.pwm_trim_us, settings.pwm_max_us,
                                     settings.reversed, math.radians(35))
        self.gear = MavlinkGear(self.link, settings, calibration, (1, 1),  # type: ignore[arg-type]
                                report=lambda bad, reason: self.reports.append((bad, reason)), clock=lambda: self.now)

    def run(self, seconds: float, ack: Ack | None = None, step: float = 0.1) -> None:
        """The control loop orders and the sender sends every `step` s; the FC answers with `ack`."""
        end = self.now + seconds
        while self.now < end - 1e-9:
            self.gear.order(math.radians(10))
            self.gear.send_due()
            if ack is not None:
                self.gear._on_ack(ack)
            self.now += step


def test_no_ack_for_longer_than_the_timeout_reports_the_gear_link_fault(caplog: pytest.LogCaptureFixture) -> None:
    rig = GearRig()
    rig.run(ACK_TIMEOUT_S - 0.05)
    assert rig.reports == []
    rig.run(0.5)
    assert len(rig.reports) == 1 and rig.reports[0][0] and "not acknowledged" in rig.reports[0][1]
    assert any(r.levelname == "ERROR" and "acknowledged" in r.getMessage() for r in caplog.records)
    rig.run(2.0)
    assert len(rig.reports) == 1                                    # reported once
    rig.run(0.1, Ack(mavlink.MAV_RESULT_ACCEPTED))
    assert rig.reports[-1][0] is False                              # the next ACCEPTED clears it


def test_accepted_acks_keep_the_link_good() -> None:
    rig = GearRig()
    rig.run(5.0, Ack(mavlink.MAV_RESULT_ACCEPTED))
    assert rig.reports == [] and rig.gear.acks == {mavlink.MAV_RESULT_ACCEPTED: 50}


def test_an_ack_from_another_component_does_not_count() -> None:
    rig = GearRig()
    rig.run(2.0, Ack(mavlink.MAV_RESULT_ACCEPTED, component=191))   # e.g. a companion computer
    assert len(rig.reports) == 1 and rig.reports[0][0]


def test_refusals_report_once_even_when_silence_follows() -> None:
    rig = GearRig()
    rig.run(3.0, Ack(mavlink.MAV_RESULT_DENIED))
    assert [bad for bad, _ in rig.reports] == [True] and "refuses" in rig.reports[0][1]


def test_a_pause_in_ordering_is_not_silence() -> None:
    rig = GearRig()
    rig.run(0.5, Ack(mavlink.MAV_RESULT_ACCEPTED))
    rig.run(0.3)                      # orders go out, the acks are still on their way ...
    rig.gear.hold()                   # ... and the helm stops ordering
    rig.gear.send_due()
    rig.now += 10.0
    rig.run(0.5, Ack(mavlink.MAV_RESULT_ACCEPTED))
    assert rig.reports == []
