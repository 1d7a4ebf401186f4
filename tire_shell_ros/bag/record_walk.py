"""
The walk over a chunk's records, compiled: where the records of one or two kinds start.

A chunk without a trusted message index (a file whose writer was killed, a damaged index) is
read by walking its records one by one, each ``opcode (u8) | length (u64) | body``. A chunk
may declare up to ``limits.MAX_CHUNK_BYTES`` and hold nothing but 9-byte empty records: 256
MiB of them, 30 million, took a Python loop about 11 s, from a 250 kB zstd frame (and once
more for the count). Compiled (numba, as the lookup table's kernels and ``cdr_scan``) the walk
takes 0.2 s for those 256 MiB, and only the positions asked for come back to Python. Without
numba a struct loop walks (the former speed).
"""

import os
import struct

import numpy as np

_RECORD_HEAD = struct.Struct('<BQ')

try:  # pragma: no cover - exercised by whichever environment runs the tests
    if os.environ.get('TIRE_SHELL_NO_NUMBA'):
        raise ImportError('disabled by TIRE_SHELL_NO_NUMBA')
    import numba
    _compiled = numba.njit(cache=True, nogil=True)
    COMPILED = True
except ImportError:  # pragma: no cover - the struct loop below walks instead
    def _compiled(function):
        return function
    COMPILED = False


@_compiled
def _walk(buf, opcode_a, opcode_b, min_length_a, out):
    """
    Count (``out`` empty) or list (``out`` long enough) the records of two opcodes.

    Returns (how many, offset of the first ``opcode_a`` record shorter than ``min_length_a``
    or -1). Stops at the first record that does not fit (a torn end).
    """
    size = buf.shape[0]
    pos = 0
    count = 0
    while pos + 9 <= size:
        opcode = buf[pos]
        length = np.uint64(0)
        for k in range(8):
            length |= np.uint64(buf[pos + 1 + k]) << np.uint64(8 * k)
        if length > np.uint64(size - pos - 9):
            break
        if opcode == opcode_a or opcode == opcode_b:
            if opcode == opcode_a and length < np.uint64(min_length_a):
                return count, pos
            if out.shape[0]:
                out[count] = pos
            count += 1
        pos += 9 + np.int64(length)
    return count, -1


def record_offsets(records, opcode_a, opcode_b=-1, min_length_a=0):
    """
    Return the offsets of the complete records of ``opcode_a`` or ``opcode_b`` in ``records``.

    Parameters
    ----------
    records : bytes
        A chunk's records, uncompressed.
    opcode_a, opcode_b : int
        The kinds wanted (``opcode_b`` -1: one kind).
    min_length_a : int
        Shortest body an ``opcode_a`` record may have [bytes].

    Returns
    -------
    offsets : ndarray of int64
        Where each wanted record starts, in file order, up to the first record that does not
        fit.
    short_at : int
        Offset of the first ``opcode_a`` record shorter than ``min_length_a`` (the offsets then
        stop before it), or -1.

    """
    if not COMPILED:
        return _walk_python(records, opcode_a, opcode_b, min_length_a)
    buf = np.frombuffer(records, dtype=np.uint8)
    count, short_at = _walk(buf, opcode_a, opcode_b, min_length_a, np.zeros(0, dtype=np.int64))
    out = np.empty(count, dtype=np.int64)
    if count:
        _walk(buf, opcode_a, opcode_b, min_length_a, out)
    return out, int(short_at)


def _walk_python(records, opcode_a, opcode_b, min_length_a):
    """:func:`record_offsets` without numba: the same walk, a struct loop."""
    found = []
    pos, size = 0, len(records)
    unpack = _RECORD_HEAD.unpack_from
    while pos + 9 <= size:
        opcode, length = unpack(records, pos)
        if length > size - pos - 9:
            break
        if opcode == opcode_a or opcode == opcode_b:
            if opcode == opcode_a and length < min_length_a:
                return np.asarray(found, dtype=np.int64), pos
            found.append(pos)
        pos += 9 + length
    return np.asarray(found, dtype=np.int64), -1
