"""NMEA 0183 / IEC 61162-1 framing: checksum, the strict sentence parser, and a byte-stream line reader.

A sentence is `$` (or `!` for encapsulated data), an address field (two-character talker and
three-character formatter, or `P` + manufacturer mnemonic for proprietary sentences), data fields
separated by commas, `*hh` (the XOR of every character between the start character and `*`, in
hexadecimal) and CR LF; at most 82 characters in all, so at most 80 before the CR LF.
Everything that fails is reported as a `SentenceError` with a short reason, which the drivers
count; nothing here raises anything else on bad input.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass

MAX_SENTENCE_CHARS = 82            # IEC 61162-1, including the start character and CR LF
MAX_BODY_CHARS = MAX_SENTENCE_CHARS - 2
START_CHARS = b"$!"
MAX_BUFFERED_BYTES = 4 * MAX_SENTENCE_CHARS  # a stream with no line end for this long is garbage


class SentenceError(ValueError):
    """A sentence that must be dropped; `reason` is the counter's key."""

    def __init__(self, reason: str, detail: str = "") -> None:
        super().__init__(f"{reason}: {detail}" if detail else reason)
        self.reason = reason


@dataclass(frozen=True, slots=True)
class Sentence:
    """One checked sentence: `talker` is "" for proprietary ones (address "P…")."""

    start: str                 # "$" or "!"
    talker: str                # "HE", "TI", "GP", … ; "P" for proprietary
    formatter: str             # "HDT", "ROT", … ; for proprietary the rest of the address, e.g. "MNRB"
    fields: tuple[str, ...]

    @property
    def address(self) -> str:
        return self.talker + self.formatter


def checksum(body: str) -> int:
    """XOR of the characters of `body` (the text between the start character and `*`)."""
    value = 0
    for char in body.encode("ascii"):
        value ^= char
    return value


def _check_text(text: str) -> None:
    for char in text:
        # Printable ASCII only; `*` only as the checksum delimiter (checked by the caller).
        if not " " <= char <= "~":
            raise SentenceError("bad_character", repr(char))


def parse_sentence(line: str, require_checksum: bool = True) -> Sentence:
    """Parse one sentence (trailing CR LF allowed); raise SentenceError on any fault."""
    text = line.rstrip("\r\n")
    if len(text) > MAX_BODY_CHARS:
        raise SentenceError("too_long", f"{len(text) + 2} > {MAX_SENTENCE_CHARS} characters")
    if not text or text[0] not in "$!":
        raise SentenceError("framing", "no start character")
    _check_text(text)
    star = text.find("*")
    if star < 0:
        if require_checksum:
            raise SentenceError("no_checksum")
        body = text[1:]
    else:
        body, given = text[1:star], text[star + 1:]
        if len(given) != 2 or any(c not in "0123456789ABCDEFabcdef" for c in given):
            raise SentenceError("framing", f"checksum field {given!r}")
        if int(given, 16) != checksum(body):
            raise SentenceError("checksum", f"{given} != {checksum(body):02X}")
    if "*" in body or "$" in body or "!" in body:
        raise SentenceError("framing", "reserved character inside the sentence")
    address, *fields = body.split(",")
    if address.startswith("P") and 2 <= len(address) <= 6 and address.isalnum():
        talker, formatter = "P", address[1:]
    elif len(address) == 5 and address.isalnum() and address.isupper():
        talker, formatter = address[:2], address[2:]
    else:
        raise SentenceError("framing", f"address {address!r}")
    return Sentence(text[0], talker, formatter, tuple(fields))


def render(address: str, fields: list[str] | tuple[str, ...], start: str = "$") -> str:
    """A sentence with its checksum and CR LF; raise ValueError if it would break the framing."""
    body = ",".join([address, *fields])
    _check_text(body)
    if any(c in body for c in "*$!"):
        raise ValueError(f"reserved character in {body!r}")
    sentence = f"{start}{body}*{checksum(body):02X}\r\n"
    if len(sentence) > MAX_SENTENCE_CHARS:
        raise ValueError(f"{len(sentence)} characters > {MAX_SENTENCE_CHARS}: {sentence!r}")
    return sentence


class LineReader:
    """Cuts a byte stream into candidate sentences; survives garbage, partial lines and non-ASCII.

    Bytes before the last start character of a line are dropped (counted as "garbage"), a line that
    grows past MAX_BUFFERED_BYTES without an end is dropped ("too_long"), and bytes that are not
    ASCII make the line an "encoding" drop. LF alone ends a line too (CR is stripped).
    `on_drop(reason, data)`, if given, hears each drop with the bytes dropped (e.g. to log them).
    """

    def __init__(self, drops: Counter[str], on_drop: Callable[[str, bytes], None] | None = None) -> None:
        self._buffer = bytearray()
        self._drops = drops
        self._on_drop = on_drop
        self._overflowed = False

    def _drop(self, reason: str, data: bytes) -> None:
        self._drops[reason] += 1
        if self._on_drop is not None:
            self._on_drop(reason, data)

    def feed(self, data: bytes, end_of_message: bool = False) -> list[str]:
        """Lines completed by `data`; `end_of_message` (a UDP datagram) ends a pending line."""
        self._buffer += data
        *complete, rest = self._buffer.split(b"\n")
        self._buffer = bytearray(rest)
        if end_of_message and rest:
            complete.append(bytes(rest))
            self._buffer.clear()
        if complete and self._overflowed:
            complete.pop(0)  # the tail of the line dropped as too long
            self._overflowed = False
        lines = [line for raw in complete if (line := self._line(raw)) is not None]
        if len(self._buffer) > MAX_BUFFERED_BYTES:
            self._drop("too_long", bytes(self._buffer))
            self._buffer.clear()
            self._overflowed = True  # the tail up to the next LF belongs to the dropped line
        return lines

    def _line(self, raw: bytes) -> str | None:
        raw = raw.rstrip(b"\r")
        starts = [raw.rfind(c) for c in START_CHARS]
        start = max(starts)
        if start < 0:
            if raw.strip():
                self._drop("garbage", bytes(raw))
            return None
        if start > 0:
            self._drop("garbage", bytes(raw[:start]))
            raw = raw[start:]
        try:
            return raw.decode("ascii")
        except UnicodeDecodeError:
            self._drop("encoding", bytes(raw))
            return None
