"""
Output messages of ``tire_shell_node`` from one table lookup (a dict of field -> value).

Sign convention (REP 103: x forward, y left, z up; the wrench is the road's action on the tire,
expressed in the wheel frame at the axle):

- ``force.z = +load_N``: the road pushes the tire up.
- ``force.x = -drag_N``: rolling resistance opposes forward motion.
- ``torque.y = -moment_Nm``: a wheel rolling forward (+x) turns about +y (ω × a·z points to
  +x); the moment of the contact pressure, whose centre lies ahead of the axle, resists that
  rotation, so it is negative about y.

For a wheel turning backwards (flag REVERSED_ROTATION; the table solves |Ω|) both signs flip:
drag and moment still oppose the motion.

``patch_edges`` and ``tire_state`` are ``std_msgs/Float64MultiArray`` with one labeled dimension
(size 1, stride 1) per field of ``outputs.PATCH_FIELDS`` / ``outputs.STATE_FIELDS``.

Each output is serialized once, into CDR bytes from the same templates offline processing
uses (``bag.tire_messages``), and those bytes are published (rclpy's ``publish`` takes
``bytes``) and recorded: rclpy's conversion of a message object costs more than the rest of
the output, and live and offline bags hold the same bytes (padding included).
"""

import math
import struct

from tire_shell_ros.bag.tire_messages import multiarray_layout, wrench_stamped_layout
from tire_shell_ros.model.flags import Flag
from tire_shell_ros.outputs import PATCH_FIELDS, REQUIRED_FINITE, STATE_FIELDS

_REVERSED = int(Flag.REVERSED_ROTATION)
_STAMP = struct.Struct('<iI')
_WRENCH = struct.Struct('<6d')
_PATCH = struct.Struct(f'<{len(PATCH_FIELDS)}d')
_STATE = struct.Struct(f'<{len(STATE_FIELDS)}d')
_STATE_VALUES = STATE_FIELDS[:-1]


def rotation_sign(result):
    """Return +1 for forward rolling, -1 when the lookup flagged REVERSED_ROTATION."""
    return -1.0 if int(result['flags']) & _REVERSED else 1.0


def missing_fields(result):
    """Return the names of ``REQUIRED_FINITE`` fields that are NaN/Inf in ``result``."""
    return [name for name in REQUIRED_FINITE if not math.isfinite(result[name])]


class OutputMessages:
    """
    The three output messages of one wheel as CDR bytes, refilled for every output.

    The wrench is filled for every output; the two arrays only when someone needs them
    (``fill_arrays``: subscribed or recording).

    Parameters
    ----------
    frame_id : str
        ``header.frame_id`` of ``tire_wrench``.

    """

    def __init__(self, frame_id):
        self.set_frame_id(frame_id)
        template, self._patch_at = multiarray_layout(PATCH_FIELDS)
        self._patch = bytearray(template)
        template, self._state_at = multiarray_layout(STATE_FIELDS)
        self._state = bytearray(template)

    def set_frame_id(self, frame_id):
        """Change the wrench's frame id (parameter ``frame_id`` changed)."""
        template, self._stamp_at, self._values_at = wrench_stamped_layout(frame_id)
        self._wrench = bytearray(template)

    @property
    def wrench(self):
        """``tire_wrench`` (geometry_msgs/WrenchStamped), CDR bytes."""
        return bytes(self._wrench)

    @property
    def patch_edges(self):
        """``patch_edges`` (std_msgs/Float64MultiArray), CDR bytes."""
        return bytes(self._patch)

    @property
    def tire_state(self):
        """``tire_state`` (std_msgs/Float64MultiArray), CDR bytes."""
        return bytes(self._state)

    def fill_wrench(self, result, sec, nanosec):
        """Fill ``tire_wrench`` from ``result``, stamped ``sec``, ``nanosec``."""
        _STAMP.pack_into(self._wrench, self._stamp_at, sec, nanosec)
        sign = -1.0 if int(result['flags']) & _REVERSED else 1.0
        _WRENCH.pack_into(self._wrench, self._values_at, -sign * float(result['drag_N']), 0.0,
                          float(result['load_N']), 0.0, -sign * float(result['moment_Nm']), 0.0)

    def fill_arrays(self, result, extra_flags=0):
        """Fill ``patch_edges`` and ``tire_state`` from ``result`` (flags OR ``extra_flags``)."""
        _PATCH.pack_into(self._patch, self._patch_at,
                         *[float(result[name]) for name in PATCH_FIELDS])
        _STATE.pack_into(self._state, self._state_at,
                         *[float(result[name]) for name in _STATE_VALUES],
                         float(int(result['flags']) | int(extra_flags)))
