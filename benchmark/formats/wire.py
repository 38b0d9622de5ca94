"""Vectorised protobuf wire-format primitives over NumPy byte arrays.

The generated ``shifts_pb2`` classes are correct but reading half a million predictions through them
costs one Python object access per point (about 40 s for 500,000 requests of 5 modes, measured with
the upb backend), so :mod:`benchmark.formats.pb` decodes the wire format itself, one nesting level at
a time, with every message of a level handled by the same NumPy operations. This module holds the
level-independent parts: varints, fixed-width values and the field scanner.

Wire format facts used here (protobuf encoding spec): a field is a varint key ``number << 3 | type``
followed by its value; type 0 is a varint, 1 eight little-endian bytes, 2 a varint length and that many
bytes, 5 four bytes; types 3 and 4 (groups) are not used by proto3. Varints are at most 10 bytes, 7 bits
per byte, least significant group first, the high bit set on every byte but the last.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

VARINT, I64, LEN, I32 = 0, 1, 2, 5
_MAX_VARINT_BYTES = 10


class WireError(Exception):
    """The bytes are not a well-formed protobuf message; ``str()`` says what and where."""


class LimitError(Exception):
    """The bytes declare more than the reader was told to accept; ``str()`` says what was found.

    Attributes:
        limit: the name of the limit exceeded (a field of :class:`benchmark.formats.pb.DecodeLimits`).
    """

    def __init__(self, message: str, limit: str) -> None:
        super().__init__(message)
        self.limit = limit


@dataclass(frozen=True)
class Fields:
    """Every field of a set of messages, ordered by message and then by position within it.

    Attributes:
        owner: (F,) int64 index of the message (into the spans given to :func:`scan_fields`).
        number: (F,) int64 field number.
        wire_type: (F,) int64 wire type (0, 1, 2 or 5).
        value: (F,) uint64 value of varint fields (0 for the others).
        start: (F,) int64 byte offset of the value (for length-delimited fields, of the payload).
        end: (F,) int64 byte offset one past the value.
    """

    owner: np.ndarray
    number: np.ndarray
    wire_type: np.ndarray
    value: np.ndarray
    start: np.ndarray
    end: np.ndarray

    def select(self, number: int, wire_type: int, what: str) -> np.ndarray:
        """Indices of the fields with ``number``; raise when one has another wire type."""
        hit = np.flatnonzero(self.number == number)
        wrong = hit[self.wire_type[hit] != wire_type]
        if wrong.size:
            i = int(wrong[0])
            raise WireError(
                f"{what} (field {number}) must have wire type {wire_type}; got {int(self.wire_type[i])} "
                f"at byte {int(self.start[i])}"
            )
        return hit

    def last(self, number: int, wire_type: int, what: str) -> np.ndarray:
        """Indices of the last occurrence of a scalar field in each message (proto3: last one wins)."""
        hit = self.select(number, wire_type, what)
        owners = self.owner[hit]
        keep = np.ones(hit.size, dtype=bool)
        keep[:-1] = owners[1:] != owners[:-1]
        return hit[keep]


def read_varints(buf: np.ndarray, pos: np.ndarray, end: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Decode one varint at each position.

    Args:
        buf: (B,) uint8, the whole file.
        pos: (M,) int64 offsets of the varints.
        end: (M,) int64 offset each varint must end before (the end of its enclosing message).

    Returns:
        ``(values, sizes)``: (M,) uint64 decoded values and (M,) int64 byte counts.

    Raises:
        WireError: a varint runs past ``end`` or is longer than 10 bytes.
    """
    values = np.zeros(pos.shape[0], dtype=np.uint64)
    sizes = np.ones(pos.shape[0], dtype=np.int64)
    active = np.arange(pos.shape[0])
    for i in range(_MAX_VARINT_BYTES):
        at = pos[active] + i
        if np.any(at >= end[active]):
            j = int(active[np.argmax(at >= end[active])])
            raise WireError(f"truncated varint at byte {int(pos[j])}")
        byte = buf[at]
        values[active] |= (byte & 0x7F).astype(np.uint64) << np.uint64(7 * i)
        sizes[active] = i + 1
        active = active[byte >= 0x80]
        if active.size == 0:
            return values, sizes
    raise WireError(f"varint longer than 10 bytes at byte {int(pos[active[0]])}")


