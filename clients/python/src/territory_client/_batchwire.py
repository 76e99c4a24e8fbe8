"""The hot path of the ``PlayBatch`` stream, straight between wire bytes and NumPy.

A batch step carries one action per match and comes back as ten columns of one number
per match. Protobuf's Python objects would cost a Python object per number on the way
in and out; here a ``step`` request is written from the action array's bytes, and an
``observations`` reply is read column by column with :func:`numpy.frombuffer` (packed
varints decoded with a few array operations). Anything else (``opened``, ``error``,
``closed``, a reply with ``errors``, a column written unpacked) returns None, and the
caller parses that message with protobuf.
"""

from __future__ import annotations

from typing import Any, Optional

import numpy as np

from ._pb import territory_pb2 as pb
from .types import BatchObservations

__all__ = ["decode_observations", "encode_step", "packed_varints"]

# BatchObservations' fields: number -> (name, kind); kind "v" varint, "d" double, "b" bool.
_COLUMNS = {
    1: ("entry", "v"),
    2: ("state_id", "v"),
    3: ("episode", "v"),
    4: ("step", "v"),
    5: ("reward", "d"),
    6: ("terminated", "b"),
    7: ("truncated", "b"),
    8: ("outcome", "v"),
    9: ("distance", "v"),
    10: ("opponent_action", "v"),
}
_U64 = np.uint64
_SHIFTS = (np.arange(10, dtype=np.uint64) * _U64(7)).astype(np.uint64)
# The columns other than `reward`: (field, name, the dtype of one-byte values).
_INTEGER_COLUMNS = tuple(
    (field, name, bool if kind == "b" else np.int64)
    for field, (name, kind) in _COLUMNS.items()
    if kind != "d"
)
# Up to this many matches, multi-byte columns are converted from protobuf's parse.
_SMALL = 256
_EMPTY = BatchObservations(
    **{
        name: np.zeros(0, dtype=np.float64 if k == "d" else bool if k == "b" else np.int64)
        for name, k in _COLUMNS.values()
    }
)


def _varint(data: bytes, pos: int) -> tuple[int, int]:
    """One varint at ``pos``: (value, position after it)."""
    b = data[pos]
    if b < 0x80:
        return b, pos + 1
    value, shift = b & 0x7F, 7
    pos += 1
    while True:
        b = data[pos]
        pos += 1
        value |= (b & 0x7F) << shift
        if b < 0x80:
            return value, pos
        shift += 7
        if shift > 63:
            raise ValueError("varint too long")


def _uvarint_bytes(value: int) -> bytes:
    out = bytearray()
    while value >= 0x80:
        out.append((value & 0x7F) | 0x80)
        value >>= 7
    out.append(value)
    return bytes(out)


def packed_varints(raw: np.ndarray, count: Optional[int] = None) -> Optional[np.ndarray]:
    """The values of a run of packed varints (uint8 bytes) as int64; None when the run
    does not end on a whole varint, holds one longer than 10 bytes, or (with ``count``)
    holds another number of them."""
    size = raw.size
    if count is not None and size == count:
        return raw.astype(np.int64)  # ``count`` varints in ``count`` bytes: one byte each
    if size == 0:
        return np.zeros(0, dtype=np.int64) if not count else None
    ends = np.flatnonzero(raw < 0x80)
    if ends.size == 0 or ends[-1] != size - 1 or (count is not None and ends.size != count):
        return None
    if ends.size == size:
        return raw.astype(np.int64)
    starts = np.empty_like(ends)
    starts[0] = 0
    starts[1:] = ends[:-1] + 1
    if ends.size * 2 >= size and (ends - starts).max() == 1:
        # At most two bytes each (a state id of a grid up to 11x11): the last byte is
        # the high part, a first one of two the low part.
        values = raw[ends].astype(np.int64)
        two = np.flatnonzero(ends != starts)
        values[two] = (values[two] << 7) | (raw[starts[two]] & 0x7F)
        return values
    group = np.repeat(np.arange(ends.size), ends - starts + 1)
    pos = np.arange(size) - starts[group]
    if pos.max() > 9:
        return None
    vals = (raw & 0x7F).astype(np.uint64) << _SHIFTS[pos]
    return np.add.reduceat(vals, starts).astype(np.int64)


