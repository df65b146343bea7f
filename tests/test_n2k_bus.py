"""The CAN bus wrapper: the adapter disappears and comes back; error frames; listener bugs."""

from __future__ import annotations

import threading
import uuid

import can

from minorsky.drivers.n2k.bus import Backoff, CanBus
from minorsky.drivers.n2k.node import Node, NodeIdentity

from conftest import wait_for


class PluggableAdapter:
    """A USB adapter that can be pulled: while out, opening fails and the open bus is closed."""

    def __init__(self, channel: str) -> None:
        self.channel = channel
        self.present = True
        self.opened: list[can.BusABC] = []

    def open(self) -> can.BusABC:
        if not self.present:
            raise OSError(2, "No such file or directory: '/dev/ttyACM0'")
        bus = can.Bus(interface="virtual", channel=self.channel)
        self.opened.append(bus)
        return bus

    def pull(self) -> None:
        self.present = False
        self.opened[-1].shutdown()   # the open handle now fails like a vanished device

    def plug(self) -> None:
        self.present = True


class AlarmLog:
    def __init__(self) -> None:
        self.events: list[tuple[bool, str]] = []
        self._lock = threading.Lock()

    def __call__(self, bad: bool, reason: str) -> None:
        with self._lock:
            self.events.append((bad, reason))

    @property
    def active(self) -> bool:
        with self._lock:
            return bool(self.events) and self.events[-1][0]


def test_adapter_loss_raises_alarm_and_bus_reconnects() -> None:
    channel = f"n2k-bus-{uuid.uuid4().hex[:8]}"
    adapter = PluggableAdapter(channel)
    alarms = AlarmLog()
    bus = CanBus(adapter.open, "slcan /dev/ttyACM0", report_alarm=alarms, backoff=Backoff(0.05, 0.2))
    node = Node(bus, NodeIdentity(unique_number=5), 30)
    peer = can.Bus(interface="virtual", channel=channel)
    got: list[can.Message] = []
    bus.add_listener(lambda message, stamp: got.append(message))
    bus.start()
    node.start()
    try:
        wait_for(lambda: node.address == 30)
        assert not alarms.active
        adapter.pull()
        wait_for(lambda: alarms.active)
        assert "lost" in alarms.events[-1][1] or "unavailable" in alarms.events[-1][1]
        assert not bus.send(0x09F11223, bytes(8))   # refused while down, never raised
        wait_for(lambda: "unavailable" in alarms.events[-1][1])   # retrying with backoff
        adapter.plug()
        wait_for(lambda: bus.connected and not alarms.active)
        assert bus.counts["reconnects"] == 1
        # Back on the bus: the node claims its address again, and frames flow both ways.
        wait_for(lambda: node.address == 30 and node.counts["claims_sent"] >= 2)
        assert bus.send(0x09F11223, bytes(8))
        peer.send(can.Message(arbitration_id=0x09F11201, data=bytes(8), is_extended_id=True))
        wait_for(lambda: any(m.arbitration_id == 0x09F11201 for m in got))
    finally:
        node.stop()
        bus.stop()
        peer.shutdown()


def test_send_failure_marks_the_bus_lost_and_it_recovers() -> None:
    channel = f"n2k-bus-{uuid.uuid4().hex[:8]}"

    failures = [1]   # the first send ever fails (the adapter went away), later ones work

    class FailingSend(can.BusABC):
        def __init__(self) -> None:
            self.inner = can.Bus(interface="virtual", channel=channel)
            super().__init__(channel=channel)

        def send(self, msg: can.Message, timeout: float | None = None) -> None:
            if failures[0]:
                failures[0] -= 1
                raise can.CanOperationError("Transmit failed: device closed")
            self.inner.send(msg, timeout)

        def _recv_internal(self, timeout: float | None):  # type: ignore[no-untyped-def]
            return self.inner.recv(timeout), False

        def shutdown(self) -> None:
            self.inner.shutdown()
            super().shutdown()

    alarms = AlarmLog()
    bus = CanBus(FailingSend, "virtual failing", report_alarm=alarms, backoff=Backoff(0.05, 0.2))
    bus.start()
    try:
        wait_for(lambda: bus.connected)
        assert not bus.send(0x09F11223, bytes(8))
        assert alarms.events and alarms.events[0][0] and "send failed" in alarms.events[0][1]
        wait_for(lambda: bus.connected and not alarms.active)
        assert bus.send(0x09F11223, bytes(8))
    finally:
        bus.stop()


def test_error_frames_raise_the_alarm_and_a_bad_listener_does_not_stop_the_bus() -> None:
    channel = f"n2k-bus-{uuid.uuid4().hex[:8]}"
    alarms = AlarmLog()
    bus = CanBus.from_settings("virtual", channel, 250_000, report_alarm=alarms)
    good: list[int] = []

    def broken(message: can.Message, stamp: float) -> None:
        raise RuntimeError("a bug in a listener")

    bus.add_listener(broken)
    bus.add_listener(lambda message, stamp: good.append(message.arbitration_id))
    peer = can.Bus(interface="virtual", channel=channel)
    bus.start()
    try:
        wait_for(lambda: bus.connected)
        peer.send(can.Message(arbitration_id=0x20000080, is_error_frame=True, data=bytes(8)))
        wait_for(lambda: alarms.active)
        assert "error frames" in alarms.events[-1][1]
        peer.send(can.Message(arbitration_id=0x09F11201, data=bytes(8), is_extended_id=True))
        wait_for(lambda: good == [0x09F11201])
        assert bus.counts["listener_errors"] == 1 and bus.counts["error_frames"] == 1
    finally:
        bus.stop()
        peer.shutdown()
