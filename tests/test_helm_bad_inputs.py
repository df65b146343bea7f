"""The helm stays safe on readings no instrument can give and on a rudder sensor gone quiet:
impossible values are refused and counted against the source, a rate gear is never driven by a
stale rudder angle, and a change-over without a rudder sensor starts from the angle last ordered.
Fake-clock daemon on the simulated vessel (tests/fake_clock_rig.py)."""

from __future__ import annotations

import math
from pathlib import Path

from minorsky.daemon.sources import ReadingMapper
from minorsky.drivers.base import RawReading
from minorsky.estimation.health import INVALID_STATUS

from fake_clock_rig import Rig, write_config


def test_the_mapper_refuses_values_no_instrument_gives() -> None:
    mapper = ReadingMapper()
    assert mapper.map_one("gyrocompass", 2.0 * math.pi, 0.0).value == 0.0  # 360° is 0°
    for source, value in (("gyrocompass", -0.01), ("gyrocompass", 7.0), ("magnetic", 1e6),
                          ("rate_gyro", math.radians(251.0)), ("rudder_angle", math.radians(-61.0))):
        assert mapper.impossible(source, value)
        assert mapper.map_one(source, value, 0.0) is None
    assert mapper.out_of_range == {"gyrocompass": 2, "magnetic": 1, "rate_gyro": 1, "rudder_angle": 1}
    assert mapper.map_one("rudder_angle", math.radians(35.0), 0.0) is not None
    assert mapper.map_one("rate_gyro", math.radians(-70.0), 0.0) is not None  # a small boat's wave yaw in SS6
    assert not mapper.impossible("wind_speed", 1e9)  # not a source heading control reads


def test_one_absurd_rudder_reading_does_not_swing_the_ship(tmp_path: Path) -> None:
    rig = Rig(write_config(tmp_path))
    rig.step(20.0)
    set_heading = math.degrees(rig.daemon.assembly.loop.estimator.estimate().heading)
    rig.command(command="engage")
    rig.step(10.0)
    rig.daemon.readings.put(RawReading("rudder_angle", math.radians(99999.0), rig.time + rig.dt))
    worst_rate = 0.0
    for _ in range(60):
        rig.step(1.0)
        worst_rate = max(worst_rate, abs(math.degrees(rig.daemon.assembly.loop.estimator.estimate().rate)))
    assert rig.daemon.assembly.loop.mapper.out_of_range == {"rudder_angle": 1}
    assert worst_rate < 0.2                     # before: 7°/s and the rudder hard over both ways
    assert abs(rig.true_heading_deg() - set_heading) < 1.5


def test_a_compass_sending_nonsense_is_failed_as_invalid(tmp_path: Path) -> None:
    rig = Rig(write_config(tmp_path))
    rig.step(20.0)
    rig.filters.append(lambda source, value: 7.0 if source == "gyrocompass" else value)  # 401°
    rig.step(2.0)
    status = rig.status("gyrocompass")
    assert not status.healthy and status.reason == INVALID_STATUS


def test_follow_up_holds_a_rate_gear_whose_rudder_sensor_died(tmp_path: Path) -> None:
    rig = Rig(write_config(tmp_path))  # the Mariner: a rate gear
    rig.step(20.0)
    rig.command(command="follow_up", rudder_degrees=5.0)
    rig.step(1.0)
    silent = {"on": True}
    rig.filters.append(lambda source, value: None if source == "rudder_angle" and silent["on"] else value)
    rig.step(3.0)  # past the 2 s feedback timeout
    assert rig.gear.value == 0.0
    assert "steering_failure" in rig.daemon.supervisor.active()
    held_at = math.degrees(rig.vessel.truth().rudder)
    rig.step(20.0)
    assert abs(math.degrees(rig.vessel.truth().rudder) - held_at) < 0.2  # before: it ran on into the stop
    silent["on"] = False  # the sensor is back: the rudder goes to the set angle, the alarm clears
    rig.step(10.0)
    assert abs(math.degrees(rig.vessel.truth().rudder) - 5.0) < 0.5
    assert "steering_failure" not in rig.daemon.supervisor.active()


def test_change_over_without_a_rudder_sensor_starts_from_the_ordered_angle(tmp_path: Path) -> None:
    rig = Rig(write_config(tmp_path, vessel="fast_boat", extra="[sim.rudder_sensor]\nenabled = false"))
    assert rig.gear.steering == "angle"
    rig.step(20.0)
    rig.command(command="follow_up", rudder_degrees=20.0)
    rig.step(5.0)
    assert rig.daemon.assembly.loop.rudder_angle is None
    rig.command(command="engage")
    rig.step(rig.dt)
    assert abs(math.degrees(rig.gear.value) - 20.0) < 1.0  # before: about 0°, a jump at full gear rate
