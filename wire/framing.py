"""MAVLink 1/2 frames in a UDP datagram, by their length fields (nothing is checked beyond them)."""

from __future__ import annotations

from collections.abc import Iterator

MAGIC_V1 = 0xFE
MAGIC_V2 = 0xFD
IFLAG_SIGNED = 0x01  # MAVLink 2 incompatibility flag: the frame carries a 13-byte signature
SIGNATURE_LEN = 13


def split_frames(data: bytes) -> Iterator[bytes | None]:
    """Cut one datagram into frames; ``None`` for each stretch of bytes that is not a frame (garbage
    between frames, a truncated tail)."""
    i, n = 0, len(data)
    while i < n:
        if data[i] not in (MAGIC_V1, MAGIC_V2):
            nxt = [j for j in (data.find(b"\xfd", i + 1), data.find(b"\xfe", i + 1)) if j >= 0]
            yield None
            i = min(nxt) if nxt else n
            continue
        if i + 3 > n:
            yield None
            return
        if data[i] == MAGIC_V2:
            length = 12 + data[i + 1] + (SIGNATURE_LEN if data[i + 2] & IFLAG_SIGNED else 0)
        else:
            length = 8 + data[i + 1]
        if i + length > n:
            yield None
            return
        yield data[i : i + length]
        i += length


def message_id(frame: bytes) -> int | None:
    """The message id of a whole frame (MAVLink 1 or 2), or None."""
    if len(frame) >= 10 and frame[0] == MAGIC_V2:
        return int.from_bytes(frame[7:10], "little")
    if len(frame) >= 6 and frame[0] == MAGIC_V1:
        return frame[5]
    return None
