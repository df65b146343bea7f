"""Review finding 5 (Zenoh): a failing item or command does not end the telemetry or command
worker, and a worker that did end makes publish() raise (the daemon then raises OUTPUT)."""

from __future__ import annotations

import queue
import threading
from typing import Any

import pytest

from minorsky.daemon.backends import BackendContext
from minorsky.daemon.telemetry.backend import ZenohLink
from minorsky.daemon.telemetry.commands import CommandQueryables
from minorsky.daemon.telemetry.publisher import TelemetryPublisher
from minorsky.daemon.telemetry.settings import ZenohSection

from test_n2k_node import wait_for
from test_zenoh_unit import _snapshot


class FakeQuery:
    """The parts of zenoh.Query the command worker touches."""

    def __init__(self, name: str) -> None:
        self.key_expr = f"minorsky/v/cmd/{name}"
        self.payload = None
        self.attachment = None
        self.replies: list[tuple[bool, str]] = []
        self.done = threading.Event()

    def reply(self, _key: str, body: str, encoding: str = "") -> None:
        self.replies.append((True, body))

    def reply_err(self, body: str, encoding: str = "") -> None:
        self.replies.append((False, body))

    def drop(self) -> None:
        self.done.set()


def test_a_failing_item_does_not_end_the_telemetry_thread() -> None:
    publisher = TelemetryPublisher("v", state_rate_hz=20.0, loop_rate_hz=1.0, queue_size=64, session=lambda: None)
    handled: list[str] = []
    real_handle = publisher._handle

    def handle(item: tuple[Any, ...]) -> None:
        if not handled:
            handled.append("boom")
            raise KeyError("a bug in one message")
        handled.append(item[0])
        real_handle(item)

    publisher._handle = handle  # type: ignore[method-assign]
    publisher.start()
    try:
        publisher.publish(_snapshot(0.0))
        publisher.publish(_snapshot(0.05))
        wait_for(lambda: len(handled) >= 2)
        assert publisher.put_errors == 1 and publisher._worker.alive
    finally:
        publisher.close()


def test_publish_raises_once_the_telemetry_thread_has_ended() -> None:
    publisher = TelemetryPublisher("v", state_rate_hz=20.0, loop_rate_hz=1.0, queue_size=64, session=lambda: None)
    publisher._worker.target = lambda: None  # the thread ends at once
    publisher.start()
    wait_for(lambda: publisher._worker.died)
    with pytest.raises(RuntimeError, match="telemetry thread has ended"):
        publisher.publish(_snapshot(0.0))
    publisher.close()
    publisher.publish(_snapshot(0.05))   # closed on purpose: no error


def _queryables() -> CommandQueryables:
    commands = CommandQueryables("v", queue.SimpleQueue(), max_pending=1, verifier=None)
    commands._worker = threading.Thread(target=commands._work_loop, daemon=True)
    commands._worker.start()
    return commands


def test_a_command_that_raises_is_answered_and_the_next_one_is_served() -> None:
    commands = _queryables()
    calls: list[str] = []

    def carry_out(query: FakeQuery) -> dict[str, Any]:
        calls.append(query.key_expr)
        if len(calls) == 1:
            raise AttributeError("a bug")
        return {"ok": True, "status": {}}

    commands._carry_out = carry_out  # type: ignore[assignment,method-assign]
    first, second = FakeQuery("status"), FakeQuery("status")
    commands._on_query(first)  # type: ignore[arg-type]
    assert first.done.wait(5.0)
    assert first.replies[0][0] is False and "internal error" in first.replies[0][1]
    commands._on_query(second)  # type: ignore[arg-type]   # max_pending = 1: busy if the worker had died
    assert second.done.wait(5.0)
    assert second.replies[0][0] is True and commands.busy == 0
    assert commands.alive
    commands._work.put(None)


def test_a_dead_command_worker_cuts_the_zenoh_output_off() -> None:
    section = ZenohSection(listen=[], connect=["tcp/127.0.0.1:9"])
    link = ZenohLink(section, BackendContext(None, None, 0.0, lambda: 0.0, queue.SimpleQueue(), False))  # type: ignore[arg-type]
    link.commands = CommandQueryables("v", queue.SimpleQueue(), max_pending=1, verifier=None)
    link.commands._worker = threading.Thread(target=lambda: None)
    link.commands._worker.start()
    link.commands._worker.join()
    link.commands._queryable = object()  # type: ignore[assignment]  # still declared: queries would be "busy"
    link._session = object()  # type: ignore[assignment]
    closed = threading.Event()
    link.close = closed.set  # type: ignore[method-assign]
    with pytest.raises(RuntimeError, match="command worker has ended"):
        link.publish(_snapshot(0.0))
    assert closed.wait(5.0)   # and the link is closed (off the control thread)
