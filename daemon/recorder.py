"""Flight recorder: every topic the daemon sees, written to rotating MCAP files (see docs/recording.md).

The control tick only serialises the payload and puts it on a bounded queue; one writer thread owns
the files. Every `flush_interval_s` the writer closes the current chunk (`mcap.writer.Writer.flush`,
mcap 1.6.0) and fsyncs, so a `kill -9` loses at most that interval; `read_messages` reads such a
footer-less file up to its last complete record.
"""

from __future__ import annotations

import errno
import json
import logging
import os
import queue
import shutil
import threading
import time as _time
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any, Callable

from mcap.exceptions import McapError
from mcap.writer import CompressionType, IndexType, Writer

from minorsky.daemon.recording_file import read_messages

log = logging.getLogger(__name__)

MiB = 1024 * 1024
CHUNK_BYTES = 256 * 1024  # a chunk is also closed at every flush; this caps memory between flushes
# No per-message index: it is written uncompressed (16 bytes a message) and would be half of a day's
# file; readers (Foxglove, mcap's reader) find messages through the chunk index instead.
INDEX_TYPES = IndexType.CHUNK | IndexType.ATTACHMENT | IndexType.METADATA
_STOP = object()


@dataclass(frozen=True)
class _NewHeader:
    header: "FileHeader"


@dataclass(frozen=True)
class FileHeader:
    """Written at the start of every file, so that each file stands alone (config, profile, ...)."""

    metadata: dict[str, dict[str, str]] = field(default_factory=dict)           # MCAP metadata records
    attachments: tuple[tuple[str, str, bytes], ...] = ()                         # (name, media type, data)
    messages: tuple[tuple[str, dict[str, Any]], ...] = ()                        # (topic, payload) first messages


@dataclass
class RecorderStats:
    recorded: int = 0  # accepted by record()
    dropped: int = 0  # queue full, or recording stopped after an error
    rejected: int = 0  # payload not JSON-serialisable
    written: int = 0  # handed to the MCAP writer
    files: int = 0
    deleted: int = 0


def _open_stream(path: Path) -> IO[bytes]:
    """Open a recording file; a seam for tests that simulate a full disk."""
    return open(path, "xb")


