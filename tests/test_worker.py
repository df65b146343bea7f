"""WorkerThread: the start/stop/join rules every reader, sender and emulator thread shares."""

from __future__ import annotations

import logging
import threading
import time

import pytest

from minorsky.drivers.worker import WorkerThread

from test_n2k_bus import wait_for


def _loop(worker_box: list[WorkerThread], ticks: list[int]) -> None:
    worker = worker_box[0]
    while not worker.wait(0.01):
        ticks.append(1)


def _polling_worker(name: str = "test-loop") -> tuple[WorkerThread, list[int]]:
    ticks: list[int] = []
    box: list[WorkerThread] = []
    worker = WorkerThread(lambda: _loop(box, ticks), name)
    box.append(worker)
    return worker, ticks


def test_start_runs_the_loop_and_stop_ends_it() -> None:
    worker, ticks = _polling_worker("test-loop")
    assert not worker.started and not worker.alive and not worker.died and not worker.stopping
    worker.start()
    try:
        assert worker.started and worker.alive and not worker.died and not worker.stopping
        wait_for(lambda: len(ticks) >= 3)
        assert any(t.name == "test-loop" and t.daemon for t in threading.enumerate())
    finally:
        assert worker.stop() is True
    assert worker.stopping and not worker.started and not worker.alive and not worker.died
    assert not any(t.name == "test-loop" for t in threading.enumerate())
    assert worker.stop() is True   # again: nothing to stop


def test_stop_before_start_is_harmless() -> None:
    worker, _ = _polling_worker()
    assert worker.stop() is True
    worker.start()                 # and start clears the flag stop() set
    try:
        assert worker.alive and not worker.stopping
    finally:
        worker.stop()


def test_start_passes_its_arguments_to_the_target() -> None:
    got: list[object] = []
    done = threading.Event()
    worker = WorkerThread(lambda sink, n: (got.append((sink, n)), done.set()), "test-args")
    worker.start("sink", 3)
    assert done.wait(5.0)
    worker.stop()
    assert got == [("sink", 3)]


def test_starting_twice_is_refused() -> None:
    worker, _ = _polling_worker()
    worker.start()
    try:
        with pytest.raises(RuntimeError, match="already started"):
            worker.start()
        assert sum(t.name == "test-loop" for t in threading.enumerate()) == 1
    finally:
        worker.stop()


def test_a_thread_that_ignores_stop_makes_stop_return_false_and_warn(caplog: pytest.LogCaptureFixture) -> None:
    release = threading.Event()
    worker = WorkerThread(lambda: release.wait(10.0), "test-stubborn", join_timeout=0.05)
    worker.start()
    try:
        with caplog.at_level(logging.WARNING, logger="minorsky.drivers.worker"):
            began = time.monotonic()
            assert worker.stop() is False
            assert time.monotonic() - began < 2.0
        assert [r.levelno for r in caplog.records] == [logging.WARNING]
        assert "test-stubborn" in caplog.records[0].getMessage()
        assert not worker.started and not worker.alive   # stopped as far as the owner is concerned
        with pytest.raises(RuntimeError, match="still running"):
            worker.start()                 # clearing the flag would let the old loop run on beside a new one
    finally:
        release.set()
    worker.start()                         # once it has ended, a restart works
    worker.stop()


def test_the_warning_goes_to_the_given_logger(caplog: pytest.LogCaptureFixture) -> None:
    release = threading.Event()
    logger = logging.getLogger("minorsky.test.worker")
    worker = WorkerThread(lambda: release.wait(10.0), "test-stubborn", join_timeout=0.05, logger=logger)
    worker.start()
    try:
        with caplog.at_level(logging.WARNING, logger="minorsky.test.worker"):
            assert worker.stop() is False
        assert [r.name for r in caplog.records] == ["minorsky.test.worker"]
    finally:
        release.set()


def test_a_loop_that_returns_on_its_own_has_died() -> None:
    worker = WorkerThread(lambda: None, "test-ends")
    worker.start()
    wait_for(lambda: worker.died)
    assert worker.started and not worker.alive and not worker.stopping
    assert worker.stop() is True
    assert not worker.died and not worker.started   # stopped on purpose: no longer "died"


def test_a_thread_ended_by_stop_has_not_died() -> None:
    worker, _ = _polling_worker()
    worker.start()
    worker.stop()
    assert not worker.died


def test_restart_after_stop_runs_the_loop_again() -> None:
    runs: list[int] = []
    box: list[WorkerThread] = []

    def loop() -> None:
        runs.append(1)
        while not box[0].wait(0.01):
            pass

    worker = WorkerThread(loop, "test-restart")
    box.append(worker)
    worker.start()
    wait_for(lambda: len(runs) == 1)
    assert worker.stop() is True
    worker.start()
    try:
        wait_for(lambda: len(runs) == 2)
        assert worker.alive and not worker.stopping
    finally:
        assert worker.stop() is True


def test_stop_from_the_worker_thread_itself_does_not_deadlock() -> None:
    results: list[bool] = []
    box: list[WorkerThread] = []

    def loop() -> None:
        results.append(box[0].stop())   # a loop that decides to end: no join on itself
        results.append(box[0].stopping)

    worker = WorkerThread(loop, "test-self-stop")
    box.append(worker)
    worker.start()
    wait_for(lambda: len(results) == 2)
    assert results == [False, True]      # it has not ended yet while it asks; the flag is set
    wait_for(lambda: not any(t.name == "test-self-stop" for t in threading.enumerate()))
    assert not worker.started and not worker.alive and not worker.died
    assert worker.stop() is True
    worker.start()                       # and it can be started again
    wait_for(lambda: len(results) == 4)
    worker.stop()


def test_wait_returns_early_on_stop_and_stop_calls_wake() -> None:
    woken = threading.Event()
    waited: list[tuple[bool, float]] = []
    box: list[WorkerThread] = []

    def loop() -> None:
        began = time.monotonic()
        waited.append((box[0].wait(30.0), time.monotonic() - began))

    worker = WorkerThread(loop, "test-wait", wake=woken.set)
    box.append(worker)
    worker.start()
    time.sleep(0.05)
    assert not woken.is_set()
    assert worker.stop() is True
    assert woken.is_set()
    assert waited and waited[0][0] is True and waited[0][1] < 5.0