def decode_observations(data: bytes) -> Optional[tuple[Optional[int], BatchObservations]]:
    """A serialised ``PlayBatchResponse`` that is ``observations`` without ``errors``:
    ``(seq, observations)``. None for any other response (parse it with protobuf)."""
    try:
        return _decode(data)
    except (IndexError, ValueError):
        return None


def _decode(data: bytes) -> Optional[tuple[Optional[int], BatchObservations]]:
    end = len(data)
    pos = 0
    seq: Optional[int] = None
    span: Optional[tuple[int, int]] = None
    while pos < end:
        tag, pos = _varint(data, pos)
        if tag == 0x1A:  # field 3 (observations), length-delimited
            n, pos = _varint(data, pos)
            span = (pos, pos + n)
            pos += n
        elif tag == 0x08:  # field 1 (seq), varint
            seq, pos = _varint(data, pos)
        else:
            return None  # opened, error, closed, or a field this decoder does not know
    if span is None or pos != end:
        return None
    pos, end = span
    # Where each column's packed run lies.
    runs: dict[int, tuple[int, int]] = {}
    while pos < end:
        tag = data[pos]
        field = tag >> 3
        if tag & 7 != 2 or field not in _COLUMNS or field in runs:
            return None  # errors, an unpacked or split column, an unknown field
        n, pos = _varint(data, pos + 1)
        runs[field] = (pos, n)
        pos += n
    if pos != end:
        return None
    if len(runs) != len(_COLUMNS):
        if runs:
            return None  # a missing column: protobuf and the checks say what is wrong
        return seq, _EMPTY
    offset, length = runs[5]
    if length % 8:
        return None
    count = length // 8
    small = count <= _SMALL
    parsed: Any = None
    whole = np.frombuffer(data, np.uint8)  # the columns are views of it, then copies
    columns: dict[str, np.ndarray] = {
        "reward": np.frombuffer(data, "<f8", count, offset).astype(np.float64)
    }
    for field, name, kind in _INTEGER_COLUMNS:
        offset, length = runs[field]
        if length == count:
            # One byte each: a bool, or a varint below 128.
            columns[name] = whole[offset : offset + length].astype(kind)
        elif kind is bool:
            return None
        elif small:
            # Multi-byte varints in a small batch: protobuf's parser and a conversion of
            # the few numbers cost less than NumPy's array operations would.
            if parsed is None:
                parsed = pb.BatchObservations.FromString(data[span[0] : span[1]])
            column = getattr(parsed, name)
            if len(column) != count:
                return None
            columns[name] = np.fromiter(column, np.int64, count)
        else:
            values = packed_varints(whole[offset : offset + length], count)
            if values is None:
                return None
            columns[name] = values
    return seq, BatchObservations(**columns)


_STEP_TAG = b"\x22"  # PlayBatchRequest.step: field 4, length-delimited
_ACTIONS_TAG = b"\x0a"  # Step.actions: field 1, packed


def encode_step(actions: np.ndarray) -> Optional[bytes]:
    """A serialised ``PlayBatchRequest{step{actions}}`` of non-negative action indices;
    None when one is 128 or more (protobuf writes that one)."""
    if actions.size and actions.max() >= 0x80:
        return None
    packed = actions.astype(np.uint8).tobytes()
    inner = _ACTIONS_TAG + _uvarint_bytes(len(packed)) + packed if packed else b""
    return _STEP_TAG + _uvarint_bytes(len(inner)) + inner


def encode_small_step(actions: np.ndarray) -> Optional[bytes]:
    """:func:`encode_step` of a 1-D int64 array whose indices all lie in 0..127, in one
    comparison; None for any other array (it takes the full checks)."""
    if actions.ndim != 1 or not actions.size:
        return None
    if actions.view(np.uint64).max() >= 0x80:  # a negative index reads as a large one
        return None
    n = actions.size
    prefix = _PREFIXES.get(n)
    if prefix is None:
        inner = len(_ACTIONS_TAG) + len(_uvarint_bytes(n)) + n
        prefix = _STEP_TAG + _uvarint_bytes(inner) + _ACTIONS_TAG + _uvarint_bytes(n)
        _PREFIXES[n] = prefix
    return prefix + actions.astype(np.uint8).tobytes()


# The bytes before the actions of a step of n actions, by n.
_PREFIXES: dict[int, bytes] = {}
