"""A local command socket: JSON lines on a unix stream socket, one reply per request.

`{"command": "engage"}` → `{"ok": true, ...}` or `{"ok": false, "error": "..."}`. The server thread
only parses and queues; commands run on the control thread between ticks, so nothing races the
control loop. The remote, authenticated path (issue 6: Zenoh, multicast scouting off) comes
later; this one is for the boat computer itself (file permissions guard it).
"""

from __future__ import annotations

import json
import logging
import os
import queue
import socket
import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

log = logging.getLogger(__name__)

REPLY_TIMEOUT_S = 2.0
MAX_REQUEST_BYTES = 4096
CLAIMED_GRACE_S = 1.0  # a command the control thread took just as its sender's wait ran out
NO_ANSWER = "the control loop did not answer in time"  # MAVLink's gcs.py maps this text to MAV_RESULT_FAILED
ABANDONED_KEY = "abandoned_by_sender"  # set in a request whose sender stopped waiting before it ran


class QueuedRequest(dict[str, Any]):
    """A request on the command queue; whoever comes first wins: the control thread claims it to
    carry it out, or its sender abandons it when the wait runs out. A sender told "no answer"
    must never find the command carried out afterwards (an engage, a new heading, minutes late).
    """

    __slots__ = ("_lock", "_state")

    def __init__(self, request: dict[str, Any]) -> None:
        super().__init__(request)
        self._lock = threading.Lock()
        self._state = "queued"  # → "claimed" or "abandoned", once

    def claim(self) -> bool:
        """Control thread: True to carry it out; False if its sender gave up on it."""
        with self._lock:
            if self._state == "abandoned":
                return False
            self._state = "claimed"
            return True

    def abandon(self) -> bool:
        """Sender: True if it will never be carried out; False if it is already being carried out."""
        with self._lock:
            if self._state == "claimed":
                return False
            self._state = "abandoned"
            self[ABANDONED_KEY] = True  # so the flight recording (and its replay) refuse it too
            return True


def claim(request: dict[str, Any]) -> bool:
    """Whether a request may be carried out now: not one abandoned by its sender (or recorded so)."""
    if isinstance(request, QueuedRequest):
        return request.claim()
    return request.get(ABANDONED_KEY) is not True


@dataclass(slots=True)
class PendingCommand:
    request: dict[str, Any]
    done: threading.Event = field(default_factory=threading.Event)
    reply: dict[str, Any] | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.request, QueuedRequest):
            self.request = QueuedRequest(self.request)

    def claim(self) -> bool:
        """Control thread, before carrying it out (helm.carry_out claims it too): False, skip it."""
        return claim(self.request)

    def abandon(self) -> bool:
        assert isinstance(self.request, QueuedRequest)
        return self.request.abandon()

    def answer(self, reply: dict[str, Any]) -> None:
        self.reply = reply
        self.done.set()


def submit(pending_queue: queue.SimpleQueue[PendingCommand], request: dict[str, Any],
           timeout: float = REPLY_TIMEOUT_S) -> dict[str, Any]:
    """Queue one command for the control thread and wait for its reply (from any other thread).

    Every command path (this socket, Zenoh, MAVLink) comes through here, so each command runs on
    the control thread between ticks, whoever sent it. One not begun within `timeout` is
    abandoned: the control thread refuses it when it gets to it, so "no answer" means "not done".
    """
    pending = PendingCommand(request)
    pending_queue.put(pending)
    if not pending.done.wait(timeout):
        if pending.abandon():
            log.warning("command %r: no reply within %g s; abandoned, it will not be carried out", request, timeout)
            return {"ok": False, "error": f"{NO_ANSWER} ({timeout:g} s): the command was not carried out"}
        # The control thread took it just now: its own reply is the truth, and it comes soon.
        if not pending.done.wait(CLAIMED_GRACE_S):
            log.warning("command %r: begun but no reply within %g s", request, timeout + CLAIMED_GRACE_S)
            return {"ok": False, "error": f"{NO_ANSWER}: the command was begun, its outcome is unknown (ask for status)"}
    assert pending.reply is not None
    return pending.reply


class CommandServer:
    def __init__(self, path: Path, pending: queue.SimpleQueue[PendingCommand] | None = None) -> None:
        self.path = path
        self.pending: queue.SimpleQueue[PendingCommand] = pending if pending is not None else queue.SimpleQueue()
        self._stop = threading.Event()
        self._server: socket.socket | None = None
        self._thread: threading.Thread | None = None

    def start(self) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.path.unlink(missing_ok=True)
        server = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        server.bind(str(self.path))
        os.chmod(self.path, 0o660)
        server.listen(4)
        server.settimeout(0.2)
        self._server = server
        self._thread = threading.Thread(target=self._serve, name="command-socket", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        if self._server is not None:
            self._server.close()
        self.path.unlink(missing_ok=True)

    def _serve(self) -> None:
        assert self._server is not None
        while not self._stop.is_set():
            try:
                connection, _ = self._server.accept()
            except TimeoutError:
                continue
            except OSError as err:
                if not self._stop.is_set():
                    log.error("command socket: %s", err)
                return
            with connection:
                connection.settimeout(REPLY_TIMEOUT_S)
                self._handle(connection)

    def _handle(self, connection: socket.socket) -> None:
        try:
            line = connection.makefile("rb").readline(MAX_REQUEST_BYTES)
        except OSError as err:
            log.warning("command socket: reading a request failed: %s", err)
            return
        reply = self._reply_to(line)
        try:
            connection.sendall((json.dumps(reply) + "\n").encode())
        except OSError as err:
            log.warning("command socket: the client left before its reply: %s", err)

    def _reply_to(self, line: bytes) -> dict[str, Any]:
        try:
            request = json.loads(line)
        except (UnicodeDecodeError, json.JSONDecodeError) as err:
            return {"ok": False, "error": f"not a JSON line: {err}"}
        if not isinstance(request, dict) or not isinstance(request.get("command"), str):
            return {"ok": False, "error": 'a request is an object with a "command" string'}
        return submit(self.pending, request)


def send_command(path: Path, request: dict[str, Any], timeout: float = 5.0) -> dict[str, Any]:
    """Client side: one request, one reply."""
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as client:
        client.settimeout(timeout)
        client.connect(str(path))
        client.sendall((json.dumps(request) + "\n").encode())
        reply = client.makefile("rb").readline()
    return json.loads(reply)
