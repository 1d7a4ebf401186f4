"""
The node's inputs as they arrive: the latest message of each, its time, reading a Float64.

Node layer, no node: ``TireShellNode`` keeps one ``InputSlot`` per input topic and asks
``output_policy`` what the slot's content means. A message that cannot be read is the
sender's fault: the slot then holds the ``malformed_input`` text until the next good message.
"""

from rclpy.serialization import deserialize_message
from std_msgs.msg import Float64

from tire_shell_ros.bag import cdr


class InputSlot:
    """
    The latest message of one input: value, receipt time on the node clock, (sec, nanosec).

    ``malformed`` is the ``malformed_input`` text while the latest message could not be read
    (the value is then the last good one, unused); the next good message clears it. A slot
    with a value has a receipt time.
    """

    __slots__ = ('value', 'received_ns', 'stamp', 'count', 'malformed', 'malformed_count')

    def __init__(self):
        self.value = None
        self.received_ns = None
        self.stamp = None
        self.count = 0
        self.malformed = None
        self.malformed_count = 0

    def update(self, value, received_ns, stamp=None):
        self.value = value
        self.received_ns = received_ns
        self.stamp = stamp
        self.count += 1
        self.malformed = None

    def mark_malformed(self, text, received_ns):
        self.malformed = text
        self.received_ns = received_ns
        self.stamp = None
        self.count += 1
        self.malformed_count += 1

    def age_s(self, now_ns):
        return (now_ns - self.received_ns) * 1e-9


def read_float64(data):
    """Return a std_msgs/Float64's value from its CDR bytes, or None if it cannot be read."""
    value = cdr.read_float64(data)
    if value is None:
        try:
            value = deserialize_message(data, Float64).data
        except Exception:  # rclpy raises RMWError and others: the sender's message is bad
            return None
    return value


def clock_reader(clock):
    """
    Return a call giving ``clock``'s time as an rcl time point (``.nanoseconds`` [ns]).

    ``Clock.now()`` wraps the reading in an rclpy ``Time``, whose checks cost twice the reading
    (~2 µs of ~3 µs, twice per output). The handle's ``get_now`` is the same reading
    (``rcl_clock_get_now``: the ROS time override of use_sim_time included); rclpy calls it
    inside ``with handle:``, which only guards a handle being destroyed, and rclpy never
    destroys a clock's. The handle is rclpy's own API: where it is missing, ``now`` serves.
    """
    reader = getattr(getattr(clock, 'handle', None), 'get_now', None)
    if reader is None or not isinstance(getattr(reader(), 'nanoseconds', None), int):
        return clock.now
    return reader
