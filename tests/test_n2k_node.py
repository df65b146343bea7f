"""The NMEA 2000 node on a python-can virtual bus: address claim, conflicts, ISO requests, heartbeat."""

from __future__ import annotations

import threading
import time
import uuid
from collections.abc import Iterator

import can
import pytest

from minorsky.drivers.n2k import codec
from minorsky.drivers.n2k.bus import CanBus
from minorsky.drivers.n2k.frames import FastPacketAssembler, can_id, parse_can_id
from minorsky.drivers.n2k.node import (NULL_ADDRESS, PGN_ADDRESS_CLAIM, PGN_HEARTBEAT, PGN_ISO_ACK,
                                       PGN_ISO_REQUEST, PGN_PGN_LIST, PGN_PRODUCT_INFO, Node, NodeIdentity)
from test_n2k_bus import wait_for


class Tap:
    """A raw python-can bus on the same virtual channel: sees every frame, sends raw frames."""

    def __init__(self, channel: str) -> None:
        self.bus = can.Bus(interface="virtual", channel=channel)
        self.frames: list[can.Message] = []
        self._lock = threading.Lock()
        self._notifier = can.Notifier(self.bus, [self._got])

    def _got(self, message: can.Message) -> None:
        with self._lock:
            self.frames.append(message)

    def of(self, pgn: int, source: int | None = None) -> list[can.Message]:
        with self._lock:
            return [m for m in self.frames if parse_can_id(m.arbitration_id).pgn == pgn
                    and (source is None or parse_can_id(m.arbitration_id).source == source)]

    def send(self, pgn: int, data: bytes, source: int, destination: int = 255) -> None:
        self.bus.send(can.Message(arbitration_id=can_id(6, pgn, source, destination), data=data,
                                  is_extended_id=True))

    def close(self) -> None:
        self._notifier.stop()
        self.bus.shutdown()


@pytest.fixture
def channel() -> str:
    return f"n2k-node-{uuid.uuid4().hex[:8]}"


@pytest.fixture
def started() -> Iterator[list]:
    things: list = []
    yield things
    for thing in reversed(things):
        thing.stop() if hasattr(thing, "stop") else thing.close()


def make_node(channel: str, unique: int, address: int, started: list, **kwargs: object) -> Node:
    bus = CanBus.from_settings("virtual", channel, 250_000)
    node = Node(bus, NodeIdentity(unique_number=unique), address, **kwargs)  # type: ignore[arg-type]
    bus.start()
    wait_for(lambda: bus.connected)
    node.start()
    started.extend([bus, node])
    return node


def test_address_conflict_lower_name_keeps_the_address(channel: str, started: list) -> None:
    tap = Tap(channel)
    started.append(tap)
    high = make_node(channel, unique=900, address=100, started=started)   # higher NAME: loses
    wait_for(lambda: high.address == 100)
    low = make_node(channel, unique=3, address=100, started=started)
    wait_for(lambda: low.address == 100 and high.address is not None and high.address != 100)
    assert high.address == 101 and high.counts["conflicts"] == 1
    assert low.peers.get(101) == high.name and high.peers.get(100) == low.name
    # Both claims for 100 went out, then the loser's for 101.
    claims = [(parse_can_id(m.arbitration_id).source, int.from_bytes(m.data, "little")) for m in tap.of(PGN_ADDRESS_CLAIM)]
    assert (100, low.name) in claims and (101, high.name) in claims


def test_a_lower_name_arriving_later_takes_the_address_from_a_claimed_node(channel: str, started: list) -> None:
    tap = Tap(channel)
    started.append(tap)
    node = make_node(channel, unique=500, address=40, started=started)
    wait_for(lambda: node.address == 40)
    rival = NodeIdentity(unique_number=1).claim_payload()   # a lower NAME claims 40
    tap.send(PGN_ADDRESS_CLAIM, rival, source=40)
    wait_for(lambda: node.address == 41)
    # A higher NAME contesting 41 is answered by our claim, and we keep 41.
    before = len(tap.of(PGN_ADDRESS_CLAIM, source=41))
    tap.send(PGN_ADDRESS_CLAIM, NodeIdentity(unique_number=2000).claim_payload(), source=41)
    wait_for(lambda: len(tap.of(PGN_ADDRESS_CLAIM, source=41)) > before)
    assert node.address == 41


