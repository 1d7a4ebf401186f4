"""
The node's inputs straight from their CDR bytes: what it needs of them, nothing more.

rclpy turns a received message into a Python object field by field, which costs more than
everything else the node does per message (about 40 µs for a JointState and a Float64 here,
against about 3 µs to read the two values out of the bytes). The node therefore subscribes
with ``raw=True`` and reads the bytes here; whatever these readers do not recognise (another
encapsulation than little-endian plain CDR, a JointState without the joint) returns None and
the node takes the object path (``rclpy.serialization.deserialize_message``), so behaviour and
error messages stay those of the typed callbacks.

Layout (plain CDR, XCDR1; alignment counted from the end of the 4-byte encapsulation header,
``00 01 00 00`` for little endian): std_msgs/Float64 is the header and one float64 (12 bytes);
sensor_msgs/JointState is the std_msgs/Header (int32 sec, uint32 nanosec, string frame_id),
then ``name`` (uint32 count, then per string uint32 length incl. the NUL, the bytes, aligned
to 4) and ``position``, ``velocity``, ``effort`` (uint32 count, then the float64s aligned to 8
when there are any). bag/cdr.py reads bags the same way.
"""

import struct

_U32 = struct.Struct('<I')
_STAMP = struct.Struct('<iI')
_F64 = struct.Struct('<d')


def float64(data):
    """Return the value of a std_msgs/Float64 in little-endian CDR, or None for anything else."""
    if len(data) >= 12 and data[0] == 0 and data[1] == 1:
        return _F64.unpack_from(data, 4)[0]
    return None


def joint_velocity(data, joint):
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
    size = len(data)
    if size < 28 or data[0] != 0 or data[1] != 1:
        return None
    unpack = _U32.unpack_from
    try:
        sec, nanosec = _STAMP.unpack_from(data, 4)
        pos = 16 + unpack(data, 12)[0]                  # frame_id: length, bytes
        pos += -pos % 4
        count = unpack(data, pos)[0]
        pos += 4
        if count > size:
            return None
        index = -1
        wanted = len(joint) + 1
        for i in range(count):
            pos += -pos % 4
            length = unpack(data, pos)[0]
            pos += 4
            if index < 0 and length == wanted and data[pos:pos + length - 1] == joint:
                index = i
            pos += length
        starts = []
        for _field in range(3):                          # position, velocity, effort
            pos += -pos % 4
            n = unpack(data, pos)[0]
            pos += 4
            if n:
                pos += -(pos - 4) % 8
            starts.append((pos, n))
            pos += 8 * n
    except struct.error:
        return None
    # The whole message read, up to at most the 3 bytes of final padding.
    if not 0 <= size - pos < 4 or index < 0:
        return None
    start, n = starts[1]
    if index >= n:
        return None
    return sec, nanosec, _F64.unpack_from(data, start + 8 * index)[0]
