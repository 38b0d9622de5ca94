"""Hand-built protobuf wire bytes for the format tests."""

from __future__ import annotations


def varint(value: int) -> bytes:
    """The base-128 varint encoding of a non-negative ``value``."""
    out = bytearray()
    while value >= 0x80:
        out.append(value & 0x7F | 0x80)
        value >>= 7
    out.append(value)
    return bytes(out)


def length_delimited(number: int, payload: bytes) -> bytes:
    """Field ``number`` of wire type 2 (bytes, string or sub-message) holding ``payload``."""
    return varint(number << 3 | 2) + varint(len(payload)) + payload
