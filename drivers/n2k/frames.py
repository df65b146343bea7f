"""ISO 11783 framing of NMEA 2000 on 29-bit CAN: the identifier, and fast-packet transport.

Identifier (ISO 11783-3, canboat's `getISO11783BitsFromCanId`): priority in bits 26–28, data
page bits 24–25, PDU format (PF) 16–23, PDU specific (PS) 8–15, source 0–7. PF < 240 is PDU1:
addressed, PS is the destination and the PGN's low byte is 0. PF ≥ 240 is PDU2: broadcast, PS
is the group extension (the PGN's low byte) and the destination is "global" (255).

Fast packet (NMEA 2000 Appendix B; canboat's analyzer): a payload of up to 223 bytes in
frames of 8. Byte 0 of each frame = sequence counter (3 bits, high) | frame index (5 bits).
Frame 0 carries the total length in byte 1 and 6 payload bytes; later frames carry 7. The
last frame is padded with 0xFF.
"""

from __future__ import annotations

import logging
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass

log = logging.getLogger(__name__)

GLOBAL_ADDRESS = 255      # destination "everyone"
NULL_ADDRESS = 254        # the source of "cannot claim" address claims
MAX_FAST_PACKET = 223     # 6 + 31·7 bytes
FRAME_PAD = 0xFF


@dataclass(frozen=True, slots=True)
class CanId:
    priority: int      # 0 (highest) .. 7
    pgn: int
    source: int
    destination: int   # 255 for PDU2 (broadcast) PGNs


def is_pdu1(pgn: int) -> bool:
    return ((pgn >> 8) & 0xFF) < 240


def can_id(priority: int, pgn: int, source: int, destination: int = GLOBAL_ADDRESS) -> int:
    """The 29-bit identifier for a PGN sent by `source` (to `destination`, for PDU1 PGNs)."""
    if not (0 <= priority <= 7 and 0 <= pgn < 1 << 18 and 0 <= source <= 255 and 0 <= destination <= 255):
        raise ValueError(f"bad identifier fields: priority {priority}, pgn {pgn}, source {source}, "
                         f"destination {destination}")
    if is_pdu1(pgn):
        # The PGN of an addressed message has PS = 0; the destination takes its place.
        return (priority << 26) | ((pgn & 0x3FF00) << 8) | (destination << 8) | source
    return (priority << 26) | (pgn << 8) | source


def parse_can_id(arbitration_id: int) -> CanId:
    arbitration_id &= 0x1FFFFFFF
    priority = (arbitration_id >> 26) & 0x7
    source = arbitration_id & 0xFF
    pdu_format = (arbitration_id >> 16) & 0xFF
    pdu_specific = (arbitration_id >> 8) & 0xFF
    data_page = (arbitration_id >> 24) & 0x3
    if pdu_format < 240:
        return CanId(priority, (data_page << 16) | (pdu_format << 8), source, pdu_specific)
    return CanId(priority, (data_page << 16) | (pdu_format << 8) | pdu_specific, source, GLOBAL_ADDRESS)


def fast_packet_frames(payload: bytes, sequence: int) -> list[bytes]:
    """The frames (8 bytes each) of one fast-packet message; `sequence` is taken modulo 8."""
    if len(payload) > MAX_FAST_PACKET:
        raise ValueError(f"fast-packet payload of {len(payload)} bytes: at most {MAX_FAST_PACKET}")
    counter = (sequence & 0x7) << 5
    frames = [bytes((counter, len(payload))) + payload[:6]]
    index = 1
    for start in range(6, len(payload), 7):
        frames.append(bytes((counter | index,)) + payload[start:start + 7])
        index += 1
    return [frame.ljust(8, bytes((FRAME_PAD,))) for frame in frames]


@dataclass(slots=True)
class _Partial:
    sequence: int
    length: int
    next_index: int
    data: bytearray


class FastPacketAssembler:
    """Joins fast-packet frames per (source, PGN). A frame out of order, a missing frame or a
    second message starting before the first finished drops the message; nothing raises.

    `counts`: "completed", and drops by reason — "out_of_order" (an unexpected frame index or
    sequence), "orphan" (a continuation with no start), "interrupted" (a new start before the
    last message ended), "bad_length" (length 0 or > 223), "short_frame" (under 2 bytes, or
    under 8 bytes and not the last frame of its message: the bytes after it would be shifted).
    """

    def __init__(self, counts: Counter[str] | None = None,
                 on_drop: Callable[[str, int, int, bytes], None] | None = None) -> None:
        """`on_drop(reason, source, pgn, frame)`, if given, hears each drop (e.g. to log it)."""
        self.counts: Counter[str] = counts if counts is not None else Counter()
        self.on_drop = on_drop
        self._partial: dict[tuple[int, int], _Partial] = {}

    def _drop(self, reason: str, source: int, pgn: int, frame: bytes) -> None:
        self.counts[reason] += 1
        if self.on_drop is not None:
            self.on_drop(reason, source, pgn, frame)

    def push(self, source: int, pgn: int, frame: bytes) -> bytes | None:
        """Feed one frame; the whole payload when this frame completes a message, else None."""
        if len(frame) < 2:
            self._drop("short_frame", source, pgn, frame)
            return None
        key = (source, pgn)
        sequence, index = frame[0] >> 5, frame[0] & 0x1F
        if index == 0:
            if key in self._partial:
                self._drop("interrupted", source, pgn, frame)
            length = frame[1]
            if length == 0 or length > MAX_FAST_PACKET:
                self._partial.pop(key, None)
                self._drop("bad_length", source, pgn, frame)
                return None
            partial = _Partial(sequence, length, 1, bytearray(frame[2:8]))
            self._partial[key] = partial
        else:
            found = self._partial.get(key)
            if found is None:
                self._drop("orphan", source, pgn, frame)
                return None
            partial = found
            if index != partial.next_index or sequence != partial.sequence:
                del self._partial[key]
                self._drop("out_of_order", source, pgn, frame)
                return None
            partial.data += frame[1:8]
            partial.next_index += 1
        if len(partial.data) >= partial.length:
            del self._partial[key]
            self.counts["completed"] += 1
            return bytes(partial.data[:partial.length])
        if len(frame) < 8:
            # Only the last frame may be short; a truncated middle one would shift every later
            # byte, and the last frame's padding could make up the length with wrong bytes.
            del self._partial[key]
            self._drop("short_frame", source, pgn, frame)
        return None
