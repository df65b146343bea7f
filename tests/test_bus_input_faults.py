"""Bad input on a working CAN bus: a malformed slcan line is one bad frame, not a lost adapter;
a reader that fails or dies is reported, never silent."""

from __future__ import annotations

import logging
import os
import pty
import queue
import threading
import time
import tty
from collections.abc import Iterator

import can
import pytest

from minorsky.drivers.n2k.bus import FAILED_LOST_AFTER, MALFORMED_LOST_AFTER, Backoff, CanBus
from minorsky.drivers.n2k.frames import can_id

from conftest import wait_for

HEADING_ID = can_id(2, 127250, 7)
GOOD_DATA = bytes.fromhex("00E803FF7FFF7FFC")


class ReaderKilled(BaseException):
    """Not an Exception: gets past the loop guard, as a bug in the guard itself would."""


class ScriptedBus(can.BusABC):
    """A bus whose recv() returns frames or raises what the test queues, then times out."""

    def __init__(self, script: queue.Queue[can.Message | BaseException]) -> None:
        self.script = script
        self.channel_info = "scripted"
        super().__init__(channel="scripted")

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        try:
            item = self.script.get(timeout=timeout)
        except queue.Empty:
            return None, False
        if isinstance(item, BaseException):
            raise item
        return item, False

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        pass


class Rig:
    def __init__(self) -> None:
        self.script: queue.Queue[can.Message | BaseException] = queue.Queue()
        self.opened = 0
        self.alarms: list[tuple[bool, str]] = []
        self.frames: list[can.Message] = []
        self.bus = CanBus(self._open, "slcan /dev/ttyACM0", report_alarm=self._alarm, backoff=Backoff(0.01, 0.05))
        self.bus.add_listener(lambda message, stamp: self.frames.append(message))

    def _open(self) -> can.BusABC:
        self.opened += 1
        return ScriptedBus(self.script)

    def _alarm(self, bad: bool, reason: str) -> None:
        self.alarms.append((bad, reason))

    def good(self, count: int = 1) -> None:
        for _ in range(count):
            self.script.put(can.Message(arbitration_id=HEADING_ID, data=GOOD_DATA, is_extended_id=True))

    @property
    def alarm_active(self) -> bool:
        return bool(self.alarms) and self.alarms[-1][0]


@pytest.fixture
def rig() -> Iterator[Rig]:
    rig = Rig()
    rig.bus.start()
    wait_for(lambda: rig.bus.connected)
    yield rig
    rig.bus.stop()


def test_a_short_line_is_dropped_and_the_reader_goes_on(rig: Rig, caplog: pytest.LogCaptureFixture) -> None:
    rig.good()
    rig.script.put(IndexError("string index out of range"))   # python-can's slcan parser on 'T1234'
    rig.good(10)
    wait_for(lambda: len(rig.frames) == 11)
    assert rig.bus.counts["malformed"] == 1
    assert rig.bus.counts["lost"] == 0 and rig.opened == 1
    assert rig.bus.connected and not rig.alarms
    assert any("malformed" in r.getMessage() and r.levelno == logging.WARNING for r in caplog.records)


def test_a_garbled_line_does_not_take_the_bus_down(rig: Rig) -> None:
    rig.script.put(ValueError("non-hexadecimal number found in fromhex() arg at position 4"))
    rig.good(3)
    wait_for(lambda: len(rig.frames) == 3)
    assert rig.bus.counts["malformed"] == 1 and rig.bus.counts["lost"] == 0
    assert rig.opened == 1 and not rig.alarms


def test_a_frame_shorter_than_its_dlc_is_not_passed_on(rig: Rig) -> None:
    cut = can.Message(arbitration_id=HEADING_ID, data=GOOD_DATA[:3], dlc=8, is_extended_id=True, check=False)
    rig.script.put(cut)
    rig.good()
    wait_for(lambda: len(rig.frames) == 1)
    time.sleep(0.05)
    assert [bytes(m.data) for m in rig.frames] == [GOOD_DATA]
    assert rig.bus.counts["malformed"] == 1


