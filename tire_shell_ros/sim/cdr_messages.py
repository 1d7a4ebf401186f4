"""
The simulator's messages as CDR bytes: built from templates, published as bytes, one read back.

rclpy's ``publish`` takes serialized bytes as well as a message object; converting an object
costs tens of microseconds per message (field by field from Python), and the lockstep
publishes seven messages a step. A message whose layout does not change from step to step
(the same joint names, the same frame ids) is a fixed template of bytes with a few fields
packed in place: a ``struct.pack_into`` per step. The one message read back, the tire's
``geometry_msgs/WrenchStamped``, is read straight from its bytes (stamp and force).

Plain CDR, little endian (XCDR1, encapsulation ``00 01 00 00``); alignment is counted from the
end of the 4-byte encapsulation header (``bag/cdr.py`` has the layouts of Float64 and
JointState). ``test/test_sim_messages.py`` round-trips each through rclpy's deserializer.
"""

import struct

CDR_LE = b'\x00\x01\x00\x00'
_STAMP = struct.Struct('<iI')
_FLOAT64 = struct.Struct('<d')
_U32 = struct.Struct('<I')


def split_ns(t_ns):
    """Return (sec, nanosec) of a time [ns] >= 0, as builtin_interfaces/Time holds it."""
    return divmod(int(t_ns), 1_000_000_000)


class _Template:
    """A CDR message being laid out: constant bytes, and the offsets of the fields that vary."""

    def __init__(self):
        self.buf = bytearray(CDR_LE)
        self.slots = {}

    def _align(self, size):
        pad = (-(len(self.buf) - 4)) % size
        self.buf += b'\x00' * pad

    def u32(self, value):
        self._align(4)
        self.buf += _U32.pack(value)

    def string(self, text):
        data = text.encode() + b'\x00'
        self.u32(len(data))
        self.buf += data

    def slot(self, name, fmt, count=1):
        """Reserve ``count`` values of struct format ``fmt`` (one char) under ``name``."""
        size = struct.calcsize('<' + fmt)
        self._align(size)
        self.slots[name] = (len(self.buf), struct.Struct('<' + fmt * count))
        self.buf += b'\x00' * (size * count)

    def stamp(self):
        self._align(4)
        self.slots['stamp'] = (len(self.buf), _STAMP)
        self.buf += b'\x00' * _STAMP.size


class CdrMessage:
    """A message template: ``pack(name, *values)`` fills a field, ``bytes()`` is the message."""

    def __init__(self, template):
        self._buf = template.buf
        self._slots = template.slots

    def pack(self, name, *values):
        """Write field ``name``'s values in place."""
        offset, packer = self._slots[name]
        packer.pack_into(self._buf, offset, *values)

    def set_stamp(self, t_ns):
        """Write the header stamp, from a time [ns]."""
        self.pack('stamp', *split_ns(t_ns))

    def bytes(self):
        """Return the serialized message (a copy: rclpy may keep it past the next ``pack``)."""
        return bytes(self._buf)


def clock_message():
    """``rosgraph_msgs/Clock``: field ``stamp`` (``set_stamp``)."""
    template = _Template()
    template.stamp()
    return CdrMessage(template)


def float64_bytes(value):
    """``std_msgs/Float64`` of ``value``: 12 bytes."""
    return CDR_LE + _FLOAT64.pack(value)


def joint_state_message(names, frame_id=''):
    """``sensor_msgs/JointState`` of ``names``: fields ``stamp``, ``position``, ``velocity``."""
    template = _Template()
    template.stamp()
    template.string(frame_id)
    template.u32(len(names))
    for name in names:
        template.string(name)
    template.u32(len(names))
    template.slot('position', 'd', len(names))
    template.u32(len(names))
    template.slot('velocity', 'd', len(names))
    template.u32(0)                  # no effort
    return CdrMessage(template)


def odometry_message(frame_id='odom', child_frame_id='base_link'):
    """
    ``nav_msgs/Odometry``: fields ``stamp``, ``pose`` (x y z, qx qy qz qw), ``twist``.

    ``twist`` is linear x y z then angular x y z, in ``child_frame_id`` (nav_msgs' rule);
    both covariances stay zero (exact values: a simulator's ground truth).
    """
    template = _Template()
    template.stamp()
    template.string(frame_id)
    template.string(child_frame_id)
    template.slot('pose', 'd', 7)
    template.slot('pose_covariance', 'd', 36)
    template.slot('twist', 'd', 6)
    template.slot('twist_covariance', 'd', 36)
    return CdrMessage(template)


def read_wrench(data):
    """
    Read a ``geometry_msgs/WrenchStamped`` from little-endian CDR.

    Returns
    -------
    tuple or None
        ``(stamp_ns, force_x, force_y, force_z, torque_x, torque_y, torque_z)``, or None for
        bytes that are not one (other encoding, too short).

    """
    if len(data) < 24 or data[:2] != CDR_LE[:2]:
        return None
    sec, nanosec = _STAMP.unpack_from(data, 4)
    (length,) = _U32.unpack_from(data, 12)
    end = 16 + length
    end += (-(end - 4)) % 8
    if end + 48 > len(data):
        return None
    return (sec * 1_000_000_000 + nanosec,) + struct.unpack_from('<6d', data, end)