def test_not_arbitrary_capable_loser_sends_cannot_claim(channel: str, started: list) -> None:
    tap = Tap(channel)
    started.append(tap)
    bus = CanBus.from_settings("virtual", channel, 250_000)
    alarms: list[tuple[bool, str]] = []
    node = Node(bus, NodeIdentity(unique_number=700, arbitrary_address_capable=False), 60,
                report_alarm=lambda bad, reason: alarms.append((bad, reason)))
    bus.start()
    wait_for(lambda: bus.connected)
    node.start()
    started.extend([bus, node])
    wait_for(lambda: node.address == 60)
    # (the arbitrary-capable bit is the NAME's top bit: the rival must lack it to be lower)
    tap.send(PGN_ADDRESS_CLAIM, NodeIdentity(unique_number=1, arbitrary_address_capable=False).claim_payload(),
             source=60)
    wait_for(lambda: node.state == "cannot_claim")
    assert node.address is None and (True, "NMEA 2000: could not claim an address") in alarms
    wait_for(lambda: tap.of(PGN_ADDRESS_CLAIM, source=NULL_ADDRESS))
    assert not node.send(127250, bytes(8))   # silent without an address
    # A request for address claim is answered from the null address.
    before = len(tap.of(PGN_ADDRESS_CLAIM, source=NULL_ADDRESS))
    tap.send(PGN_ISO_REQUEST, PGN_ADDRESS_CLAIM.to_bytes(3, "little"), source=9)
    wait_for(lambda: len(tap.of(PGN_ADDRESS_CLAIM, source=NULL_ADDRESS)) > before)


def test_iso_requests_answered(channel: str, started: list) -> None:
    tap = Tap(channel)
    started.append(tap)
    node = make_node(channel, unique=77, address=50, started=started, transmit_pgns=[127250])
    wait_for(lambda: node.address == 50)
    tap.send(PGN_ISO_REQUEST, PGN_ADDRESS_CLAIM.to_bytes(3, "little"), source=9, destination=255)
    wait_for(lambda: len(tap.of(PGN_ADDRESS_CLAIM, source=50)) >= 2)
    tap.send(PGN_ISO_REQUEST, PGN_PRODUCT_INFO.to_bytes(3, "little"), source=9, destination=50)
    wait_for(lambda: len(tap.of(PGN_PRODUCT_INFO, source=50)) >= 20)   # 134 bytes: 20 frames
    assembled = None
    assembler = FastPacketAssembler()
    for frame in tap.of(PGN_PRODUCT_INFO, source=50):
        assembled = assembler.push(50, PGN_PRODUCT_INFO, bytes(frame.data)) or assembled
    assert assembled is not None
    info = codec.decode(PGN_PRODUCT_INFO, assembled)
    assert info is not None and info["modelId"] == "Minorsky autopilot"
    tap.send(PGN_ISO_REQUEST, PGN_PGN_LIST.to_bytes(3, "little"), source=9, destination=50)
    wait_for(lambda: tap.of(PGN_PGN_LIST, source=50))
    # An unknown PGN asked of us directly is NAKed to the requester.
    tap.send(PGN_ISO_REQUEST, (130000).to_bytes(3, "little"), source=9, destination=50)
    wait_for(lambda: tap.of(PGN_ISO_ACK, source=50))
    nak = tap.of(PGN_ISO_ACK, source=50)[0]
    assert parse_can_id(nak.arbitration_id).destination == 9 and nak.data[0] == 1
    assert int.from_bytes(nak.data[5:8], "little") == 130000


def test_heartbeat_sent_at_its_interval(channel: str, started: list) -> None:
    tap = Tap(channel)
    started.append(tap)
    node = make_node(channel, unique=78, address=51, started=started, heartbeat_interval=0.2)
    wait_for(lambda: len(tap.of(PGN_HEARTBEAT, source=51)) >= 3)
    beats = [codec.decode(PGN_HEARTBEAT, bytes(m.data)) for m in tap.of(PGN_HEARTBEAT, source=51)]
    assert [b["sequenceCounter"] for b in beats[:3]] == [0, 1, 2]
    assert beats[0]["dataTransmitOffset"] == pytest.approx(0.2)
    assert node.counts["no_address"] == 0


def test_a_request_flood_gets_rate_limited_replies(channel: str, started: list) -> None:
    tap = Tap(channel)
    started.append(tap)
    clock = [100.0]
    node = make_node(channel, unique=79, address=52, started=started, clock=lambda: clock[0])
    clock[0] += 1.0   # the claim stands (the timer thread reads this clock)
    wait_for(lambda: node.address == 52)
    request = PGN_PRODUCT_INFO.to_bytes(3, "little")
    for _ in range(50):   # a flooding node: 50 requests for 20-frame replies, no time passing
        tap.send(PGN_ISO_REQUEST, request, source=9, destination=52)
    tap.send(PGN_ISO_REQUEST, request, source=11, destination=52)   # another requester is not held up
    wait_for(lambda: node.counts["requests"] == 51)
    wait_for(lambda: len(tap.of(PGN_PRODUCT_INFO, source=52)) >= 40)
    time.sleep(0.2)
    assert len(tap.of(PGN_PRODUCT_INFO, source=52)) == 40     # two replies of 20 frames, not 51
    assert node.counts["requests_limited"] == 49
    clock[0] += 0.5   # the interval has passed: answered again
    tap.send(PGN_ISO_REQUEST, request, source=9, destination=52)
    wait_for(lambda: len(tap.of(PGN_PRODUCT_INFO, source=52)) >= 60)
