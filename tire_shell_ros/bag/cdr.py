"""
CDR of the input messages the tire tools read: std_msgs/Float64 and sensor_msgs/JointState.

One module for the live node and for bags, two paths side by side:

- fast, one message (:func:`read_float64`, :func:`read_joint_velocity`, and
  ``cdr_scan.scan_joint_state``, the compiled scan behind the latter): what the node calls
  per received message. rclpy turns a message into a Python object field by field, which
  costs more than everything else the node does per message (about 40 µs for a JointState and
  a Float64, against about 3 µs to read the two values out of the bytes). These readers take
  only little-endian plain CDR; the scan also tells a well-formed message without the joint
  from a malformed one (and where it breaks), and the node deserializes with rclpy only what
  is in another encoding (big endian).
- validating, many messages (:func:`decode_float64`, :func:`decode_joint_velocity`): what
  offline processing calls on a bag's topic. Either endianness; a malformed message raises
  :class:`~tire_shell_ros.bag.errors.BagFormatError` naming the message, or with
  ``strict=False`` is marked in a ``valid`` mask (NaN value): ``tire-shell process`` follows
  the node, for which a malformed message is the sender's fault (condition
  ``malformed_input``: no output from it, cleared by the next good message). A JointState is
  malformed where the node's scan finds it so (little endian goes through that same scan).

Layout (plain CDR, XCDR1; alignment counted from the end of the 4-byte encapsulation header,
``00 01 00 00`` little endian, ``00 00 00 00`` big endian): std_msgs/Float64 is the header and
one float64, 12 bytes in all; sensor_msgs/JointState is the std_msgs/Header (int32 sec, uint32
nanosec, string frame_id), then ``name`` (uint32 count, then per string uint32 length incl. the
NUL, the bytes, aligned to 4) and ``position``, ``velocity``, ``effort`` (uint32 count, then the
float64s aligned to 8 when there are any).
"""

import struct

import numpy as np

from tire_shell_ros.bag import cdr_scan
from tire_shell_ros.bag.errors import BagFormatError
from tire_shell_ros.quoting import quote

CDR_LE = b'\x00\x01\x00\x00'
CDR_BE = b'\x00\x00\x00\x00'
_FLOAT64_DTYPE = np.dtype([('header', 'V4'), ('data', '<f8')])
_F64 = struct.Struct('<d')


def encode_float64(values):
    """
    Serialize values as std_msgs/Float64 CDR messages.

    Parameters
    ----------
    values : array_like of float
        One value per message.

    Returns
    -------
    list of bytes
        12-byte little-endian CDR messages.

    """
    values = np.asarray(values, dtype=np.float64).ravel()
    packed = np.empty(len(values), dtype=_FLOAT64_DTYPE)
    packed['header'] = np.void(CDR_LE)
    packed['data'] = values
    raw = packed.tobytes()
    return [raw[i:i + 12] for i in range(0, len(raw), 12)]


# -- fast path: one message, little-endian plain CDR, None for anything else ----------------------

def read_float64(data):
    """Return the value of a std_msgs/Float64 in little-endian CDR, or None for anything else."""
    if len(data) >= 12 and data[0] == 0 and data[1] == 1:
        return _F64.unpack_from(data, 4)[0]
    return None


def read_joint_velocity(data, joint):
    """
    Read the header stamp and one joint's velocity from a sensor_msgs/JointState.

    Parameters
    ----------
    data : bytes
        The serialized message.
    joint : bytes
        The joint's name, UTF-8 encoded.

    Returns
    -------
    tuple of (int, int, float) or None
        ``(sec, nanosec, velocity)`` for the first entry of ``name`` equal to ``joint``; None
        when the message is not a well-formed little-endian CDR JointState, has no such joint
        or no velocity for it.

    """
    status, sec, nanosec, velocity, _at = cdr_scan.scan_joint_state(data, joint)
    return (sec, nanosec, velocity) if status == cdr_scan.FOUND else None


# -- validating path: many messages, either endianness, errors name the message -------------------

def _float64_valid(data):
    """Tell whether one message is a std_msgs/Float64 the node reads: plain CDR, >= 12 bytes."""
    return len(data) >= 12 and data[0] == 0 and data[1] in (0, 1)


def decode_float64(datas, where='messages', strict=True):
    """
    Decode std_msgs/Float64 CDR messages into a float64 array.

    Parameters
    ----------
    datas : sequence of bytes
        Serialized messages (e.g. from :meth:`BagReader.read_topic`).
    where : str
        Named in the error message (e.g. the bag and topic).
    strict : bool
        Raise on a malformed message (default); with False, return a mask instead (the node's
        rule: a malformed message is the sender's fault and gives no output).

    Returns
    -------
    values : ndarray of float
        One value per message; NaN where a message is malformed (``strict=False``).
    valid : ndarray of bool
        Only with ``strict=False``: whether each message is a Float64 (plain CDR, either
        endianness, at least 12 bytes).

    Raises
    ------
    BagFormatError
        With ``strict``, if a message is not a Float64 CDR message.

    """
    count = len(datas)
    joined = b''.join(datas)
    if len(joined) == 12 * count:
        # The common case, vectorized: every message 12 bytes, little endian.
        heads = np.frombuffer(joined, dtype=np.uint8).reshape(count, 12)[:, :2]
        if bool(np.all((heads[:, 0] == 0) & (heads[:, 1] == 1))):
            values = np.frombuffer(joined, dtype=_FLOAT64_DTYPE)['data'].copy()
            return values if strict else (values, np.ones(count, dtype=bool))
    values = np.full(count, np.nan)
    valid = np.zeros(count, dtype=bool)
    for i, data in enumerate(datas):
        if not _float64_valid(data):
            if strict:
                raise BagFormatError(f'{where}: message {i} is not a std_msgs/Float64: '
                                     f'{float64_problem(data)}')
            continue
        valid[i] = True
        values[i] = struct.unpack_from('<d' if data[1] == 1 else '>d', data, 4)[0]
    return values if strict else (values, valid)


