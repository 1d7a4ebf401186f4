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
    return [name for name in REQUIRED_FINITE if not math.isfinite(float(result[name]))]


def state_values(result, extra_flags=0):
    """Return ``tire_state`` data in ``STATE_FIELDS`` order (flags OR ``extra_flags``)."""
    values = [float(result[name]) for name in STATE_FIELDS[:-1]]
    values.append(float(int(result['flags']) | int(extra_flags)))
    return values


def patch_values(result):
    """Return ``patch_edges`` data in ``PATCH_FIELDS`` order."""
    return [float(result[name]) for name in PATCH_FIELDS]


class OutputMessages:
    """
    The three output messages of one wheel, built once and refilled for every output.

    rclpy serializes a message when it is published, so reusing the objects is safe and
    spares rebuilding the labeled layouts at 1 kHz.

    Parameters
    ----------
    frame_id : str
        ``header.frame_id`` of ``tire_wrench``.

    """

    def __init__(self, frame_id):
        self.wrench = WrenchStamped()
        self.wrench.header.frame_id = frame_id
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
        sign = rotation_sign(result)
        wrench = self.wrench
        wrench.header.stamp = stamp
        wrench.wrench.force.x = -sign * float(result['drag_N'])
        wrench.wrench.force.y = 0.0
        wrench.wrench.force.z = float(result['load_N'])
        wrench.wrench.torque.x = 0.0
        wrench.wrench.torque.y = -sign * float(result['moment_Nm'])
        wrench.wrench.torque.z = 0.0
        self.patch_edges.data = patch_values(result)
        self.tire_state.data = state_values(result, extra_flags)
