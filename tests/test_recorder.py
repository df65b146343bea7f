"""Flight recorder: round trip, rotation and budget, kill -9 loss bound, full disk, non-blocking record()."""

from __future__ import annotations

import errno
import io
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from mcap.reader import make_reader

from minorsky.daemon import recorder as recorder_mod
from minorsky.daemon.recorder import FlightRecorder, read_messages


def _all_messages(directory: Path) -> list[tuple[str, float, dict]]:
    out: list[tuple[str, float, dict]] = []
    for path in sorted(directory.glob("*.mcap"), key=recorder_mod._name_key):
        out.extend(read_messages(path))
    return out


def test_round_trip_several_topics(tmp_path: Path) -> None:
    rec = FlightRecorder(tmp_path, flush_interval_s=0.05)
    state_schema = {"type": "object", "title": "state", "properties": {"heading": {"type": "number"}}}
    rec.register_topic("state", state_schema)
    sent = []
    for i in range(200):
        for topic, payload in (("state", {"heading": i * 0.5, "mode": "AUTO"}),
                               ("sources/gyro", {"rate": -i / 7, "ok": True, "raw": [1, 2, i]}),
                               ("alarms", {"id": "NO_HEADING", "raised": i % 2 == 0})):
            rec.record(topic, 1000.0 + i * 0.1, payload)
            sent.append((topic, 1000.0 + i * 0.1, payload))
    rec.close()
    assert not rec._thread.is_alive()
    got = list(read_messages(rec.current_path))
    assert [(t, p) for t, _, p in got] == [(t, p) for t, _, p in sent]
    assert all(abs(a[1] - b[1]) < 1e-6 for a, b in zip(got, sent))
    # Finished file: the stock seeking reader (needs the footer) sees JSON schemas Foxglove can use.
    with open(rec.current_path, "rb") as handle:
        reader = make_reader(handle)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics.message_count == 600
        channels = {c.topic: c for c in summary.channels.values()}
        assert set(channels) == {"state", "sources/gyro", "alarms"}
        assert all(c.message_encoding == "json" for c in channels.values())
        schema = summary.schemas[channels["state"].schema_id]
        assert schema.encoding == "jsonschema" and b'"heading"' in schema.data
    assert rec.stats.written == rec.stats.recorded == 600 and rec.stats.dropped == 0


def test_rotation_by_size_and_budget_removes_oldest(tmp_path: Path) -> None:
    rec = FlightRecorder(tmp_path, max_file_bytes=32 * 1024, disk_budget_bytes=120 * 1024, flush_interval_s=10)
    for i in range(600):
        rec.record("blob", i * 0.1, {"i": i, "noise": os.urandom(400).hex()})
        if i % 50 == 0:
            time.sleep(0.01)  # let the writer keep up so nothing is dropped
    rec.close()
    assert rec.stats.dropped == 0
    remaining = list(tmp_path.glob("minorsky-*.mcap"))
    assert rec.stats.files >= 5 and rec.stats.deleted >= 1
    assert len(remaining) == rec.stats.files - rec.stats.deleted >= 2
    assert sum(p.stat().st_size for p in remaining) <= 120 * 1024 + 2 * 32 * 1024
    ids = [p["i"] for _, _, p in _all_messages(tmp_path)]
    # The survivors are the newest: a contiguous run ending with the last message, not starting at 0.
    assert ids == list(range(ids[0], 600)) and ids[0] > 0


def test_rotation_by_time(tmp_path: Path) -> None:
    rec = FlightRecorder(tmp_path, max_file_seconds=0.2, flush_interval_s=0.05)
    rec.record("a", 0.0, {"n": 0})
    time.sleep(0.4)
    rec.record("a", 1.0, {"n": 1})
    rec.close()
    assert len(list(tmp_path.glob("*.mcap"))) == 2
    assert [p["n"] for _, _, p in _all_messages(tmp_path)] == [0, 1]


CHILD = """
import sys, time
from pathlib import Path
from minorsky.daemon.recorder import FlightRecorder
rec = FlightRecorder(Path(sys.argv[1]), flush_interval_s=float(sys.argv[2]))
n = 0
while True:
    rec.record("state", n * 0.01, {"n": n, "heading": 123.4})
    n += 1
    if n % 10 == 0:
        print(n, time.monotonic(), flush=True)
    time.sleep(0.001)
"""


