"""The command queue: a command its sender stopped waiting for is never carried out later."""

from __future__ import annotations

import queue
import threading
import time
from pathlib import Path

import pytest

from minorsky.daemon import commands
from minorsky.daemon.commands import ABANDONED_KEY, NO_ANSWER, PendingCommand, submit
from minorsky.daemon.helm import CommandError

from helm_rig import Rig, write_config


def test_a_command_that_timed_out_is_not_carried_out_by_the_next_tick(tmp_path: Path) -> None:
    rig = Rig(write_config(tmp_path))
    rig.step(400)  # ready to engage
    reply: dict = {}
    # The control loop is busy for longer than the sender waits.
    sender = threading.Thread(target=lambda: reply.update(submit(rig.daemon.command_queue, {"command": "engage"},
                                                                 timeout=0.1)))
    sender.start()
    sender.join()
    assert reply["ok"] is False and NO_ANSWER in reply["error"] and "not carried out" in reply["error"]
    rig.step(20)  # the loop comes back and serves its queue
    assert rig.daemon.mode.value == "standby"
    assert rig.daemon.status()["set_heading_deg"] is None
    assert rig.gear.released
    # The next engage, answered in time, is carried out.
    sender = threading.Thread(target=lambda: reply.update(submit(rig.daemon.command_queue, {"command": "engage"})))
    sender.start()
    while sender.is_alive():
        rig.step()
    assert reply["ok"] is True and rig.daemon.mode.value == "auto"


def test_the_refusal_is_in_the_request_so_a_replay_refuses_it_too(tmp_path: Path) -> None:
    rig = Rig(write_config(tmp_path))
    rig.step(400)
    pending_queue: queue.SimpleQueue[PendingCommand] = queue.SimpleQueue()
    submit(pending_queue, {"command": "engage"}, timeout=0.01)
    pending = pending_queue.get_nowait()
    assert not pending.claim()
    recorded = dict(pending.request)  # what the flight recording keeps, read back as a plain dict
    assert recorded[ABANDONED_KEY] is True
    with pytest.raises(CommandError, match="stopped waiting"):
        rig.daemon.command(recorded)
    assert rig.daemon.mode.value == "standby"


def test_a_command_claimed_as_the_wait_ends_gets_its_real_reply() -> None:
    pending_queue: queue.SimpleQueue[PendingCommand] = queue.SimpleQueue()

    def slow_control_thread() -> None:
        pending = pending_queue.get(timeout=5.0)
        assert pending.claim()          # taken before the sender's wait runs out ...
        time.sleep(0.3)                 # ... and carried out slowly
        pending.answer({"ok": True, "mode": "auto"})

    server = threading.Thread(target=slow_control_thread)
    server.start()
    reply = submit(pending_queue, {"command": "engage"}, timeout=0.1)
    server.join()
    assert reply == {"ok": True, "mode": "auto"}  # carried out, so the sender is told so


def test_a_command_claimed_but_never_answered_is_reported_as_unknown(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(commands, "CLAIMED_GRACE_S", 0.05)
    pending_queue: queue.SimpleQueue[PendingCommand] = queue.SimpleQueue()
    claimed = threading.Event()

    def stuck_control_thread() -> None:
        pending_queue.get(timeout=5.0).claim()
        claimed.set()

    server = threading.Thread(target=stuck_control_thread)
    server.start()
    reply = submit(pending_queue, {"command": "engage"}, timeout=0.2)
    server.join()
    assert claimed.is_set()
    assert reply["ok"] is False and NO_ANSWER in reply["error"] and "unknown" in reply["error"]


def test_claim_and_abandon_exclude_each_other() -> None:
    first = PendingCommand({"command": "status"})
    assert first.claim() and first.claim()   # the control thread may ask twice
    assert not first.abandon()
    assert ABANDONED_KEY not in first.request
    second = PendingCommand({"command": "status"})
    assert second.abandon() and not second.claim()
    # The sender's own dict is not marked: submit's caller may reuse it.
    mine = {"command": "status"}
    third = PendingCommand(mine)
    third.abandon()
    assert ABANDONED_KEY not in mine
