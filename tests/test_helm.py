"""Helm commands on a daemon stepped by hand on a fake clock (tests/helm_rig.py)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from minorsky.daemon.helm import CommandError

from helm_rig import Rig, write_config


@pytest.fixture
def engaged(tmp_path: Path) -> Rig:
    rig = Rig(write_config(tmp_path))
    rig.step(400)  # the sources are proven and the estimate has settled
    assert rig.daemon.command({"command": "engage"})["mode"] == "auto"
    rig.step(20)
    return rig


def _angle_deg(a: float, b: float) -> float:
    return (a - b + 180.0) % 360.0 - 180.0


def test_two_adjustments_in_one_batch_add_up(engaged: Rig) -> None:
    before = engaged.set_heading_deg()
    first, second = engaged.queue(command="adjust", degrees=10.0), engaged.queue(command="adjust", degrees=10.0)
    engaged.step()
    assert first.reply["ok"] and second.reply["ok"]
    # Each reply reports the set heading that command made, not the one before it.
    assert _angle_deg(first.reply["set_heading_deg"], before) == pytest.approx(10.0)
    assert _angle_deg(second.reply["set_heading_deg"], before) == pytest.approx(20.0)
    assert _angle_deg(engaged.set_heading_deg(), before) == pytest.approx(20.0)


def test_an_adjustment_after_a_heading_in_the_same_batch_starts_from_it(engaged: Rig) -> None:
    heading = engaged.queue(command="heading", degrees=90.0)
    adjust = engaged.queue(command="adjust", degrees=5.0)
    engaged.step()
    assert heading.reply["set_heading_deg"] == pytest.approx(90.0)
    assert adjust.reply["set_heading_deg"] == pytest.approx(95.0)
    assert engaged.set_heading_deg() == pytest.approx(95.0)


def test_an_adjustment_keeps_the_pending_way_round(engaged: Rig) -> None:
    # From about 045°, 090° the long way (to port); the adjustment refines it, it does not
    # turn the ship the short way instead.
    engaged.queue(command="heading", degrees=90.0, direction="port")
    engaged.queue(command="adjust", degrees=5.0)
    engaged.step(40)
    reference = engaged.daemon.last_result.reference
    assert reference.turning and reference.rate < 0.0


def test_an_adjustment_back_past_the_ship_does_not_keep_a_full_turn(engaged: Rig) -> None:
    # From about 045°: 040° to port (5° port), then +20° makes 060°: 15° to starboard, not the
    # 345° port turn that keeping the way round would give.
    engaged.queue(command="heading", degrees=40.0, direction="port")
    engaged.queue(command="adjust", degrees=20.0)
    engaged.step(40)
    reference = engaged.daemon.last_result.reference
    assert reference.turning and reference.rate > 0.0
    assert _angle_deg(engaged.set_heading_deg(), 60.0) == pytest.approx(0.0, abs=0.5)


def test_a_half_turn_adjustment_back_past_the_ship_takes_the_short_way(engaged: Rig) -> None:
    # From about 045°: 215° to starboard (170°), then −180° makes 035°: 10° to port, not 350°
    # to starboard (the wrap at exactly 180° once kept the way round).
    here = engaged.set_heading_deg()
    engaged.queue(command="heading", degrees=(here + 170.0) % 360.0, direction="starboard")
    engaged.queue(command="adjust", degrees=-180.0)
    engaged.step(40)
    assert engaged.daemon.last_result.reference.rate < 0.0


def test_status_between_command_and_tick_reports_the_commanded_heading(engaged: Rig) -> None:
    engaged.daemon.command({"command": "heading", "degrees": 120.0})
    assert engaged.daemon.status()["set_heading_deg"] == pytest.approx(120.0)
    engaged.daemon.command({"command": "standby"})
    assert engaged.daemon.status()["set_heading_deg"] is None  # the untaken target does not outlive AUTO


def test_adjust_refused_outside_auto(tmp_path: Path) -> None:
    rig = Rig(write_config(tmp_path))
    rig.step(5)
    with pytest.raises(CommandError, match="AUTO"):
        rig.daemon.command({"command": "adjust", "degrees": 5.0})


@pytest.mark.parametrize("degrees", [1e308, 200.0, -180.5, 10**400], ids=["1e308", "200", "-180.5", "400-digit"])
def test_adjust_beyond_half_a_turn_is_refused_and_names_the_field(engaged: Rig, degrees: float) -> None:
    before = engaged.set_heading_deg()
    with pytest.raises(CommandError, match='"degrees"'):
        engaged.daemon.command({"command": "adjust", "degrees": degrees})
    engaged.step()
    assert engaged.set_heading_deg() == pytest.approx(before)  # nothing half-applied


@pytest.mark.parametrize("degrees", [180.0, -180.0])
def test_adjust_of_exactly_half_a_turn_is_taken(engaged: Rig, degrees: float) -> None:
    before = engaged.set_heading_deg()
    reply = engaged.daemon.command({"command": "adjust", "degrees": degrees})
    assert abs(_angle_deg(reply["set_heading_deg"], before)) == pytest.approx(180.0)


@pytest.mark.parametrize("request_", [
    {"command": "heading", "degrees": 10**400},
    {"command": "follow_up", "rudder_degrees": -(10**400)},
    {"command": "gains", "m": 10**400},
    {"command": "track", "bearing_degrees": 10**400},
], ids=["heading", "follow_up", "gains", "track"])
def test_an_integer_beyond_a_float_is_refused_naming_its_field(engaged: Rig, request_: dict[str, Any]) -> None:
    field = next(key for key in request_ if key != "command")
    with pytest.raises(CommandError, match=f'"{field}" must be a finite number'):
        engaged.daemon.command(request_)


def test_a_huge_integer_through_the_queue_gets_a_reply_naming_the_field(engaged: Rig) -> None:
    pending = engaged.queue(command="heading", degrees=10**400)
    engaged.step()
    assert pending.reply["ok"] is False
    assert pending.reply["error"].startswith('"degrees" must be a finite number')
