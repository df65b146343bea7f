"""The MAVLink link when its serial adapter goes away and comes back, and on corrupt frames."""

from __future__ import annotations

import logging
import os
import pty
import socket
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from minorsky.drivers.mavlink.link import REOPEN_INTERVAL_S, MavlinkLink, mavlink

from conftest import wait_for


class Adapter:
    """A serial port on a pty behind a stable path (udev's /dev/serial/by-id), pulled and plugged."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        self.master: int | None = None
        self.slave: int | None = None
        self.plug()

    def plug(self) -> None:
        self.master, self.slave = pty.openpty()
        if self.path.is_symlink():
            self.path.unlink()
        self.path.symlink_to(os.ttyname(self.slave))

    def pull(self) -> None:
        for fd in (self.master, self.slave):
            if fd is not None:
                os.close(fd)
        self.master = self.slave = None

    def heartbeat(self) -> None:
        assert self.master is not None
        os.write(self.master, self.mav.heartbeat_encode(11, 3, 0, 0, 4).pack(self.mav))


@pytest.fixture
def adapter(tmp_path: Path) -> Iterator[Adapter]:
    adapter = Adapter(tmp_path / "ttyFC")
    yield adapter
    adapter.pull()


def errors_from_link(caplog: pytest.LogCaptureFixture) -> list[str]:
    return [r.getMessage() for r in caplog.records
            if r.name == "minorsky.drivers.mavlink.link" and r.levelno >= logging.ERROR]


def test_a_pulled_adapter_is_closed_logged_once_and_the_idle_checks_go_on(
        adapter: Adapter, caplog: pytest.LogCaptureFixture) -> None:
    link = MavlinkLink("fc", str(adapter.path), 1, 191, 57600)
    checks: list[float] = []
    link.on_idle(checks.append)
    link.open()
    link.start()
    try:
        adapter.heartbeat()
        wait_for(lambda: link.received["HEARTBEAT"] == 1)
        adapter.pull()
        wait_for(lambda: not link.is_open)
        assert link.reopens == 1
        pulled = len(checks)
        time.sleep(2.5 * REOPEN_INTERVAL_S)          # a few reopen attempts
        assert link.alive
        assert len(checks) - pulled >= 2.5 * REOPEN_INTERVAL_S / 0.1 * 0.5   # the FC watch still runs
        assert len(errors_from_link(caplog)) == 1     # one outage, one line (not 10 a second)
    finally:
        link.stop()


def test_a_replugged_adapter_is_read_again(adapter: Adapter, caplog: pytest.LogCaptureFixture) -> None:
    caplog.set_level(logging.INFO, logger="minorsky.drivers.mavlink.link")
    link = MavlinkLink("fc", str(adapter.path), 1, 191, 57600)
    link.open()
    link.start()
    try:
        adapter.heartbeat()
        wait_for(lambda: link.received["HEARTBEAT"] == 1)
        adapter.pull()
        wait_for(lambda: not link.is_open)
        adapter.plug()                               # same path, a new device behind it
        deadline = time.monotonic() + 3 * REOPEN_INTERVAL_S
        while link.received["HEARTBEAT"] < 3 and time.monotonic() < deadline:
            adapter.heartbeat()
            time.sleep(0.1)
        assert link.received["HEARTBEAT"] >= 3
        assert link.send(lambda mav: mav.heartbeat_encode(18, 0, 0, 0, 4))   # and written to
        assert any("receiving again" in r.getMessage() for r in caplog.records)
    finally:
        link.stop()


def test_frames_with_a_bad_crc_are_counted_and_logged_rate_limited(caplog: pytest.LogCaptureFixture) -> None:
    link = MavlinkLink("fc", "udpin:127.0.0.1:0", 1, 191)
    link.open()
    link.start()
    sender = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        port = link.local_port()
        assert port is not None
        mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        bad = bytearray(mav.attitude_encode(0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.01).pack(mav))
        bad[-1] ^= 0xFF
        for _ in range(20):
            sender.sendto(bytes(bad), ("127.0.0.1", port))
        sender.sendto(mav.attitude_encode(0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.01).pack(mav), ("127.0.0.1", port))
        wait_for(lambda: link.received["ATTITUDE"] == 1)
        assert link.received["BAD_DATA"] == 20
        warnings = [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING and "dropped" in r.getMessage()]
        assert len(warnings) == 1 and "(crc)" in warnings[0] and "fd " in warnings[0]
    finally:
        sender.close()
        link.stop()
