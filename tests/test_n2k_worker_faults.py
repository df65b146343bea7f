"""Review finding 5 (NMEA 2000): a failing iteration does not end the gear's or the output's thread,
and a thread that did end is reported (gear_link for the gear, RuntimeError → OUTPUT alarm for the output)."""

from __future__ import annotations

import types

import pytest

from minorsky.drivers.n2k.gear import DIRECTION_NO_ORDER, CanSteeringGear, GearSettings
from minorsky.drivers.n2k.output import PGN_HEADING, N2kOutput

from test_n2k_node import wait_for
from test_n2k_sources_gear import ListSink, StubNode
from test_zenoh_unit import _snapshot


class FlakyNode(StubNode):
    """A node whose send raises (a bug, a driver error) while `failing` is set."""

    def __init__(self) -> None:
        super().__init__()
        self.failing = True
        self.attempts = 0

    def send(self, pgn: int, payload: bytes, priority: int | None = None, destination: int = 255) -> bool:
        self.attempts += 1
        if self.failing:
            raise OSError("transmit buffer full")
        return super().send(pgn, payload, priority, destination)


def test_a_failing_gear_sender_raises_gear_link_survives_and_recovers() -> None:
    node = FlakyNode()
    alarms: list[tuple[bool, str]] = []
    gear = CanSteeringGear(node, GearSettings(kind="angle", gear_timeout=30.0),  # type: ignore[arg-type]
                           report_alarm=lambda bad, reason: alarms.append((bad, reason)))
    gear.start(ListSink())
    try:
        wait_for(lambda: node.attempts >= 3)          # it kept trying: the thread did not die
        assert gear._worker.alive
        assert alarms and alarms[0][0] is True and "sender failing" in alarms[0][1]
        assert len([a for a in alarms if a[0]]) == 1  # raised once, not once per failure
        node.failing = False
        wait_for(lambda: node.decoded(127245))
        assert node.decoded(127245)[-1]["directionOrder"] == DIRECTION_NO_ORDER
        wait_for(lambda: alarms[-1][0] is False)       # sending again (the gear is not silent): cleared
    finally:
        gear.stop()


def test_a_gear_sender_thread_that_ended_raises_gear_link_on_the_next_order() -> None:
    alarms: list[tuple[bool, str]] = []
    gear = CanSteeringGear(StubNode(), GearSettings(kind="angle"),  # type: ignore[arg-type]
                           report_alarm=lambda bad, reason: alarms.append((bad, reason)))
    gear._worker.target = lambda: None  # the thread ends at once
    gear.start(ListSink())
    try:
        wait_for(lambda: gear._worker.died)
        assert alarms == []
        gear.order(0.1)
        gear.order(0.1)
        assert [bad for bad, _ in alarms] == [True] and "ended" in alarms[0][1]
    finally:
        gear.stop()


def test_a_bad_snapshot_does_not_end_the_output_thread() -> None:
    node = StubNode()
    output = N2kOutput(node, publish_rate=50.0, control_rate=10.0)  # type: ignore[arg-type]
    output.start()
    try:
        output.publish(types.SimpleNamespace(result=None))  # type: ignore[arg-type]  # fields raise AttributeError
        wait_for(lambda: output.counts["errors"] > 0)
        output.publish(_snapshot(1.0))
        wait_for(lambda: node.decoded(PGN_HEADING))
        assert node.decoded(PGN_HEADING)[-1]["heading"] == pytest.approx(1.0, abs=1e-4)
        assert output._worker.alive
    finally:
        output.close()


def test_publish_raises_once_the_output_thread_has_ended() -> None:
    output = N2kOutput(StubNode())  # type: ignore[arg-type]
    output.publish(_snapshot(0.0))   # not started yet: fine
    output._worker.target = lambda: None  # the thread ends at once
    output.start()
    try:
        wait_for(lambda: output._worker.died)
        with pytest.raises(RuntimeError, match="ended"):
            output.publish(_snapshot(0.1))
    finally:
        output.close()
