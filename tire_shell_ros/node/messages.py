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
(size 1, stride 1) per field of ``outputs.PATCH_FIELDS`` / ``outputs.STATE_FIELDS``, the same
layout the offline ``tire-shell process`` writes (``bag.tire_messages.multiarray_layout``).
"""

import math

from geometry_msgs.msg import WrenchStamped
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, MultiArrayLayout

from tire_shell_ros.model.flags import Flag
from tire_shell_ros.outputs import PATCH_FIELDS, REQUIRED_FINITE, STATE_FIELDS

_REVERSED = int(Flag.REVERSED_ROTATION)


def labeled_layout(fields):
    """Return a ``MultiArrayLayout`` with one dimension (size 1, stride 1) per field label."""
    return MultiArrayLayout(
        dim=[MultiArrayDimension(label=name, size=1, stride=1) for name in fields],
        data_offset=0)


def rotation_sign(result):
    """Return +1 for forward rolling, -1 when the lookup flagged REVERSED_ROTATION."""
    return -1.0 if int(result['flags']) & _REVERSED else 1.0


def missing_fields(result):
    """Return the names of ``REQUIRED_FINITE`` fields that are NaN/Inf in ``result``."""
    return [name for name in REQUIRED_FINITE if not math.isfinite(result[name])]


def state_values(result, extra_flags=0):
    """Return ``tire_state`` data in ``STATE_FIELDS`` order (flags OR ``extra_flags``)."""
    values = [float(result[name]) for name in _STATE_VALUES]
    values.append(float(int(result['flags']) | int(extra_flags)))
    return values


def patch_values(result):
    """Return ``patch_edges`` data in ``PATCH_FIELDS`` order."""
    return [float(result[name]) for name in PATCH_FIELDS]


_STATE_VALUES = STATE_FIELDS[:-1]


class OutputMessages:
    """
    The three output messages of one wheel, built once and refilled for every output.

    rclpy serializes a message when it is published, so reusing the objects is safe and
    spares rebuilding the labeled layouts at 1 kHz. The wrench is filled for every output;
    the two arrays only when someone needs them (``fill_arrays``: subscribed or recording),
    since converting their 18 numpy scalars is most of the filling.

    Parameters
    ----------
    frame_id : str
        ``header.frame_id`` of ``tire_wrench``.

    """

    def __init__(self, frame_id):
        self.wrench = WrenchStamped()
        self.wrench.header.frame_id = frame_id
        self._stamp = self.wrench.header.stamp
        self._force = self.wrench.wrench.force
        self._torque = self.wrench.wrench.torque
        self.patch_edges = Float64MultiArray(layout=labeled_layout(PATCH_FIELDS))
        self.tire_state = Float64MultiArray(layout=labeled_layout(STATE_FIELDS))

    def set_frame_id(self, frame_id):
        """Change the wrench's frame id (parameter ``frame_id`` changed)."""
        self.wrench.header.frame_id = frame_id

    def fill(self, result, stamp, extra_flags=0):
        """
        Fill every message from a lookup ``result`` with header ``stamp``.

        Parameters
        ----------
        result : dict
            ``TireTable.lookup`` output for one point; every ``REQUIRED_FINITE`` field finite.
        stamp : builtin_interfaces.msg.Time
            Output stamp (the input's, or the node clock's).
        extra_flags : int
            Node-level flags (e.g. STALE_INPUT) added to the lookup's.

        """
        self.fill_wrench(result, stamp.sec, stamp.nanosec)
        self.fill_arrays(result, extra_flags)

    def fill_wrench(self, result, sec, nanosec):
        """Fill ``tire_wrench`` from ``result``, stamped ``sec``, ``nanosec``."""
        stamp = self._stamp
        stamp.sec = sec
        stamp.nanosec = nanosec
        force = self._force
        torque = self._torque
        if int(result['flags']) & _REVERSED:
            force.x = float(result['drag_N'])
            torque.y = float(result['moment_Nm'])
        else:
            force.x = -float(result['drag_N'])
            torque.y = -float(result['moment_Nm'])
        force.z = float(result['load_N'])

    def fill_arrays(self, result, extra_flags=0):
        """Fill ``patch_edges`` and ``tire_state`` from ``result`` (flags OR ``extra_flags``)."""
        self.patch_edges.data = patch_values(result)
        self.tire_state.data = state_values(result, extra_flags)
