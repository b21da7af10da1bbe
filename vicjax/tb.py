"""A minimal TensorBoard event-file writer (scalars only), with no TensorFlow dependency.

Owns the on-disk format: TFRecord framing (length, masked CRC-32C of the length, payload,
masked CRC-32C of the payload) around `Event` protocol buffers, each holding a wall time, a
step and a `Summary` of (tag, simple_value) pairs, after a first `file_version` event. Written
by hand because the format is small and stable, and a logging dependency that pulls in a deep
learning framework has no place in vicjax's core.
"""

from __future__ import annotations

import socket
import struct
import time
from pathlib import Path


def _crc32c_table() -> list[int]:
    table = []
    for i in range(256):
        c = i
        for _ in range(8):
            c = (c >> 1) ^ 0x82F63B78 if c & 1 else c >> 1
        table.append(c)
    return table


_TABLE = _crc32c_table()


def crc32c(data: bytes) -> int:
    c = 0xFFFFFFFF
    for b in data:
        c = _TABLE[(c ^ b) & 0xFF] ^ (c >> 8)
    return c ^ 0xFFFFFFFF


def masked_crc(data: bytes) -> int:
    c = crc32c(data)
    return (((c >> 15) | (c << 17)) + 0xA282EAD8) & 0xFFFFFFFF


def _varint(n: int) -> bytes:
    out = bytearray()
    while True:
        b = n & 0x7F
        n >>= 7
        if n:
            out.append(b | 0x80)
        else:
            out.append(b)
            return bytes(out)


def _field(num: int, wire: int) -> bytes:
    return _varint((num << 3) | wire)


def _bytes_field(num: int, payload: bytes) -> bytes:
    return _field(num, 2) + _varint(len(payload)) + payload


def _event(wall_time: float, step: int, body: bytes) -> bytes:
    return _field(1, 1) + struct.pack("<d", wall_time) + _field(2, 0) + _varint(step) + body


def _summary(scalars: dict[str, float]) -> bytes:
    values = b""
    for tag, v in scalars.items():
        value = _bytes_field(1, tag.encode()) + _field(2, 5) + struct.pack("<f", float(v))
        values += _bytes_field(1, value)
    return _bytes_field(5, values)


def record(payload: bytes) -> bytes:
    header = struct.pack("<Q", len(payload))
    return (
        header
        + struct.pack("<I", masked_crc(header))
        + payload
        + struct.pack("<I", masked_crc(payload))
    )


class SummaryWriter:
    """Appends scalar summaries to one events file in `logdir`; flushes every write."""

    def __init__(self, logdir: str | Path):
        logdir = Path(logdir)
        logdir.mkdir(parents=True, exist_ok=True)
        now = time.time()
        name = f"events.out.tfevents.{int(now)}.{socket.gethostname()}.vicjax"
        self.path = logdir / name
        with open(self.path, "ab") as f:
            f.write(record(_event(now, 0, _bytes_field(3, b"brain.Event:2"))))

    def scalars(self, step: int, values: dict[str, float]) -> None:
        with open(self.path, "ab") as f:
            f.write(record(_event(time.time(), int(step), _summary(values))))


def read_scalars(path: str | Path) -> list[tuple[int, dict[str, float]]]:
    """Reads back (step, {tag: value}) of a file written by SummaryWriter, checking every CRC."""
    data = Path(path).read_bytes()
    out, i = [], 0
    while i < len(data):
        (n,) = struct.unpack_from("<Q", data, i)
        if struct.unpack_from("<I", data, i + 8)[0] != masked_crc(data[i : i + 8]):
            raise ValueError(f"{path}: corrupt record length at byte {i}")
        payload = data[i + 12 : i + 12 + n]
        if struct.unpack_from("<I", data, i + 12 + n)[0] != masked_crc(payload):
            raise ValueError(f"{path}: corrupt record at byte {i}")
        i += 16 + n
        step, scalars = _parse_event(payload)
        if scalars:
            out.append((step, scalars))
    return out


def _read_varint(b: bytes, i: int) -> tuple[int, int]:
    n = shift = 0
    while True:
        c = b[i]
        i += 1
        n |= (c & 0x7F) << shift
        shift += 7
        if not c & 0x80:
            return n, i


def _parse_fields(b: bytes):
    i = 0
    while i < len(b):
        key, i = _read_varint(b, i)
        num, wire = key >> 3, key & 7
        if wire == 0:
            v, i = _read_varint(b, i)
        elif wire == 1:
            v, i = b[i : i + 8], i + 8
        elif wire == 5:
            v, i = b[i : i + 4], i + 4
        else:
            n, i = _read_varint(b, i)
            v, i = b[i : i + n], i + n
        yield num, v


def _parse_event(payload: bytes) -> tuple[int, dict[str, float]]:
    step, scalars = 0, {}
    for num, v in _parse_fields(payload):
        if num == 2:
            step = v
        elif num == 5:
            for _, value in _parse_fields(v):
                tag, val = None, None
                for vn, vv in _parse_fields(value):
                    if vn == 1:
                        tag = vv.decode()
                    elif vn == 2:
                        val = struct.unpack("<f", vv)[0]
                if tag is not None:
                    scalars[tag] = val
    return step, scalars