class FlightRecorder:
    """Non-blocking MCAP recorder with size/time rotation, a disk budget and bounded crash loss."""

    def __init__(self, directory: Path, *, max_file_bytes: int = 64 * MiB, max_file_seconds: float = 3600.0,
                 disk_budget_bytes: int = 1024 * MiB, flush_interval_s: float = 1.0,
                 on_error: Callable[[str], None] | None = None, queue_size: int = 10_000,
                 header: FileHeader | None = None, compression: CompressionType = CompressionType.ZSTD,
                 single_file: Path | None = None, block: bool = False) -> None:
        """`single_file`: write that one file (replaced; no rotation, no budget), e.g. `sim --record`.
        `block`: record() waits for room instead of dropping; only for runs faster than real time."""
        self.directory = Path(directory)
        self.max_file_bytes = max_file_bytes
        self.max_file_seconds = max_file_seconds
        self.disk_budget_bytes = disk_budget_bytes
        self.flush_interval_s = flush_interval_s
        self.on_error = on_error
        self.stats = RecorderStats()
        self.compression = compression
        self.single_file = None if single_file is None else Path(single_file)
        self.block = block
        self._header = header or FileHeader()
        self.current_path: Path | None = None
        self.error: str | None = None
        self._queue: queue.Queue[Any] = queue.Queue(maxsize=queue_size)
        self._schemas: dict[str, dict[str, Any]] = {}
        self._stopped = threading.Event()  # set on close() or after a write error
        self._stream: IO[bytes] | None = None
        self._writer: Writer | None = None
        self._channels: dict[str, int] = {}
        self._opened_at = 0.0
        self._seq = 0
        self._last_log_time = 0
        self._thread = threading.Thread(target=self._run, name="flight-recorder", daemon=True)
        self._thread.start()

    # -- caller side (control tick): never blocks, never raises ------------------------------------
    def register_topic(self, topic: str, schema: dict[str, Any]) -> None:
        """Give a topic its JSON schema; must come before the topic's first record()."""
        self._schemas[topic] = dict(schema)

    def set_header(self, header: FileHeader) -> None:
        """The header of the files started from now on (e.g. after a config reload).

        Queued in order, so that what was recorded before the call never lands in a file under
        the new header; if the queue is full the swap is immediate (a reload is rare)."""
        if not self._enqueue(_NewHeader(header)):
            self._header = header  # one reference swap: the writer thread reads it at rotation

    def record(self, topic: str, time: float, payload: dict[str, Any]) -> None:
        if self._stopped.is_set():
            self.stats.dropped += 1
            return
        try:
            # Serialise now: the caller may mutate the dict later, and replay needs what it saw.
            data = json.dumps(payload, separators=(",", ":")).encode()
            log_time = max(0, round(time * 1e9))
        except (TypeError, ValueError, OverflowError):
            self.stats.rejected += 1
            return
        if not self._enqueue((topic, log_time, data)):
            self.stats.dropped += 1
            return
        self.stats.recorded += 1

    def _enqueue(self, item: Any) -> bool:
        if not self.block:
            try:
                self._queue.put_nowait(item)
                return True
            except queue.Full:
                return False
        # Waits for room, but not for a writer that has stopped (a write error): it never drains.
        while not self._stopped.is_set():
            try:
                self._queue.put(item, timeout=0.1)
                return True
            except queue.Full:
                continue
        return False

    def close(self, timeout: float = 2.0) -> None:
        """Write what is queued, finish the file with its footer and stop the writer thread."""
        self._stopped.set()
        try:
            self._queue.put_nowait(_STOP)
        except queue.Full:
            pass  # the writer sees _stopped and drains the queue anyway
        self._thread.join(timeout)
        if self._thread.is_alive():
            log.warning("flight recorder did not finish within %.1f s", timeout)

    # -- writer thread -------------------------------------------------------------------------------
    def _run(self) -> None:
        next_flush = _time.monotonic() + self.flush_interval_s
        try:
            while True:
                wait = max(0.0, next_flush - _time.monotonic())
                try:
                    item = self._queue.get(timeout=wait)
                except queue.Empty:
                    item = None
                if item is _STOP or self._stopped.is_set():
                    if item is not None and item is not _STOP:
                        self._write(item)
                    self._drain()
                    self._finish()
                    return
                if item is not None:
                    self._write(item)
                if _time.monotonic() >= next_flush:
                    self._flush()
                    next_flush = _time.monotonic() + self.flush_interval_s
        except (OSError, McapError, ValueError) as err:
            # ValueError: e.g. write to a file already closed under us. Stop, keep steering.
            self._fail(f"cannot write {self._target()}: {err}")
        except Exception as err:  # noqa: BLE001 — the thread boundary: any bug stops recording, loudly
            log.exception("flight recorder writer failed")
            self._fail(f"writer failed on {self._target()}: {err!r}")

    def _target(self) -> Path:
        """What an error names: the open file, else the one file of `single_file`, else the directory
        (the first file could not be opened, e.g. the directory cannot be created)."""
        return self.current_path or self.single_file or self.directory

    def _drain(self) -> None:
        while True:
            try:
                item = self._queue.get_nowait()
            except queue.Empty:
                return
            if item is not _STOP:
                self._write(item)

    def _write(self, item: Any) -> None:
        if isinstance(item, _NewHeader):
            self._header = item.header
            return
        topic, log_time, data = item
        self._last_log_time = log_time
        if self._writer is None or self._due_rotation():
            self._rotate(log_time)
        self._add(topic, log_time, data)
        self.stats.written += 1

    def _add(self, topic: str, log_time: int, data: bytes) -> None:
        assert self._writer is not None
        channel = self._channels.get(topic)
        if channel is None:
            schema = self._schemas.get(topic, {"type": "object", "title": topic})
            schema_id = self._writer.register_schema(name=topic, encoding="jsonschema",
                                                     data=json.dumps(schema).encode())
            channel = self._writer.register_channel(topic=topic, message_encoding="json", schema_id=schema_id)
            self._channels[topic] = channel
        self._writer.add_message(channel_id=channel, log_time=log_time, data=data, publish_time=log_time)

    def _due_rotation(self) -> bool:
        assert self._stream is not None
        if self.single_file is not None:
            return False
        return (self._stream.tell() >= self.max_file_bytes
                or _time.monotonic() - self._opened_at >= self.max_file_seconds)

    def _flush(self) -> None:
        if self._writer is not None and self._stream is not None:
            self._writer.flush()  # closes the open chunk and flushes Python's buffer
            os.fsync(self._stream.fileno())
            # fsync succeeds on a file whose directory was removed: without this check everything
            # up to the next rotation (an hour) would go to an unlinked inode, with no error.
            gone = self._whereabouts()
            if gone is not None:
                self._file_lost(gone)

    def _whereabouts(self) -> str | None:
        """None while the open file is still `current_path`; else what became of it."""
        assert self._stream is not None and self.current_path is not None
        opened = os.fstat(self._stream.fileno())
        if opened.st_nlink == 0:
            return "removed"
        try:
            named = os.stat(self.current_path)
        except (FileNotFoundError, NotADirectoryError):
            return "moved"  # still linked, elsewhere: the directory was renamed or the file moved
        if (named.st_dev, named.st_ino) != (opened.st_dev, opened.st_ino):
            return "moved"
        return None

    def _file_lost(self, gone: str) -> None:
        """The open file left the directory: finish it (footer), copy it back if it was removed
        (the open descriptor still holds all of it), raise the alarm and go on in a new file."""
        assert self._writer is not None and self._stream is not None and self.current_path is not None
        lost = self.current_path
        writer, stream = self._writer, self._stream
        self._writer, self._stream = None, None
        rescued: Path | None = None
        try:
            writer.finish()
            stream.flush()
            if gone == "removed":
                rescued = self._rescue(stream.fileno(), lost)
        finally:
            stream.close()
        if gone == "removed":
            kept = f"what it held is copied back to {rescued}" if rescued else "what it held is lost"
        else:
            kept = "it was moved away whole and finished where it is now"
        reason = f"recording file {lost} was {gone} while recording (directory {self.directory}); {kept}"
        if self.single_file is not None:
            # One file only (sim --record): a new file at that path would replace the copy; stop.
            raise OSError(errno.ENOENT, reason)
        log.error("flight recorder: %s; recording goes on in a new file", reason)
        if self.on_error is not None:
            self.on_error(reason)
        self._rotate(self._last_log_time)  # at once: the directory is back before the next flush

    def _rescue(self, fd: int, lost: Path) -> Path | None:
        """Copy an unlinked file's bytes (through /proc, Linux) back under its name, or a new one."""
        directory = lost.parent
        directory.mkdir(parents=True, exist_ok=True)
        target = lost if not lost.exists() else self._new_path()
        try:
            with open(f"/proc/self/fd/{fd}", "rb") as source, _open_stream(target) as copy:
                shutil.copyfileobj(source, copy)
                copy.flush()
                os.fsync(copy.fileno())
        except FileNotFoundError:  # no /proc: the bytes cannot be reached any more
            log.error("flight recorder: cannot read back the removed %s (no /proc/self/fd)", lost)
            return None
        self.stats.files += 1
        return target

    def _new_path(self) -> Path:
        stamp = _time.strftime("%Y%m%d-%H%M%S", _time.gmtime())
        while True:
            path = self.directory / f"{FILE_PREFIX}{stamp}-{self._seq}{FILE_SUFFIX}"
            self._seq += 1
            if not path.exists():
                return path

    def _rotate(self, log_time: int) -> None:
        self._finish()
        self.directory.mkdir(parents=True, exist_ok=True)
        path = self.single_file if self.single_file is not None else self._new_path()
        self._stream = _open_stream(path) if self.single_file is None else open(path, "wb")  # sim: replace
        self.current_path = path
        # Small files need small chunks, or the size check (which sees only closed chunks) overshoots.
        chunk = min(CHUNK_BYTES, max(4096, self.max_file_bytes // 8))
        self._writer = Writer(self._stream, chunk_size=chunk, compression=self.compression, index_types=INDEX_TYPES)
        self._writer.start(profile="", library="minorsky")
        self._channels = {}  # schemas and channels are per file
        header = self._header
        for name, values in header.metadata.items():
            self._writer.add_metadata(name, values)
        for name, media_type, blob in header.attachments:
            self._writer.add_attachment(create_time=0, log_time=log_time, name=name, media_type=media_type, data=blob)
        for topic, payload in header.messages:
            self._add(topic, log_time, json.dumps(payload, separators=(",", ":")).encode())
        # The header on disk at once: a kill -9 before the first flush left a 0-byte file, which
        # tells replay nothing (not even its run) and made a directory of one run look like two.
        self._writer.flush()
        os.fsync(self._stream.fileno())
        self._opened_at = _time.monotonic()
        self.stats.files += 1
        if self.single_file is None:
            self._enforce_budget()

    def _finish(self) -> None:
        if self._writer is None or self._stream is None:
            return
        writer, stream = self._writer, self._stream
        self._writer, self._stream = None, None
        try:
            writer.finish()  # chunk, summary and footer
            stream.flush()
            os.fsync(stream.fileno())
        finally:
            stream.close()

    def _enforce_budget(self) -> None:
        sizes: dict[Path, tuple[float, int]] = {}
        for p in self.directory.glob(FILE_GLOB):  # only our own files: a user's .mcap there is not ours to delete
            try:
                st = p.stat()
            except FileNotFoundError:
                continue  # removed by someone else meanwhile
            sizes[p] = (st.st_mtime_ns, st.st_size)
        total = sum(size for _, size in sizes.values())
        files = sorted((p for p in sizes if p != self.current_path), key=lambda p: (sizes[p][0], _name_key(p)))
        while files and total > self.disk_budget_bytes:
            oldest = files.pop(0)
            total -= sizes[oldest][1]
            oldest.unlink(missing_ok=True)
            self.stats.deleted += 1
            log.info("flight recorder: removed %s to stay under the disk budget", oldest.name)

    def _fail(self, reason: str) -> None:
        self._stopped.set()
        self.error = reason
        log.error("flight recording stopped: %s", reason)
        if self._stream is not None:
            try:
                self._stream.close()  # no footer: the file stays readable with read_messages()
            except OSError:
                pass
        self._writer, self._stream = None, None
        if self.on_error is not None:
            self.on_error(reason)


FILE_PREFIX, FILE_SUFFIX = "minorsky-", ".mcap"
FILE_GLOB = f"{FILE_PREFIX}*{FILE_SUFFIX}"  # minorsky-YYYYmmdd-HHMMSS-N.mcap, the recorder's own files


def _name_key(path: Path) -> tuple[str, int]:
    # minorsky-STAMP-N: order N numerically so file 10 is newer than file 9 of the same second
    stem, _, seq = path.stem.rpartition("-")
    return (stem, int(seq)) if seq.isdigit() else (path.stem, -1)


__all__ = ["FILE_GLOB", "FileHeader", "FlightRecorder", "RecorderStats", "read_messages"]
