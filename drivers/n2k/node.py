"""An NMEA 2000 node: its NAME, ISO address claim, ISO requests, heartbeat, and the PGN hub.

Address claim (ISO 11783-5): the node claims its preferred address (PGN 60928, its 64-bit NAME
as the payload) and owns it once 250 ms pass with no contending claim. When another node claims
the same address, the numerically lower NAME wins: the winner repeats its claim, the loser (being
arbitrary-address capable) claims the next address no one has claimed, or — with none left, or
not capable — sends "cannot claim" (a claim from the null address 254) and stays silent. Until
the node has an address, `send` refuses (counted), so nothing goes out from a contested address.

ISO Requests (59904) are answered by drivers/n2k/requests.py (rate-limited per requester and
PGN). Heartbeat (126993) goes out every `heartbeat_interval` s.

Every other frame for us (global or our address) is reassembled (fast packet where canboat says
so) and handed to the subscribers of its PGN as (header, payload, receive time).
"""

from __future__ import annotations

import logging
import threading
import time
from collections import Counter, defaultdict
from collections.abc import Callable, Iterable
from dataclasses import dataclass

import can

from minorsky.drivers.loop_guard import RejectLog
from minorsky.drivers.n2k import codec
from minorsky.drivers.n2k.bus import CanBus
from minorsky.drivers.n2k.frames import (GLOBAL_ADDRESS, NULL_ADDRESS, CanId, FastPacketAssembler, can_id,
                                         fast_packet_frames, parse_can_id)
from minorsky.drivers.n2k.requests import (PGN_ADDRESS_CLAIM, PGN_HEARTBEAT, PGN_ISO_ACK, PGN_ISO_REQUEST,
                                           PGN_PGN_LIST, PGN_PRODUCT_INFO, RequestResponder)
from minorsky.drivers.worker import WorkerThread

log = logging.getLogger(__name__)

__all__ = ["NULL_ADDRESS", "PGN_ADDRESS_CLAIM", "PGN_HEARTBEAT", "PGN_ISO_ACK", "PGN_ISO_REQUEST",
           "PGN_PGN_LIST", "PGN_PRODUCT_INFO", "Node", "NodeIdentity"]
CLAIM_WAIT_S = 0.25           # ISO 11783-5: a claim stands after 250 ms without contention
TIMER_PERIOD_S = 0.05
MAX_ADDRESS = 253             # 254 is the null address, 255 global
DEFAULT_PRIORITY = {PGN_ADDRESS_CLAIM: 6, PGN_ISO_REQUEST: 6, PGN_ISO_ACK: 6, PGN_HEARTBEAT: 7,
                    PGN_PRODUCT_INFO: 6, PGN_PGN_LIST: 6}

# Device class 40 "Steering and Control surfaces" (canboat DEVICE_CLASS); functions in that class
# (canboat DEVICE_FUNCTION, indirect on class 40): 150 Autopilot, 155 Rudder.
DEVICE_CLASS_STEERING = 40
FUNCTION_AUTOPILOT = 150
FUNCTION_RUDDER = 155

Subscriber = Callable[[CanId, bytes, float], None]


@dataclass(frozen=True, slots=True)
class NodeIdentity:
    """What goes into the NAME and Product Information."""

    unique_number: int                        # 21 bits, unique per device of a manufacturer
    manufacturer_code: int = codec.MANUFACTURER_CODE
    device_function: int = FUNCTION_AUTOPILOT
    device_class: int = DEVICE_CLASS_STEERING
    device_instance: int = 0
    system_instance: int = 0
    industry_group: int = codec.MARINE_INDUSTRY
    arbitrary_address_capable: bool = True
    product_code: int = 1
    model_id: str = "Minorsky autopilot"
    software_version: str = "0.1"
    model_version: str = "1"
    model_serial: str = "0"

    def claim_payload(self) -> bytes:
        """The 8-byte NAME as PGN 60928 carries it (canboat isoAddressClaim)."""
        return codec.encode(PGN_ADDRESS_CLAIM, {
            "uniqueNumber": self.unique_number & 0x1FFFFF, "manufacturerCode": self.manufacturer_code,
            "deviceInstanceLower": self.device_instance & 0x7, "deviceInstanceUpper": self.device_instance >> 3,
            "deviceFunction": self.device_function, "deviceClass": self.device_class,
            "systemInstance": self.system_instance, "industryGroup": self.industry_group,
            "arbitraryAddressCapable": int(self.arbitrary_address_capable),
        })

    def name(self) -> int:
        return int.from_bytes(self.claim_payload(), "little")


