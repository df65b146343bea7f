"""The emulated slcan adapter: python-can's own `slcan` interface on the pty, a `virtual` bus behind.

The protocol half (`handle`) is tested line by line; the bridge end to end through python-can, as
the daemon would use a CANable on /dev/ttyACM0; then the adapter is unplugged and plugged back.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterator

import can
import pytest

from minorsky.drivers.n2k.slcan_pty import ERROR, OK, SlcanPtyAdapter, parse_frame, render_frame

from conftest import wait_for

_channels = itertools.count()


@pytest.fixture
def rig() -> Iterator[tuple[SlcanPtyAdapter, can.BusABC]]:
    """An adapter bridged to a virtual channel, and a peer node on that channel."""
    channel = f"slcan-test-{next(_channels)}"
    side = can.Bus(interface="virtual", channel=channel)
    peer = can.Bus(interface="virtual", channel=channel)
    adapter = SlcanPtyAdapter(side)
    adapter.start()
    yield adapter, peer
    adapter.close()
    side.shutdown()
    peer.shutdown()


def open_host(adapter: SlcanPtyAdapter) -> can.BusABC:
    host = can.Bus(interface="slcan", channel=str(adapter.path), bitrate=250_000, sleep_after_open=0)
    wait_for(lambda: adapter.is_open)  # python-can does not wait for the acks
    return host


def test_frame_lines_round_trip() -> None:
    message = can.Message(arbitration_id=0x09F11223, data=bytes.fromhex("002154FF7FFF7FFC"))
    line = render_frame(message)
    assert line == b"T09F11223" + b"8002154FF7FFF7FFC\r"
    parsed = parse_frame(line[:-1])
    assert parsed is not None and parsed.equals(message, timestamp_delta=None)
    standard = parse_frame(b"t1232ABCD")
    assert standard is not None and standard.arbitration_id == 0x123 and not standard.is_extended_id
    assert standard.data == b"\xab\xcd"
    remote = parse_frame(b"R1FFFFFFF0")
    assert remote is not None and remote.is_remote_frame and remote.dlc == 0


@pytest.mark.parametrize("line", [b"T09F1122", b"T09F112239AA", b"T09F11223" + b"2AB", b"T09F11223" + b"2ABCDEF",
                                  b"TZZZZZZZZ0", b"t8001", b"TFFFFFFFF0", b"t12320G11", b"R1FFFFFFF1AA"])
def test_bad_frame_lines_are_refused(line: bytes) -> None:
    assert parse_frame(line) is None


def test_commands_follow_lawicel(rig) -> None:
    adapter, _ = rig
    frame = b"T09F11223" + b"1AA"
    assert adapter.handle(frame) == ERROR          # channel closed: refused
    assert adapter.handle(b"S5") == OK and adapter.bitrate == 250_000
    assert adapter.handle(b"S6") == OK and adapter.bitrate == 500_000
    assert adapter.handle(b"SX") == ERROR          # no such bitrate
    assert adapter.handle(b"O") == OK and adapter.is_open
    assert adapter.handle(b"O") == ERROR           # already open
    assert adapter.handle(b"S5") == ERROR          # bitrate only while closed
    assert adapter.handle(frame) == OK
    assert adapter.handle(b"V").startswith(b"V") and adapter.handle(b"V").endswith(OK)
    assert adapter.handle(b"?") == ERROR
    assert adapter.handle(b"C") == OK and not adapter.is_open
    assert adapter.handle(b"L") == OK and adapter.listen_only
    assert adapter.handle(frame) == ERROR          # listen-only never transmits
    assert adapter.counts["to_can"] == 1 and adapter.counts["refused"] == 2


def test_python_can_slcan_exchanges_frames_with_the_virtual_bus(rig) -> None:
    adapter, peer = rig
    host = open_host(adapter)
    try:
        assert adapter.bitrate == 250_000
        sent = [can.Message(arbitration_id=0x09F11200 + i, data=bytes([i] * (i % 9))) for i in range(40)]
        for message in sent:
            host.send(message)
        got = [peer.recv(1.0) for _ in sent]
        assert all(g is not None and g.arbitration_id == s.arbitration_id and g.data == s.data and g.is_extended_id
                   for g, s in zip(got, sent))
        back = [can.Message(arbitration_id=0x0DF10B00 + i, data=bytes(range(i % 9))) for i in range(40)]
        for message in back:
            peer.send(message)
        received = [host.recv(1.0) for _ in back]
        assert all(r is not None and r.arbitration_id == b.arbitration_id and r.data == b.data and r.is_extended_id
                   for r, b in zip(received, back))
    finally:
        host.shutdown()
    assert adapter.counts["to_can"] == 40 and adapter.counts["to_host"] == 40


def test_line_noise_gets_bel_and_the_next_frame_passes(rig) -> None:
    adapter, peer = rig
    host = open_host(adapter)
    try:
        host.serialPortOrig.write(b"\x00\x17garbage\rT0000000\r" + b"x" * 100 + b"\r")
        host.send(can.Message(arbitration_id=0x1234567, data=b"\x01"))
        got = peer.recv(1.0)
        assert got is not None and got.arbitration_id == 0x1234567
    finally:
        host.shutdown()
    assert adapter.counts["bad_commands"] + adapter.counts["bad_frames"] >= 2
    assert adapter.counts["overlong"] >= 1


def test_unplugged_adapter_fails_reads_and_comes_back_at_the_same_path(rig) -> None:
    adapter, peer = rig
    host = open_host(adapter)
    path = adapter.path
    adapter.vanish()
    assert not path.exists()
    with pytest.raises(can.CanOperationError):
        for _ in range(5):  # the first read may still drain what was buffered
            host.recv(0.1)
    with pytest.raises(can.CanOperationError):
        host.send(can.Message(arbitration_id=0x1, data=b"\x01"))
    with pytest.raises(can.CanOperationError):
        host.shutdown()  # it writes `C` to a dead port
    adapter.restore()
    assert path.exists() and not adapter.is_open  # a fresh adapter starts closed
    host = open_host(adapter)
    try:
        peer.send(can.Message(arbitration_id=0x0DF10B01, data=b"\x05"))
        got = host.recv(1.0)
        assert got is not None and got.data == b"\x05"
    finally:
        host.shutdown()
    assert adapter.counts["vanished"] == 1 and adapter.counts["restored"] == 1


def test_muted_adapter_passes_nothing_until_unmuted(rig) -> None:
    adapter, peer = rig
    host = open_host(adapter)
    try:
        adapter.mute()
        host.send(can.Message(arbitration_id=0x1, data=b"\x01"))
        peer.send(can.Message(arbitration_id=0x2, data=b"\x02"))
        assert peer.recv(0.3) is None and host.recv(0.3) is None
        adapter.unmute()
        host.send(can.Message(arbitration_id=0x3, data=b"\x03"))
        got = peer.recv(1.0)
        assert got is not None and got.arbitration_id == 0x3
    finally:
        host.shutdown()
    assert adapter.counts["muted"] >= 1
