"""
Output messages of ``tire_shell_node`` from one table lookup (``TireTable.lookup_values``).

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
from operator import itemgetter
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


class OutputMessages:
    """
    The three output messages of one wheel as CDR bytes, refilled for every output.

    They are filled from one point of the table as ``TireTable.lookup_values`` gives it: a list
    of floats, one per name of the table's ``value_fields`` (``use_fields``), and the flags.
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
        self.fields = None

    def set_frame_id(self, frame_id):
        """Change the wrench's frame id (parameter ``frame_id`` changed)."""
        template, self._stamp_at, self._values_at = wrench_stamped_layout(frame_id)
        self._wrench = bytearray(template)

    def use_fields(self, fields):
        """Read the values as listed by ``fields`` (a table's ``value_fields``) from now on."""
        index = {name: k for k, name in enumerate(fields)}
        self._wrench_values = itemgetter(index['drag_N'], index['load_N'], index['moment_Nm'])
        self._patch_values = itemgetter(*(index[name] for name in PATCH_FIELDS))
        self._state_values = itemgetter(*(index[name] for name in _STATE_VALUES))
        self._required = tuple(index[name] for name in REQUIRED_FINITE)
        self._required_values = itemgetter(*self._required)
        self.fields = fields

    def missing_fields(self, values):
        """Return the names of ``REQUIRED_FINITE`` fields that are NaN/Inf in ``values``."""
        # A sum of finite values is finite unless it overflows (then each is looked at); a NaN
        # or an Inf among them makes it NaN or Inf.
        if math.isfinite(sum(self._required_values(values))):
            return []
        return [name for name, k in zip(REQUIRED_FINITE, self._required)
                if not math.isfinite(values[k])]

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

    def fill_wrench(self, values, flags, sec, nanosec):
        """Fill ``tire_wrench`` from ``values`` and the lookup's ``flags``, stamped as given."""
        _STAMP.pack_into(self._wrench, self._stamp_at, sec, nanosec)
        drag, load, moment = self._wrench_values(values)
        sign = -1.0 if flags & _REVERSED else 1.0
        _WRENCH.pack_into(self._wrench, self._values_at, -sign * drag, 0.0, load, 0.0,
                          -sign * moment, 0.0)

    def fill_arrays(self, values, flags):
        """Fill ``patch_edges`` and ``tire_state`` from ``values``; ``flags`` as published."""
        _PATCH.pack_into(self._patch, self._patch_at, *self._patch_values(values))
        _STATE.pack_into(self._state, self._state_at, *self._state_values(values), float(flags))