def test_kill_9_loses_at_most_about_one_flush_interval(tmp_path: Path) -> None:
    flush = 0.2
    child = subprocess.Popen([sys.executable, "-c", CHILD, str(tmp_path), str(flush)],
                             stdout=subprocess.PIPE, text=True)
    reports: list[tuple[int, float]] = []
    try:
        assert child.stdout is not None
        for line in child.stdout:
            n, t = line.split()
            reports.append((int(n), float(t)))
            if reports[-1][1] - reports[0][1] > 3.0:
                break
    finally:
        child.send_signal(signal.SIGKILL)
        child.wait(5)
    (path,) = tmp_path.glob("*.mcap")
    got = [p["n"] for _, _, p in read_messages(path)]
    assert got == list(range(len(got)))  # an intact prefix, nothing garbled
    # Everything the child had recorded by (last report - flush - slack) must be on disk. The slack
    # is generous: on a loaded machine the child's fsync may take far longer than the interval.
    cutoff = reports[-1][1] - flush - 1.0
    must_have = max(n for n, t in reports if t <= cutoff)
    assert must_have > 0 and len(got) >= must_have, (len(got), must_have, reports[-1][0])


class _FullDisk(io.FileIO):
    """A file that fills up after a few KiB, as a full disk would."""

    def __init__(self, path: Path, limit: int) -> None:
        super().__init__(path, "xb")
        self.limit = limit

    def write(self, data) -> int:  # type: ignore[override]
        if self.tell() + len(data) > self.limit:
            raise OSError(errno.ENOSPC, "No space left on device")
        return super().write(data)


def test_full_disk_stops_recording_and_alarms_once(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(recorder_mod, "_open_stream", lambda path: _FullDisk(path, 4096))
    errors: list[str] = []
    alarmed = threading.Event()

    def on_error(reason: str) -> None:
        errors.append(reason)
        alarmed.set()

    rec = FlightRecorder(tmp_path, flush_interval_s=0.02, on_error=on_error)
    for i in range(2000):
        rec.record("state", i * 0.01, {"i": i, "pad": "x" * 100})  # must never raise
        if i % 100 == 0:
            time.sleep(0.01)
    assert alarmed.wait(5)
    dropped = rec.stats.dropped
    for i in range(100):
        rec.record("state", 99.0, {"i": i})
    assert rec.stats.dropped == dropped + 100
    rec.close()
    assert errors and len(errors) == 1 and "No space left" in errors[0]
    assert not rec._thread.is_alive()


class _Stalled(io.FileIO):
    """A file whose writes hang until released, like a stuck disk."""

    gate = threading.Event()
    entered = threading.Event()   # a write is hanging

    def write(self, data) -> int:  # type: ignore[override]
        self.entered.set()
        self.gate.wait(10)
        return super().write(data)


def test_record_on_full_queue_does_not_block(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    _Stalled.gate.clear()
    _Stalled.entered.clear()
    monkeypatch.setattr(recorder_mod, "_open_stream", lambda path: _Stalled(path, "xb"))
    rec = FlightRecorder(tmp_path, queue_size=10, flush_interval_s=0.01)
    # Until the writer hangs on the disk it drains the queue into its buffer as fast as records
    # come (how many depends on the machine's timing): wait for the hang, then flood.
    rec.record("state", -0.1, {"i": -1})
    assert _Stalled.entered.wait(5), "the writer never wrote"

    def tick() -> None:
        for i in range(1000):
            rec.record("state", i * 0.1, {"i": i})

    caller = threading.Thread(target=tick)
    caller.start()
    caller.join(5)
    blocked = caller.is_alive()
    _Stalled.gate.set()
    rec.close()
    assert not blocked
    # The hung writer takes nothing more: of the 1000, the queue's 10 go in (9 if the first record
    # still waits in it), the others are dropped and counted.
    assert rec.stats.recorded + rec.stats.dropped == 1 + 1000
    assert 1000 - 10 <= rec.stats.dropped <= 1000 - 9


def test_unserialisable_payload_is_rejected_not_raised(tmp_path: Path) -> None:
    rec = FlightRecorder(tmp_path)
    rec.record("state", 0.0, {"bad": object()})
    rec.record("state", 0.1, {"good": 1})
    rec.close()
    assert rec.stats.rejected == 1
    assert [p for _, _, p in read_messages(rec.current_path)] == [{"good": 1}]


def test_truncated_file_reads_up_to_last_complete_record(tmp_path: Path) -> None:
    rec = FlightRecorder(tmp_path / "rec", flush_interval_s=0.01)
    for i in range(300):
        rec.record("state", i * 0.1, {"i": i})
        if i % 30 == 0:
            time.sleep(0.02)  # several flushes, so several chunks
    rec.close()
    data = rec.current_path.read_bytes()
    cut = tmp_path / "cut.mcap"
    counts = []
    for size in range(8, len(data), max(1, len(data) // 97)):
        cut.write_bytes(data[:size])  # any byte boundary, as a crash or a full disk leaves it
        got = [p["i"] for _, _, p in read_messages(cut)]
        assert got == list(range(len(got)))
        counts.append(len(got))
    assert counts == sorted(counts) and 0 < counts[len(counts) // 2] < 300
