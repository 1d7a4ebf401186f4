"""
Health of ``tire_shell_node``: named conditions, summarized into one DiagnosticStatus.

Each part of the node (an input, the table, the model flags, the recorder) sets or clears its
own condition. The status level is the worst condition's; the message lists the conditions at
that level and above WARN, each saying what is wrong and how to fix it.

Levels are ``output_policy``'s (the README's bad-input table): ERROR means outputs are
stopped, WARN means outputs continue but need care.
"""

import itertools

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

# Levels as ints (rclpy gives DiagnosticStatus.OK etc. as one-byte ``bytes``); which condition
# has which level is output_policy's to say.
from tire_shell_ros.output_policy import OK

# Versions are unique across Health objects: a replaced Health never looks unchanged.
_VERSIONS = itertools.count()


class Health:
    """
    Conditions by key: ``key -> (level, message)``; absent keys are fine.

    ``version`` changes whenever a condition does (and only then), so a caller at 1 kHz can
    tell "nothing changed" without building the summary.
    """

    def __init__(self):
        self._conditions = {}
        self.version = next(_VERSIONS)

    def set(self, key, level, message):
        """Raise (or lower) condition ``key`` to ``level`` with ``message``."""
        if level == OK:
            self.clear(key)
        elif self._conditions.get(key) != (level, message):
            self._conditions[key] = (level, message)
            self.version = next(_VERSIONS)

    def clear(self, key):
        """Remove condition ``key``."""
        if key in self._conditions:
            del self._conditions[key]
            self.version = next(_VERSIONS)

    def level_of(self, key):
        """Return the level of condition ``key`` (OK when absent)."""
        return self._conditions.get(key, (OK, ''))[0]

    def summary(self, ok_message='publishing'):
        """Return ``(level, message)``: the worst level and every non-OK message, worst first."""
        if not self._conditions:
            return OK, ok_message
        items = sorted(self._conditions.items(), key=lambda kv: (-kv[1][0], kv[0]))
        level = items[0][1][0]
        return level, '; '.join(f'{key}: {message}' for key, (_lvl, message) in items)


def status_array(stamp, name, hardware_id, level, message, values):
    """
    Build a ``DiagnosticArray`` with one status.

    Parameters
    ----------
    stamp : builtin_interfaces.msg.Time
        Header stamp (node clock).
    name, hardware_id : str
        Status name (the node's full name) and hardware id (the tire).
    level : int
        OK, WARN or ERROR (0, 1, 2).
    message : str
        Summary message.
    values : list of (str, object)
        Key values; values are converted with ``str``.

    """
    status = DiagnosticStatus(level=bytes([level]), name=name, message=message,
                              hardware_id=hardware_id,
                              values=[KeyValue(key=k, value=str(v)) for k, v in values])
    array = DiagnosticArray(status=[status])
    array.header.stamp = stamp
    return array