def varint_sizes(values: np.ndarray) -> np.ndarray:
    """(M,) int64 number of bytes each non-negative value takes as a varint (1 .. 10)."""
    v = values.astype(np.uint64)
    sizes = np.ones(v.shape, dtype=np.int64)
    for i in range(1, _MAX_VARINT_BYTES):
        sizes += v >= np.uint64(1) << np.uint64(7 * i)
    return sizes


def write_varints(out: np.ndarray, pos: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Write one varint per position into ``out`` (uint8); returns (M,) int64 sizes written."""
    v = values.astype(np.uint64)
    sizes = varint_sizes(v)
    for i in range(int(sizes.max(initial=0))):
        on = sizes > i
        group = (v[on] >> np.uint64(7 * i)) & np.uint64(0x7F)
        more = np.where(sizes[on] > i + 1, np.uint64(0x80), np.uint64(0))
        out[pos[on] + i] = (group | more).astype(np.uint8)
    return sizes


def read_fixed(buf: np.ndarray, pos: np.ndarray, dtype: str) -> np.ndarray:
    """Gather little-endian fixed-width values (``"<f8"`` or ``"<f4"``) starting at each position."""
    width = np.dtype(dtype).itemsize
    raw = np.empty((pos.shape[0], width), dtype=np.uint8)
    for j in range(width):
        raw[:, j] = buf[pos + j]
    return raw.view(dtype).reshape(-1)


def write_fixed(out: np.ndarray, pos: np.ndarray, values: np.ndarray, dtype: str) -> None:
    """Scatter little-endian fixed-width values into ``out`` starting at each position."""
    width = np.dtype(dtype).itemsize
    raw = np.ascontiguousarray(values, dtype=dtype).view(np.uint8).reshape(pos.shape[0], width)
    for j in range(width):
        out[pos + j] = raw[:, j]


def scan_fields(buf: np.ndarray, starts: np.ndarray, ends: np.ndarray, max_fields: int | None = None) -> Fields:
    """Split each message ``buf[starts[m]:ends[m]]`` into its fields.

    One round decodes the next field of every message not yet exhausted, so the cost is about
    (number of fields of the longest message) NumPy passes over the messages; ``max_fields`` bounds
    that number.

    Raises:
        WireError: a key or value is malformed or runs past the end of its message.
        LimitError: a message has more than ``max_fields`` fields.
    """
    rounds: list[tuple[np.ndarray, ...]] = []
    cursor = starts.astype(np.int64).copy()
    ends = ends.astype(np.int64)
    active = np.flatnonzero(cursor < ends)
    while active.size:
        if len(rounds) == max_fields:
            j = int(active[0])
            raise LimitError(
                f"a message of more than {max_fields} fields (at byte {int(starts[j])})", "max_message_fields"
            )
        pos, end = cursor[active], ends[active]
        key, key_size = read_varints(buf, pos, end)
        number = (key >> np.uint64(3)).astype(np.int64)
        wire_type = (key & np.uint64(7)).astype(np.int64)
        value, start, stop = _values(buf, wire_type, pos + key_size, end)
        bad = (stop < 0) | (stop > end) | (number == 0)
        if bad.any():
            j = int(np.argmax(bad))
            if stop[j] < 0:
                what = f"unsupported wire type {int(wire_type[j])}"
            elif number[j] == 0:
                what = "field number 0"
            else:
                what = f"field {int(number[j])} runs past the end of its message"
            raise WireError(f"{what} at byte {int(pos[j])}")
        rounds.append((active, number, wire_type, value, start, stop))
        cursor[active] = stop
        active = active[stop < end]
    if not rounds:
        empty = np.zeros(0, dtype=np.int64)
        return Fields(empty, empty, empty, np.zeros(0, dtype=np.uint64), empty, empty)
    columns = [np.concatenate(c) for c in zip(*rounds)]
    order = np.argsort(columns[0], kind="stable")  # rounds are in position order within a message
    return Fields(*(c[order] for c in columns))


def _values(buf: np.ndarray, wire_type: np.ndarray, start: np.ndarray, end: np.ndarray) -> tuple[np.ndarray, ...]:
    """The values of fields whose keys end at ``start`` (their messages end at ``end``).

    Returns:
        ``(value, start, stop)``: the uint64 value of varints (0 for the others), where each value (for
        length-delimited fields, the payload) starts, and one past its end; ``stop`` is -1 for an
        unsupported wire type and lies beyond ``end`` for a value that runs past its message.
    """
    value = np.zeros(start.size, dtype=np.uint64)
    stop = np.full(start.size, -1, dtype=np.int64)
    is_var = wire_type == VARINT
    if is_var.any():
        value[is_var], size = read_varints(buf, start[is_var], end[is_var])
        stop[is_var] = start[is_var] + size
    stop[wire_type == I64] = start[wire_type == I64] + 8
    stop[wire_type == I32] = start[wire_type == I32] + 4
    is_len = wire_type == LEN
    if is_len.any():
        length, size = read_varints(buf, start[is_len], end[is_len])
        payload = start[is_len] + size
        room = (end[is_len] - payload).astype(np.uint64)
        # a length beyond the room left is reported by the caller; clamp it so the sum cannot overflow
        start[is_len] = payload
        stop[is_len] = payload + np.minimum(length, room + np.uint64(1)).astype(np.int64)
    return value, start, stop


def top_level_spans(
    data: bytes | memoryview, number: int, max_fields: int | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Payload spans of every length-delimited field ``number`` of the outermost message.

    The outermost message is one long run of fields, so it is walked in plain Python (about 1 us a
    field); other fields are skipped.

    Args:
        data: the serialized message.
        number: the field wanted.
        max_fields: the most fields (of any number) the outermost message may have; None: no limit.

    Returns:
        ``(starts, ends)``: (F,) int64 payload offsets, in file order.

    Raises:
        WireError: the data is truncated or malformed.
        LimitError: the message has more than ``max_fields`` fields.
    """
    size = len(data)
    starts: list[int] = []
    ends: list[int] = []
    wanted = (number << 3) | LEN
    pos = 0
    fields = 0
    limit = -1 if max_fields is None else max_fields
    while pos < size:
        if fields == limit:
            raise LimitError(f"more than {max_fields} requests (top-level fields)", "max_requests")
        fields += 1
        key_at = pos
        key = data[pos]
        pos += 1
        if key >= 0x80:
            key, pos = _varint_at(data, key_at)
        wire_type = key & 7
        if key >> 3 == 0:
            raise WireError(f"field number 0 at byte {key_at}")
        if key >> 3 == number and wire_type != LEN:
            raise WireError(f"field {number} at byte {key_at} must have wire type {LEN}; got {wire_type}")
        if wire_type == LEN:
            length = data[pos] if pos < size else 0x80
            if length < 0x80:
                pos += 1
            else:
                length, pos = _varint_at(data, pos)
            stop = pos + length
            if stop > size:
                raise WireError(
                    f"field {key >> 3} at byte {key_at} declares {length} bytes but only {size - pos} remain"
                )
            if key == wanted:
                starts.append(pos)
                ends.append(stop)
            pos = stop
        elif wire_type == VARINT:
            _, pos = _varint_at(data, pos)
        elif wire_type in (I64, I32):
            pos += 8 if wire_type == I64 else 4
            if pos > size:
                raise WireError(f"field {key >> 3} at byte {key_at} runs past the end of the file")
        else:
            raise WireError(f"unsupported wire type {wire_type} at byte {key_at}")
    return np.asarray(starts, dtype=np.int64), np.asarray(ends, dtype=np.int64)


def _varint_at(data: bytes | memoryview, at: int) -> tuple[int, int]:
    """The varint starting at byte ``at`` of ``data`` and the offset after it, in plain Python."""
    size = len(data)
    result = shift = 0
    while True:
        if at >= size:
            raise WireError(f"truncated varint at byte {at}")
        byte = data[at]
        result |= (byte & 0x7F) << shift
        at += 1
        if byte < 0x80:
            return result, at
        shift += 7
        if shift >= 7 * _MAX_VARINT_BYTES:
            raise WireError(f"varint longer than 10 bytes before byte {at}")