class Node:
    """One address on the bus; sources, gear and outputs send and subscribe through it."""

    def __init__(self, bus: CanBus, identity: NodeIdentity, preferred_address: int, *,
                 heartbeat_interval: float = 60.0, transmit_pgns: Iterable[int] = (),
                 receive_pgns: Iterable[int] = (), clock: Callable[[], float] = time.monotonic,
                 report_alarm: Callable[[bool, str], None] | None = None) -> None:
        if not 0 <= preferred_address <= MAX_ADDRESS:
            raise ValueError(f"preferred address {preferred_address}: 0..{MAX_ADDRESS}")
        self.bus = bus
        self.identity = identity
        self.name = identity.name()
        self._claim_payload = identity.claim_payload()
        self.preferred_address = preferred_address
        self.heartbeat_interval = heartbeat_interval
        self.transmit_pgns = sorted(set(transmit_pgns) | {PGN_ADDRESS_CLAIM, PGN_HEARTBEAT, PGN_PRODUCT_INFO,
                                                          PGN_PGN_LIST, PGN_ISO_ACK})
        self.receive_pgns = sorted(set(receive_pgns) | {PGN_ISO_REQUEST, PGN_ADDRESS_CLAIM})
        self.clock = clock
        self.report_alarm = report_alarm or (lambda bad, reason: None)
        self.counts: Counter[str] = Counter()
        self.peers: dict[int, int] = {}           # address → NAME, from the claims heard
        self.state = "idle"                       # idle, claiming, claimed, cannot_claim
        self._candidate = preferred_address
        self._claim_time = 0.0
        self._lock = threading.RLock()
        self._subscribers: dict[int, list[Subscriber]] = defaultdict(list)
        self.rejects = RejectLog("N2K fast packets", log)
        self._assembler = FastPacketAssembler(
            self.counts, lambda reason, source, pgn, frame: self.rejects.rejected(
                reason, f"PGN {pgn} from {source}: {frame.hex()}"))
        self._sequences: Counter[int] = Counter()
        self._heartbeats = 0
        self._next_heartbeat = 0.0
        self._worker = WorkerThread(self._run, "n2k-node")
        self._requests = RequestResponder(self)
        bus.add_listener(self._on_frame)
        bus.on_connect(self.reclaim)

    # --- public ------------------------------------------------------------------------------
    @property
    def address(self) -> int | None:
        """Our source address once the claim stands; None while claiming or without one."""
        with self._lock:
            return self._candidate if self.state == "claimed" else None

    def subscribe(self, pgn: int, subscriber: Subscriber) -> None:
        self._subscribers[pgn].append(subscriber)

    def send(self, pgn: int, payload: bytes, priority: int | None = None,
             destination: int = GLOBAL_ADDRESS) -> bool:
        """Send a complete payload from our address (fast packet where canboat says so)."""
        source = self.address
        if source is None:
            self.counts["no_address"] += 1
            return False
        return self.send_from(source, pgn, payload, priority, destination)

    def start(self) -> None:
        self._worker.start()
        if self.bus.connected:
            self.reclaim()

    def stop(self) -> None:
        self._worker.stop()

    # --- sending -----------------------------------------------------------------------------
    def send_from(self, source: int, pgn: int, payload: bytes, priority: int | None,
                  destination: int) -> bool:
        """Send from a given source address (claims and request replies; others use `send`)."""
        prio = DEFAULT_PRIORITY.get(pgn, 2) if priority is None else priority
        identifier = can_id(prio, pgn, source, destination)
        if len(payload) <= 8 and not codec.is_fast_packet(pgn):
            return self.bus.send(identifier, payload)
        with self._lock:
            sequence = self._sequences[pgn]
            self._sequences[pgn] = (sequence + 1) & 0x7
        sent = True
        for frame in fast_packet_frames(payload, sequence):
            sent = self.bus.send(identifier, frame) and sent
        return sent

    def send_claim(self, source: int) -> None:
        self.send_from(source, PGN_ADDRESS_CLAIM, self._claim_payload, None, GLOBAL_ADDRESS)

    def _begin_claim(self, address: int) -> None:
        with self._lock:
            self.state, self._candidate, self._claim_time = "claiming", address, self.clock()
        self.counts["claims_sent"] += 1
        self.send_claim(address)

    def reclaim(self) -> None:
        """Claim again (the bus came back, or we recovered from bus-off), keeping our address if we can."""
        if not self._worker.started:
            return  # not started: start() claims
        with self._lock:
            address = self._candidate if self.state in ("claimed", "claiming") else self.preferred_address
        self._begin_claim(address)

    def _cannot_claim(self) -> None:
        with self._lock:
            self.state = "cannot_claim"
        self.counts["cannot_claim"] += 1
        log.error("NMEA 2000: no address free for NAME %016X: sent 'cannot claim'", self.name)
        self.report_alarm(True, "NMEA 2000: could not claim an address")
        self.send_claim(NULL_ADDRESS)

    def _next_free_address(self, after: int) -> int | None:
        for step in range(1, MAX_ADDRESS + 2):
            address = (after + step) % (MAX_ADDRESS + 1)
            if address not in self.peers:
                return address
        return None

    # --- receiving ---------------------------------------------------------------------------
    def _on_frame(self, message: can.Message, stamp: float) -> None:
        header = parse_can_id(message.arbitration_id)
        data = bytes(message.data)
        if header.pgn == PGN_ADDRESS_CLAIM:
            self._on_claim(header, data)
            return
        with self._lock:
            mine = self._candidate if self.state in ("claimed", "claiming") else None
        if header.destination not in (GLOBAL_ADDRESS, mine):
            return
        if header.pgn == PGN_ISO_REQUEST:
            self._requests.on_request(header, data)
            return
        subscribers = self._subscribers.get(header.pgn)
        if not subscribers:
            return
        if codec.is_fast_packet(header.pgn):
            payload = self._assembler.push(header.source, header.pgn, data)
            if payload is None:
                return
        else:
            payload = data
        for subscriber in subscribers:
            subscriber(header, payload, stamp)

    def _on_claim(self, header: CanId, data: bytes) -> None:
        if len(data) < 8:
            self.counts["bad_claim"] += 1
            return
        their_name = int.from_bytes(data[:8], "little")
        if header.source == NULL_ADDRESS:
            return  # someone else's "cannot claim"
        with self._lock:
            for address, name in list(self.peers.items()):
                if name == their_name and address != header.source:
                    del self.peers[address]  # that node moved
            self.peers[header.source] = their_name
            contested = self.state in ("claimed", "claiming") and header.source == self._candidate
            if not contested or their_name == self.name:
                return
            self.counts["conflicts"] += 1
            if self.name < their_name:
                log.info("NMEA 2000: address %d contested by NAME %016X; ours wins", header.source, their_name)
                we_win = True
            else:
                we_win = False
                new_address = (self._next_free_address(self._candidate)
                               if self.identity.arbitrary_address_capable else None)
        if we_win:
            self.send_claim(header.source)
            return
        if new_address is None:
            self._cannot_claim()
            return
        log.warning("NMEA 2000: lost address %d to NAME %016X; claiming %d", header.source, their_name, new_address)
        self._begin_claim(new_address)

    def claim_source(self) -> int | None:
        """Where an address claim (the answer to a request for it) goes out from: the address we
        hold or are claiming, the null address after "cannot claim", None while idle."""
        with self._lock:
            if self.state == "cannot_claim":
                return NULL_ADDRESS
            return self._candidate if self.state in ("claimed", "claiming") else None

    def heartbeat_payload(self) -> bytes:
        # canboat's heartbeat: "dataTransmitOffset" carries the interval (s, 1 ms resolution).
        return codec.encode(PGN_HEARTBEAT, {
            "dataTransmitOffset": min(self.heartbeat_interval, 65.532), "sequenceCounter": self._heartbeats % 253,
            "controller1State": 0, "controller2State": 0, "equipmentStatus": 0})

    # --- the timer thread --------------------------------------------------------------------
    def _run(self) -> None:
        while not self._worker.wait(TIMER_PERIOD_S):
            now = self.clock()
            with self._lock:
                settled = self.state == "claiming" and now - self._claim_time >= CLAIM_WAIT_S
                if settled:
                    self.state = "claimed"
                    address = self._candidate
            if settled:
                log.info("NMEA 2000: address %d claimed (NAME %016X)", address, self.name)
                self.report_alarm(False, f"NMEA 2000: address {address} claimed")
                self._next_heartbeat = now
            if self.state == "claimed" and now >= self._next_heartbeat:
                self._next_heartbeat = now + self.heartbeat_interval
                if self.send(PGN_HEARTBEAT, self.heartbeat_payload()):
                    self._heartbeats += 1
