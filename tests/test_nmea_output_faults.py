"""The NMEA 0183 output under a flood of clients, fds past select()'s 1024, and a failing sender."""

from __future__ import annotations

import logging
import math
import os
import resource
import threading
from collections.abc import Iterator

import pytest

from minorsky.drivers.nmea0183.encoders import encode_hdt
from minorsky.drivers.nmea0183.output import NmeaOutput, _writable

from test_nmea_output import connect, read_lines, wait_for

pytestmark = pytest.mark.timeout(60)
LINE = encode_hdt(math.radians(10.0))


def test_clients_beyond_the_cap_are_refused_and_the_rest_served(caplog: pytest.LogCaptureFixture) -> None:
    with NmeaOutput("127.0.0.1", 0, max_clients=3) as output:
        clients = [connect(output.port) for _ in range(6)]
        assert wait_for(lambda: output.stats.clients_refused == 3)
        assert output.client_count == 3 and output.stats.clients_accepted == 3
        assert output.publish(LINE)
        served = refused = 0
        for client in clients:
            try:
                data = client.recv(4096)
            except ConnectionResetError:
                data = b""
            if data:
                served += 1
                assert data.decode("ascii") == LINE
            else:
                refused += 1      # closed at once by the server
            client.close()
        assert (served, refused) == (3, 3)
        warnings = [r.getMessage() for r in caplog.records if "over 3 clients" in r.getMessage()]
        assert len(warnings) == 1     # rate-limited, not one per refused client
    assert not output.died


@pytest.fixture
def high_fds() -> Iterator[None]:
    """Occupy the low fd numbers, so that the next sockets are past select()'s FD_SETSIZE (1024)."""
    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    if hard < 1200:
        pytest.skip(f"RLIMIT_NOFILE hard limit {hard}: cannot open fds past 1024")
    if soft < 1200:
        resource.setrlimit(resource.RLIMIT_NOFILE, (1200, hard))
    held: list[int] = []
    null = os.open(os.devnull, os.O_RDONLY)
    try:
        while (fd := os.dup(null)) <= 1030:
            held.append(fd)
        held.append(fd)
        yield
    finally:
        for fd in held + [null]:
            os.close(fd)
        resource.setrlimit(resource.RLIMIT_NOFILE, (soft, hard))


def test_clients_on_fds_past_1024_are_served(high_fds: None) -> None:
    with NmeaOutput("127.0.0.1", 0) as output:
        client = connect(output.port)
        assert wait_for(lambda: output.client_count == 1)
        for _ in range(3):
            assert output.publish(LINE)
        assert read_lines(client, 3) == [LINE.rstrip("\r\n")] * 3
        client.close()
        assert wait_for(lambda: output.client_count == 0)   # its close was seen (the read side works too)
        assert not output.died and output._worker.alive


def test_writable_takes_fds_past_1024(high_fds: None) -> None:
    read_end, write_end = os.pipe()
    try:
        assert write_end > 1024
        assert _writable(write_end)
    finally:
        os.close(read_end)
        os.close(write_end)


def test_a_failing_iteration_is_logged_and_the_sender_goes_on(monkeypatch: pytest.MonkeyPatch,
                                                               caplog: pytest.LogCaptureFixture) -> None:
    with NmeaOutput("127.0.0.1", 0) as output:
        client = connect(output.port)
        assert wait_for(lambda: output.client_count == 1)
        accept = output._accept
        failures = iter([True])

        def accept_once_broken() -> None:
            if next(failures, False):
                raise RuntimeError("a bug in one iteration")
            accept()

        monkeypatch.setattr(output, "_accept", accept_once_broken)
        assert wait_for(lambda: output._guard.errors == 1)
        assert output.publish(LINE)
        assert read_lines(client, 1) == [LINE.rstrip("\r\n")]
        assert any("NMEA output sender" in r.getMessage() and r.exc_info for r in caplog.records)
        client.close()


class SenderKilled(BaseException):
    """Not an Exception: gets past the loop guard, as a bug in the guard itself would."""


def test_publish_after_the_sender_died_says_so_and_never_raises(monkeypatch: pytest.MonkeyPatch,
                                                                 caplog: pytest.LogCaptureFixture) -> None:
    with NmeaOutput("127.0.0.1", 0) as output:
        def killed() -> None:
            raise SenderKilled()

        previous_hook = threading.excepthook
        threading.excepthook = lambda args: None   # the death is expected here
        try:
            monkeypatch.setattr(output, "_step", killed)
            assert wait_for(lambda: output.died)
        finally:
            threading.excepthook = previous_hook
        assert output.publish(LINE) is False
        assert output.publish(LINE) is False
        assert output.stats.lines_not_sent == 2
        errors = [r for r in caplog.records if r.levelno == logging.ERROR and "sender thread has ended" in r.getMessage()]
        assert len(errors) == 1