def header_problem(data):
    """Say what is wrong with a message's CDR encapsulation header, or None if nothing."""
    if len(data) < 4 or data[0] != 0 or data[1] not in (0, 1):
        return f'not plain CDR (encapsulation header {quote(bytes(data[:4]))})'
    return None


def float64_problem(data):
    """Say why ``data`` is not a std_msgs/Float64 (for error and condition texts)."""
    return header_problem(data) or f'{len(data)} bytes, a Float64 needs 12'


def _joint_velocity_big_endian(data, joint):
    """(stamp [ns] or 0, velocity or NaN, found) of a big-endian JointState; ValueError if bad."""
    body = memoryview(data)[4:]
    pos = 0

    def align(n):
        nonlocal pos
        pos += -pos % n

    def take(fmt, size):
        nonlocal pos
        if pos + size > len(body):
            raise ValueError(f'truncated at byte {pos + 4} of {len(data)}')
        value = struct.unpack_from('>' + fmt, body, pos)
        pos += size
        return value

    def advance(n):
        nonlocal pos
        pos += n

    def string():
        align(4)
        (length,) = take('I', 4)
        if pos + length > len(body):
            raise ValueError(f'string of {length} bytes runs past the end ({len(data)} bytes)')
        raw = bytes(body[pos:pos + length]).rstrip(b'\x00')
        advance(length)
        return raw.decode('utf-8', errors='replace')

    sec, nanosec = take('iI', 8)               # std_msgs/Header stamp
    string()                                   # frame_id
    align(4)
    (count,) = take('I', 4)                    # name: sequence<string>
    if count * 5 > len(body) - pos:            # each name takes at least 5 bytes
        raise ValueError(f'{count} joint names cannot fit in {len(data)} bytes')
    names = [string() for _ in range(count)]
    sequences = []
    for field in ('position', 'velocity', 'effort'):    # sequence<double> each
        align(4)
        (n,) = take('I', 4)
        if n:
            align(8)
            if pos + 8 * n > len(body):
                raise ValueError(f'{field} of {n} doubles runs past the end')
        sequences.append((pos, n))
        advance(8 * n)
    stamp = sec * 1_000_000_000 + nanosec
    try:
        index = names.index(joint)
    except ValueError:
        return stamp, float('nan'), False
    start, n = sequences[1]
    if index >= n:
        return stamp, float('nan'), False
    return stamp, struct.unpack_from('>d', body, start + 8 * index)[0], True


def _joint_velocity(data, joint, key):
    """
    Read one JointState: (stamp [ns] or 0, velocity or NaN, found), as the node reads it.

    Little endian goes through the node's own scan (``cdr_scan``), so a message is malformed
    offline exactly where it is live; big endian, which the node hands to rclpy, through a
    reader of the same rules.

    Raises
    ------
    ValueError
        Saying what is wrong, if the message is not a well-formed JointState.

    """
    status, sec, nanosec, velocity, at = cdr_scan.scan_joint_state(data, key)
    if status == cdr_scan.FOUND:
        return sec * 1_000_000_000 + nanosec, velocity, True
    if status == cdr_scan.ABSENT:
        return sec * 1_000_000_000 + nanosec, float('nan'), False
    if status == cdr_scan.MALFORMED:
        raise ValueError(f'{len(data)} bytes, a length at byte {at} runs past the end')
    if len(data) < 4 or data[0] != 0 or data[1] != 0:
        raise ValueError(f'not plain CDR (encapsulation header {quote(bytes(data[:4]))})')
    return _joint_velocity_big_endian(data, joint)


def decode_joint_velocity(datas, joint, where='messages', strict=True):
    """
    Decode sensor_msgs/JointState CDR messages: header stamps and one joint's velocity.

    Parameters
    ----------
    datas : sequence of bytes
        Serialized messages.
    joint : str
        Joint whose ``velocity`` entry to take (by its index in ``name``, as the node does).
    where : str
        Named in the error message.
    strict : bool
        Raise on a malformed message (default); with False, return a mask instead.

    Returns
    -------
    stamps_ns : ndarray of int64
        ``header.stamp`` [ns]; 0 where the stamp is zero (not set) or the message malformed.
    velocity : ndarray of float
        The joint's velocity [rad/s]; NaN where the message has no velocity for it.
    found : ndarray of bool
        Whether the message had a velocity for the joint.
    valid : ndarray of bool
        Only with ``strict=False``: whether each message is a well-formed JointState.

    Raises
    ------
    BagFormatError
        With ``strict``, if a message is not a well-formed little- or big-endian CDR
        JointState.

    """
    count = len(datas)
    key = joint.encode('utf-8')
    stamps = np.zeros(count, dtype=np.int64)
    velocity = np.full(count, np.nan)
    found = np.zeros(count, dtype=bool)
    valid = np.ones(count, dtype=bool)
    for i, data in enumerate(datas):
        try:
            stamps[i], velocity[i], found[i] = _joint_velocity(data, joint, key)
        except (ValueError, struct.error, OverflowError) as exc:
            if strict:
                raise BagFormatError(f'{where}: message {i} is not a sensor_msgs/JointState: '
                                     f'{exc}') from None
            valid[i] = False
    return (stamps, velocity, found) if strict else (stamps, velocity, found, valid)
