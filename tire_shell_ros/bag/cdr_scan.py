"""
The compiled scan of one sensor_msgs/JointState in little-endian CDR: the node's fast path.

``bag.cdr`` holds the package's CDR readers; this module is its compiled part (numba, as the
lookup table's kernels; without numba the same code runs as Python). A JointState can list any
number of joints, and the wheel's joint has to be found, or found absent, in every message at
the input's rate: a Python walk over 100 000 names costs 20-30 ms, rclpy's deserialization as
much and up to 100 MB of objects; this scan takes about 0.5 ms for 100 000 names (1.5 µs for
four) and allocates nothing.

It reads the layout ``bag.cdr`` documents, checks every length against the message's size
(a hostile message can declare anything), and says which of four things the message is:
the joint's velocity, a well-formed message without it, a malformed message (and at which
byte), or another encoding (big endian, XCDR2: left to the validating path).
"""

import os

import numpy as np

try:  # pragma: no cover - exercised by whichever environment runs the tests
    if os.environ.get('TIRE_SHELL_NO_NUMBA'):
        raise ImportError('disabled by TIRE_SHELL_NO_NUMBA')
    import numba
    _compiled = numba.njit(cache=True, nogil=True)
except ImportError:  # pragma: no cover - the same scan in Python, slower
    def _compiled(function):
        return function

FOUND = 0          # (sec, nanosec, velocity) are the joint's
ABSENT = 1         # well formed; no such joint, or no velocity entry for it
MALFORMED = 2      # truncated or a length that does not fit; ``at`` is the byte
OTHER_ENCODING = 3  # not plain little-endian CDR


@_compiled
def _u32(buf, pos):
    return (np.uint32(buf[pos]) | (np.uint32(buf[pos + 1]) << 8)
            | (np.uint32(buf[pos + 2]) << 16) | (np.uint32(buf[pos + 3]) << 24))


@_compiled
def _scan(buf, joint):
    """Return (status, sec, nanosec, velocity index or -1, velocity offset, at, name count)."""
    size = buf.shape[0]
    if size < 4 or buf[0] != 0 or buf[1] != 1:
        return OTHER_ENCODING, 0, 0, -1, 0, 0, 0
    if size < 16:
        return MALFORMED, 0, 0, -1, 0, size, 0
    sec = np.int64(np.int32(_u32(buf, 4)))
    nanosec = np.int64(_u32(buf, 8))
    pos = 16 + np.int64(_u32(buf, 12))               # frame_id: length, bytes
    if pos > size:
        return MALFORMED, sec, nanosec, -1, 0, 12, 0
    pos += (-(pos - 4)) % 4
    if pos + 4 > size:
        return MALFORMED, sec, nanosec, -1, 0, pos, 0
    count = np.int64(_u32(buf, pos))
    pos += 4
    # Each name takes at least 5 bytes: a count that cannot fit is a lie, not a loop to run.
    if count * 5 > size - pos:
        return MALFORMED, sec, nanosec, -1, 0, pos - 4, count
    wanted = joint.shape[0] + 1
    index = -1
    for i in range(count):
        pos += (-(pos - 4)) % 4
        if pos + 4 > size:
            return MALFORMED, sec, nanosec, -1, 0, pos, count
        length = np.int64(_u32(buf, pos))
        pos += 4
        if length > size - pos:
            return MALFORMED, sec, nanosec, -1, 0, pos - 4, count
        if index < 0 and length == wanted:
            same = buf[pos + wanted - 1] == 0
            k = 0
            while same and k < wanted - 1:
                same = buf[pos + k] == joint[k]
                k += 1
            if same:
                index = i
        pos += length
    velocity_at = 0
    velocity_n = 0
    for field in range(3):                             # position, velocity, effort
        pos += (-(pos - 4)) % 4
        if pos + 4 > size:
            return MALFORMED, sec, nanosec, -1, 0, pos, count
        n = np.int64(_u32(buf, pos))
        pos += 4
        if n:
            pos += (-(pos - 4)) % 8
        if n > (size - pos) // 8:
            return MALFORMED, sec, nanosec, -1, 0, pos - 4, count
        if field == 1:
            velocity_at = pos
            velocity_n = n
        pos += 8 * n
    # Bytes after the last field are not an error: rclpy's serializer leaves up to 12 there.
    if index < 0 or index >= velocity_n:
        return ABSENT, sec, nanosec, -1, 0, 0, count
    return FOUND, sec, nanosec, index, velocity_at + 8 * index, 0, count


def scan_joint_state(data, joint):
    """
    Scan one JointState for ``joint``'s velocity.

    Parameters
    ----------
    data : bytes
        The serialized message.
    joint : bytes
        The joint's name, UTF-8 encoded.

    Returns
    -------
    tuple
        ``(status, sec, nanosec, velocity [rad/s] or NaN, at)``: ``status`` is FOUND, ABSENT,
        MALFORMED (``at``: the byte where the message stops making sense) or OTHER_ENCODING.

    """
    buf = np.frombuffer(data, dtype=np.uint8)
    status, sec, nanosec, _index, offset, at, _count = _scan(
        buf, np.frombuffer(joint, dtype=np.uint8))
    if status != FOUND:
        return int(status), int(sec), int(nanosec), float('nan'), int(at)
    return FOUND, int(sec), int(nanosec), float(buf[offset:offset + 8].view('<f8')[0]), 0


def first_names(data, limit=8):
    """Return up to ``limit`` joint names of a well-formed little-endian JointState (for texts)."""
    size = len(data)
    pos = 16 + int.from_bytes(data[12:16], 'little')
    pos += -(pos - 4) % 4
    count = int.from_bytes(data[pos:pos + 4], 'little')
    pos += 4
    names = []
    for _ in range(min(count, limit)):
        pos += -(pos - 4) % 4
        length = int.from_bytes(data[pos:pos + 4], 'little')
        pos += 4
        if length > size - pos:
            break
        names.append(bytes(data[pos:pos + max(length - 1, 0)]).decode('utf-8', 'replace'))
        pos += length
    return names
