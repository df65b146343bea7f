"""NmeaOutput (TCP broadcast, serial) and autopilot_sentences; loopback only."""

from __future__ import annotations

import math
import os
import pty
import socket
import threading
import time
import tty

import pytest

from minorsky.drivers.nmea0183.framing import parse_sentence
from minorsky.drivers.nmea0183.output import AlarmState, NmeaOutput, autopilot_sentences
from minorsky.drivers.nmea0183.sentences import decode
from minorsky.drivers.nmea0183.encoders import encode_hdt

from conftest import wait_for

pytestmark = pytest.mark.timeout(30)


def connect(port: int, rcvbuf: int | None = None) -> socket.socket:
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    if rcvbuf is not None:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf)  # before connect: the window
    sock.connect(("127.0.0.1", port))
    sock.settimeout(3.0)
    return sock


def read_lines(sock: socket.socket, count: int) -> list[str]:
    data = b""
    while data.count(b"\n") < count:
        chunk = sock.recv(4096)
        assert chunk, "server closed the connection"
        data += chunk
    return data.decode("ascii").splitlines()[:count]


def test_two_clients_both_receive_every_line() -> None:
    with NmeaOutput("127.0.0.1", 0) as output:
        assert output.port != 0
        first, second = connect(output.port), connect(output.port)
        assert wait_for(lambda: output.client_count == 2)
        lines = [encode_hdt(math.radians(d)) for d in (10.0, 20.0, 30.0)]
        for line in lines:
            assert output.publish(line)
        expected = [line.rstrip("\r\n") for line in lines]
        assert read_lines(first, 3) == expected
        assert read_lines(second, 3) == expected
        first.close()
        second.close()
    assert output.stats.lines_published == 3 and output.stats.clients_dropped == 0


def test_a_client_that_never_reads_is_dropped_and_never_blocks_publish() -> None:
    output = NmeaOutput("127.0.0.1", 0, client_backlog=16 * 1024)
    stalled = connect(output.port, rcvbuf=4096)   # connects, never reads
    reader = connect(output.port)
    assert wait_for(lambda: output.client_count == 2)
    line = encode_hdt(1.0)
    burst = threading.Thread(target=lambda: [output.publish(line) for _ in range(10_000)], daemon=True)
    burst.start()
    burst.join(timeout=10.0)  # generous: a publish that blocked on the stalled client would hang here
    assert not burst.is_alive(), "publish blocked"
    received = bytearray()

    def drain() -> None:  # the good client keeps reading while the stalled one fills up
        reader.settimeout(0.2)
        while output.stats.clients_dropped == 0 or len(received) < len(line):
            try:
                chunk = reader.recv(65536)
            except TimeoutError:
                continue
            if not chunk:
                return
            received.extend(chunk)

    draining = threading.Thread(target=drain, daemon=True)
    draining.start()
    deadline = time.monotonic() + 10.0
    while output.stats.clients_dropped == 0 and time.monotonic() < deadline:
        for _ in range(200):
            output.publish(line)
        time.sleep(0.005)
    draining.join(timeout=5.0)
    began = time.monotonic()
    output.close()
    assert time.monotonic() - began < 2.0
    stalled.close()
    reader.close()
    assert output.stats.clients_dropped == 1
    assert received.startswith(line.encode())  # the reading client was served all along


def test_autopilot_sentences_parse_back_with_the_project_parser() -> None:
    lines = autopilot_sentences(
        heading=math.radians(359.97), rate=math.radians(-12.0) / 60.0, rudder=math.radians(-5.0), mode="auto",
        set_heading=math.radians(10.0), rudder_limit=math.radians(35.0), off_heading_limit=math.radians(5.0),
        off_heading=True,
        alarms=[AlarmState("off_heading", "off heading 7.0 deg"), AlarmState("no_heading", acknowledged=True)])
    sentences = [parse_sentence(line) for line in lines]
    assert [s.formatter for s in sentences] == ["HDT", "ROT", "RSA", "HTD", "ALR", "ALR"]
    heading, rate, rudder = (decode(s)[0] for s in sentences[:3])
    assert heading.name == "true_heading" and heading.value == pytest.approx(0.0, abs=1e-3)  # 360.0 → 0.0
    assert rate.value == pytest.approx(math.radians(-12.0) / 60.0, rel=1e-3) and rate.valid
    assert rudder.value == pytest.approx(math.radians(-5.0), abs=1e-3)
    htd = sentences[3].fields
    assert htd[3] == "S" and htd[5] == "35.0" and htd[6] == "5.0" and htd[9] == "10.0"
    assert htd[14] == "V"  # off-heading limit reached
    first, second = sentences[4].fields, sentences[5].fields
    assert first[1:5] == ("001", "A", "V", "off heading 7.0 deg")
    assert second[1:4] == ("009", "A", "A")


def test_output_to_a_serial_port() -> None:
    master, slave = pty.openpty()
    tty.setraw(slave)
    path = os.ttyname(slave)
    output = NmeaOutput("127.0.0.1", 0, serial_port=path, baud=4800)
    try:
        output.publish(encode_hdt(1.0))
        deadline = time.monotonic() + 3.0
        data = b""
        os.set_blocking(master, False)
        while not data.endswith(b"\n") and time.monotonic() < deadline:
            try:
                data += os.read(master, 256)
            except BlockingIOError:
                time.sleep(0.01)
    finally:
        output.close()
        os.close(master)
        os.close(slave)
    assert data.decode() == encode_hdt(1.0)
