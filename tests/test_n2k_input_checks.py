"""What the N2K drivers refuse: non-finite gear orders, out-of-range headings, truncated fast packets."""

from __future__ import annotations

import logging
import math
import struct
import threading
import time
from typing import Any

import can
import pytest

from minorsky.drivers.base import RawReading
from minorsky.drivers.n2k import codec
from minorsky.drivers.n2k.frames import CanId, FastPacketAssembler, can_id, fast_packet_frames
from minorsky.drivers.n2k.gear import DIRECTION_NO_ORDER, CanSteeringGear, GearSettings
from minorsky.drivers.n2k.node import Node, NodeIdentity
from minorsky.drivers.n2k.sources import N2kSources, SourceMapping

from conftest import wait_for


class StubNode:
    """Stands in for the node: records what is sent (as test_n2k_sources_gear's, without the daemon)."""

    def __init__(self) -> None:
        self.sent: list[tuple[int, bytes]] = []
        self.lock = threading.Lock()
        self.address = 40

    def subscribe(self, pgn: int, subscriber: Any) -> None:
        pass

    def send(self, pgn: int, payload: bytes, priority: int | None = None, destination: int = 255) -> bool:
        with self.lock:
            self.sent.append((pgn, payload))
        return True

    def decoded(self, pgn: int) -> list[dict[str, Any]]:
        with self.lock:
            return [codec.decode(p, d) for p, d in self.sent if p == pgn]  # type: ignore[misc]


class ListSink:
    def __init__(self) -> None:
        self.readings: list[RawReading] = []

    def put(self, reading: RawReading) -> None:
        self.readings.append(reading)


def orders_in(node: StubNode, kind: str) -> list[dict]:
    """The decoded frames that order the rudder to move (angle, direction or rate)."""
    pgn = codec.RATE_ORDER_PGN if kind == "rate-pgn" else 127245
    return [d for d in node.decoded(pgn) if d.get("angleOrder") is not None
            or d.get("directionOrder") not in (None, DIRECTION_NO_ORDER) or d.get("rudderRateOrder") is not None]


@pytest.mark.parametrize("kind", ["angle", "rate-pulses", "rate-pgn"])
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_a_non_finite_order_is_refused_and_held(kind: str, bad: float, caplog: pytest.LogCaptureFixture) -> None:
    node = StubNode()
    gear = CanSteeringGear(node, GearSettings(kind=kind, order_rate_hz=20.0), epoch=time.monotonic())  # type: ignore[arg-type]
    gear.start(ListSink())
    try:
        for _ in range(5):
            gear.order(bad)
        wait_for(lambda: len(node.sent) >= 2)   # the sender has run: "no order" frames
        time.sleep(0.1)
        assert orders_in(node, kind) == []
        assert gear.counts["non_finite_orders"] == 5
        refusals = [r for r in caplog.records if "non-finite" in r.getMessage()]
        assert len(refusals) == 1 and refusals[0].levelname == "ERROR"   # rate-limited
    finally:
        gear.stop()


def test_a_non_finite_order_after_a_good_one_stops_the_rudder() -> None:
    node = StubNode()
    gear = CanSteeringGear(node, GearSettings(kind="rate-pulses", order_rate_hz=20.0), epoch=time.monotonic())  # type: ignore[arg-type]
    gear.start(ListSink())
    try:
        gear.order(gear.settings.max_rate)   # full starboard: the pulse stays on
        wait_for(lambda: len(orders_in(node, "rate-pulses")) >= 1)
        with node.lock:
            before = len(node.sent)
        gear.order(math.nan)
        time.sleep(1.3)   # "no order" repeats at 2 Hz; a NaN pulse would be full on, to port, at 20 Hz
        with node.lock:   # (the first may have been on its way as NaN was ordered)
            after = [codec.decode(pgn, payload) for pgn, payload in node.sent[before + 1:]]
        assert len(after) >= 2
        assert all(d is not None and d["directionOrder"] == DIRECTION_NO_ORDER for d in after)
    finally:
        gear.stop()


def test_angle_orders_are_clamped_to_the_field_range() -> None:
    node = StubNode()
    gear = CanSteeringGear(node, GearSettings(kind="angle"), epoch=time.monotonic())  # type: ignore[arg-type]
    gear.start(ListSink())
    try:
        gear.order(4.0)
        wait_for(lambda: len(orders_in(node, "angle")) >= 1)
        assert orders_in(node, "angle")[0]["angleOrder"] == pytest.approx(math.pi, abs=1e-4)
        assert gear.counts["encode_errors"] == 0
    finally:
        gear.stop()


# --- headings beyond the field's range ---------------------------------------------------------
class SubscribingNode:
    def subscribe(self, pgn: int, subscriber: Any) -> None:
        pass


def heading_payload(raw: int, reference: int = 0) -> bytes:
    # 127250: SID, heading (1e-4 rad, unsigned), deviation, variation (n/a), reference (2 bits) + reserved
    return struct.pack("<BHhhB", 0, raw, 0x7FFF, 0x7FFF, 0xFC | reference)


