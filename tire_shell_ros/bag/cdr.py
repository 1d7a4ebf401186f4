"""
Vectorized CDR for the fixed-size messages the tire tools use (std_msgs/Float64).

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