def test_malformed_lines_in_a_row_declare_the_bus_lost(rig: Rig) -> None:
    for _ in range(MALFORMED_LOST_AFTER - 1):
        rig.script.put(ValueError("garbage"))
    rig.good()      # a good frame between them: the run starts again
    wait_for(lambda: len(rig.frames) == 1)
    assert rig.bus.counts["lost"] == 0
    for _ in range(MALFORMED_LOST_AFTER):
        rig.script.put(ValueError("garbage"))
    wait_for(lambda: rig.bus.counts["lost"] == 1 and bool(rig.alarms))  # the alarm is reported just after the count
    assert rig.alarms[0][0] and "malformed lines in a row" in rig.alarms[0][1]
    wait_for(lambda: rig.opened == 2 and not rig.alarm_active)   # reopened, alarm cleared


def test_an_unexpected_reader_error_is_logged_and_the_reader_goes_on(
        rig: Rig, caplog: pytest.LogCaptureFixture) -> None:
    rig.script.put(RuntimeError("a bug in an interface"))
    rig.good()
    wait_for(lambda: len(rig.frames) == 1)
    assert rig.bus._guard.errors == 1
    assert any("reader" in r.getMessage() and r.exc_info for r in caplog.records)
    assert rig.bus.counts["lost"] == 0 and not rig.alarms


def test_unexpected_reader_errors_in_a_row_raise_the_alarm_and_reopen(rig: Rig) -> None:
    for _ in range(FAILED_LOST_AFTER):
        rig.script.put(RuntimeError("a bug in an interface"))
    wait_for(lambda: rig.bus.counts["lost"] == 1 and bool(rig.alarms))  # the alarm is reported just after the count
    assert rig.alarms[0][0] and "reader failed" in rig.alarms[0][1]
    wait_for(lambda: rig.opened == 2 and not rig.alarm_active)


def test_a_reader_that_dies_is_not_connected_and_raises_the_alarm(rig: Rig) -> None:
    previous_hook = threading.excepthook
    threading.excepthook = lambda args: None   # the death is expected here; keep pytest's output clean
    try:
        rig.script.put(ReaderKilled())
        wait_for(lambda: rig.bus._worker.died)
    finally:
        threading.excepthook = previous_hook
    assert not rig.bus.connected
    assert rig.alarm_active and "reader thread has ended" in rig.alarms[-1][1]
    rig.bus.send(HEADING_ID, GOOD_DATA)                    # checks the reader too: never raises
    assert len([a for a in rig.alarms if a[0]]) == 1       # raised once


# --- the same through python-can's real slcan parser on a pty -----------------------------------
class SlcanPty:
    """An slcan adapter that acks every command and writes whatever line the test gives it."""

    def __init__(self) -> None:
        self.master, self.slave = pty.openpty()
        tty.setraw(self.slave)
        self.path = os.ttyname(self.slave)
        threading.Thread(target=self._ack, daemon=True).start()

    def _ack(self) -> None:
        try:
            while True:
                data = os.read(self.master, 256)
                for _ in range(data.count(b"\r")):
                    os.write(self.master, b"\r")
        except OSError:   # closed at the end of the test
            return

    def line(self, text: bytes) -> None:
        os.write(self.master, text + b"\r")

    def close(self) -> None:
        os.close(self.master)
        os.close(self.slave)


def test_slcan_noise_on_a_real_pty_is_dropped() -> None:
    adapter = SlcanPty()
    alarms: list[tuple[bool, str]] = []
    bus = CanBus.from_settings("slcan", adapter.path, 250000,
                               report_alarm=lambda bad, reason: alarms.append((bad, reason)))
    frames: list[can.Message] = []
    bus.add_listener(lambda message, stamp: frames.append(message))
    good = f"T{HEADING_ID:08X}8{GOOD_DATA.hex().upper()}".encode()
    bus.start()
    try:
        wait_for(lambda: bus.connected)
        adapter.line(good)
        wait_for(lambda: len(frames) == 1)
        adapter.line(b"T1234")                                           # short: IndexError
        adapter.line(f"T{HEADING_ID:08X}800E8Z3FF7FFF7FFC".encode())     # a non-hex digit: ValueError
        adapter.line(f"T{HEADING_ID:08X}800E803".encode())               # cut: DLC 8, 3 bytes
        adapter.line(b"T\xff\xfe")                                       # not UTF-8
        adapter.line(good)
        wait_for(lambda: len(frames) == 2)
        assert bus.counts["malformed"] == 4
        assert bus.counts["lost"] == 0 and bus.counts["opened"] == 1
        assert bus.connected and bus._worker.alive and not alarms
        assert all(bytes(m.data) == GOOD_DATA for m in frames)
    finally:
        bus.stop()
        adapter.close()