@pytest.mark.parametrize("raw", [63500, 65000, 65532])
@pytest.mark.parametrize("key, reference, corrections", [("gyrocompass", "true", "daemon"),
                                                         ("magnetic", "magnetic", "daemon"),
                                                         ("magnetic", "magnetic", "frame")])
def test_a_heading_beyond_two_pi_gives_no_reading(raw: int, key: str, reference: str, corrections: str) -> None:
    mapping = SourceMapping(127250, key, reference, corrections=corrections)
    sources = N2kSources(SubscribingNode(), [mapping], epoch=0.0)  # type: ignore[arg-type]
    payload = heading_payload(raw, 0 if reference == "true" else 1)
    assert sources.readings_from(CanId(2, 127250, 7, 255), payload, 1.0) == []
    assert sources.counts["out_of_range"] == 1


def test_headings_up_to_two_pi_are_kept_and_two_pi_is_north() -> None:
    sources = N2kSources(SubscribingNode(), [SourceMapping(127250, "gyrocompass", "true")], epoch=0.0)  # type: ignore[arg-type]
    north = sources.readings_from(CanId(2, 127250, 7, 255), heading_payload(62832), 1.0)   # 2π, rounded
    assert [(r.source, r.valid) for r in north] == [("gyrocompass", True)]
    assert north[0].value == pytest.approx(0.0, abs=1e-4)
    east = sources.readings_from(CanId(2, 127250, 7, 255), heading_payload(15708), 1.0)
    assert east[0].value == pytest.approx(math.pi / 2, abs=1e-4)
    assert sources.counts["out_of_range"] == 0


def test_a_bearing_beyond_two_pi_gives_no_reading() -> None:
    mapping = SourceMapping(129284, "bearing_to_waypoint", "true")
    sources = N2kSources(SubscribingNode(), [mapping], epoch=0.0)  # type: ignore[arg-type]
    good = codec.encode(129284, {"courseBearingReference": 0, "bearingPositionToDestinationWaypoint": 0.7})
    assert len(sources.readings_from(CanId(2, 129284, 7, 255), good, 1.0)) == 1
    # Patch the bearing's raw bits (the encoder refuses the value): 6.5 rad.
    offset = good.index(struct.pack("<H", 7000))
    bad = good[:offset] + struct.pack("<H", 65000) + good[offset + 2:]
    assert sources.readings_from(CanId(2, 129284, 7, 255), bad, 1.0) == []
    assert sources.counts["out_of_range"] == 1


# --- fast packets with a truncated frame -----------------------------------------------------------
@pytest.mark.parametrize("cut", [0, 1])
def test_a_fast_packet_with_a_short_frame_before_the_last_is_dropped(cut: int) -> None:
    payload = bytes(range(1, 17))           # 6 + 7 + 3: the last frame has 4 pad bytes
    frames = fast_packet_frames(payload, 0)
    frames[cut] = frames[cut][:5]           # truncated: the pad could make up the length
    assembler = FastPacketAssembler()
    assert [assembler.push(1, 130000, f) for f in frames] == [None, None, None]
    assert assembler.counts["short_frame"] == 1 and assembler.counts["completed"] == 0
    # The next message from the same sender is whole again.
    assert [assembler.push(1, 130000, f) for f in fast_packet_frames(payload, 1)][-1] == payload


def test_a_short_last_frame_completes_a_fast_packet() -> None:
    payload = bytes(range(1, 17))
    frames = fast_packet_frames(payload, 0)
    frames[-1] = frames[-1][:4]             # 3 data bytes, no padding: still the whole message
    assembler = FastPacketAssembler()
    assert [assembler.push(1, 130000, f) for f in frames][-1] == payload
    assert assembler.counts["short_frame"] == 0


# --- corrupt frames are logged, rate-limited -----------------------------------------------------
def test_short_payloads_and_broken_fast_packets_are_warned_about(caplog: pytest.LogCaptureFixture) -> None:
    class QuietBus:
        connected = False

        def add_listener(self, listener: Any) -> None:
            pass

        def on_connect(self, callback: Any) -> None:
            pass

    node = Node(QuietBus(), NodeIdentity(unique_number=1), 40, receive_pgns=[127250, 129284])  # type: ignore[arg-type]
    sources = N2kSources(node, [SourceMapping(127250, "gyrocompass", "true"),
                                SourceMapping(129284, "bearing_to_waypoint", "true")], epoch=0.0)
    sources.start(ListSink())
    with caplog.at_level(logging.WARNING):
        for _ in range(20):
            node._on_frame(can.Message(arbitration_id=can_id(2, 127250, 7), data=b"\x00\xe8\x03",
                                       is_extended_id=True), 1.0)                      # short
            node._on_frame(can.Message(arbitration_id=can_id(3, 129284, 7), data=bytes([0x21]) + b"\xff" * 7,
                                       is_extended_id=True), 1.0)                      # orphan
    messages = [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING]
    assert len(messages) == 2
    assert any("(short)" in m and "PGN 127250 from 7: 00e803" in m for m in messages)
    assert any("(orphan)" in m and "PGN 129284" in m for m in messages)
    assert sources.counts["short"] == 20 and node.counts["orphan"] == 20
