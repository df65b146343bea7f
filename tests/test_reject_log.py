"""RejectLog: corrupt input is visible in the log, one warning per reason per interval."""

from __future__ import annotations

import logging

import pytest

from minorsky.drivers.loop_guard import RejectLog


class FakeClock:
    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


def warnings_of(caplog: pytest.LogCaptureFixture) -> list[str]:
    return [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING]


def test_first_rejection_is_logged_at_once_then_at_most_once_per_interval(caplog: pytest.LogCaptureFixture) -> None:
    clock = FakeClock()
    rejects = RejectLog("gyro", logging.getLogger("test.reject"), interval=10.0, clock=clock)
    with caplog.at_level(logging.WARNING):
        rejects.rejected("checksum", "$HEHDT,12.0,T*00")
        for _ in range(49):
            clock.now += 0.2
            rejects.rejected("checksum", "$HEHDT,13.0,T*00")
        assert warnings_of(caplog) == ["gyro: 1 dropped (checksum), last: '$HEHDT,12.0,T*00'"]
        clock.now += 0.21    # 10.01 s after the first warning
        rejects.rejected("checksum", "$HEHDT,14.0,T*00")
    assert warnings_of(caplog)[1] == "gyro: 50 dropped (checksum) in 10 s, last: '$HEHDT,14.0,T*00'"
    assert rejects.total == 51


def test_each_reason_has_its_own_warning_and_long_examples_are_cut(caplog: pytest.LogCaptureFixture) -> None:
    rejects = RejectLog("gyro", logging.getLogger("test.reject"), clock=FakeClock())
    with caplog.at_level(logging.WARNING):
        rejects.rejected("checksum", "x" * 500)
        rejects.rejected("framing", b"\xff\x00")
    messages = warnings_of(caplog)
    assert len(messages) == 2
    assert "(checksum)" in messages[0] and len(messages[0]) < 120
    assert "(framing)" in messages[1] and "\\xff" in messages[1]
