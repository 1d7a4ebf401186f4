"""
CDR for the input messages the tire tools read: std_msgs/Float64 and sensor_msgs/JointState.

Float64 decodes vectorized; JointState message by message (variable length), keeping the
header stamp and one joint's velocity.

A CDR message starts with a 4-byte encapsulation header: ``00 01 00 00`` little endian (what
every ROS 2 RMW here emits), ``00 00 00 00`` big endian. std_msgs/Float64 is that header plus one
float64, 12 bytes in all.
"""

import struct

import numpy as np

from tire_shell_ros.bag.errors import BagFormatError

CDR_LE = b'\x00\x01\x00\x00'
CDR_BE = b'\x00\x00\x00\x00'
_FLOAT64_DTYPE = np.dtype([('header', 'V4'), ('data', '<f8')])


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


def decode_float64(datas, where='messages'):
    """
    Decode std_msgs/Float64 CDR messages into a float64 array.

    Parameters
    ----------
    datas : sequence of bytes
        Serialized messages (e.g. from :meth:`BagReader.read_topic`).
    where : str
        Named in the error message (e.g. the bag and topic).

    Raises
    ------
    BagFormatError
        If a message is not a 12-byte Float64 CDR message.

    """
    count = len(datas)
    if count == 0:
        return np.zeros(0)
    joined = b''.join(datas)
    headers_ok = len(joined) == 12 * count and bool(np.all(
        np.frombuffer(joined, dtype=np.uint8).reshape(count, 12)[:, :2]
        == np.frombuffer(CDR_LE[:2], dtype=np.uint8)))
    if not headers_ok:
        for i, data in enumerate(datas):
            if len(data) < 4 or data[0] != 0 or data[1] not in (0, 1):
                raise BagFormatError(f'{where}: message {i} is not plain CDR (encapsulation '
                                     f'header {bytes(data[:4])!r})')
    if len(joined) == 12 * count:
        packed = np.frombuffer(joined, dtype=_FLOAT64_DTYPE)
        headers = np.frombuffer(joined, dtype=np.uint8).reshape(count, 12)[:, :4]
        little = headers[:, 1] == 1
        if bool(np.all(little)):
            return packed['data'].copy()
    values = np.empty(count)
    for i, data in enumerate(datas):
        if len(data) < 12:
            raise BagFormatError(f'{where}: message {i} has {len(data)} bytes, not a Float64')
        fmt = '<d' if data[1] == 1 else '>d'
        values[i] = struct.unpack_from(fmt, data, 4)[0]
    return values


def _joint_velocity(data, joint):
    """(stamp [ns] or 0, velocity of ``joint`` or NaN, joint found) of one JointState message."""
    if len(data) < 4 or data[0] != 0 or data[1] not in (0, 1):
        raise ValueError(f'not plain CDR (encapsulation header {bytes(data[:4])!r})')
    end = '<' if data[1] == 1 else '>'
    body = memoryview(data)[4:]
    pos = 0

    def align(n):
        nonlocal pos
        pos += -pos % n

    def take(fmt, size):
        nonlocal pos
        if pos + size > len(body):
            raise ValueError(f'truncated at byte {pos + 4} of {len(data)}')
        value = struct.unpack_from(end + fmt, body, pos)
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
    if count > len(body):
        raise ValueError(f'{count} joint names cannot fit in {len(data)} bytes')
    names = [string() for _ in range(count)]
    sequences = []
    for _field in ('position', 'velocity'):    # sequence<double> each
        align(4)
        (n,) = take('I', 4)
        if n:
            align(8)
            if pos + 8 * n > len(body):
                raise ValueError(f'{_field} of {n} doubles runs past the end')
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
    return stamp, struct.unpack_from(end + 'd', body, start + 8 * index)[0], True


def decode_joint_velocity(datas, joint, where='messages'):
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

    Returns
    -------
    stamps_ns : ndarray of int64
        ``header.stamp`` [ns]; 0 where the stamp is zero (not set).
    velocity : ndarray of float
        The joint's velocity [rad/s]; NaN where the message has no velocity for it.
    found : ndarray of bool
        Whether the message had a velocity for the joint.

    Raises
    ------
    BagFormatError
        If a message is not a well-formed little- or big-endian CDR JointState.

    """
    count = len(datas)
    stamps = np.zeros(count, dtype=np.int64)
    velocity = np.full(count, np.nan)
    found = np.zeros(count, dtype=bool)
    for i, data in enumerate(datas):
        try:
            stamps[i], velocity[i], found[i] = _joint_velocity(data, joint)
        except (ValueError, struct.error) as exc:
            raise BagFormatError(f'{where}: message {i} is not a sensor_msgs/JointState: '
                                 f'{exc}') from None
    return stamps, velocity, found
