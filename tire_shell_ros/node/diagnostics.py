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

from tire_shell_ros.model.flags import flag_names

# Levels as ints (rclpy gives DiagnosticStatus.OK etc. as one-byte ``bytes``); which condition
# has which level is output_policy's to say.
from tire_shell_ros.output_policy import OK

# Versions are unique across Health objects: a replaced Health never looks unchanged.
_VERSIONS = itertools.count()


class Health:
    """
    Conditions by key: ``key -> (level, message)``; absent keys are fine.

    ``version`` changes whenever a condition does (and only then), so a caller at 1 kHz can
    tell "nothing changed" without building the summary. ``conditions`` is the key ->
    (level, message) dict itself, for a caller at 1 kHz to tell that a key is clear (``key not
    in conditions``) without a call: read it, change it only through ``set`` and ``clear``.
    """

    def __init__(self):
        self.conditions = self._conditions = {}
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


def key_values(config, table, inputs, published, rejected, last_result, recorder):
    """
    Return a wheel's key values: its set-up, counts, latest output and recording.

    Parameters
    ----------
    config : parameters.Config
        The parameters in force.
    table : table.TireTable
        The table in service.
    inputs : dict of str to inputs.InputSlot
        The input slots by name.
    published, rejected : int
        Outputs published; inputs that gave none.
    last_result : tuple or None
        ``(value_fields, values, flags)`` of the latest output (``TireTable.lookup_values``).
    recorder : recorder.Recorder or None
        The recording, if any.

    """
    values = [('tire', table.tire.name), ('loss_law', table.loss_law),
              ('table', str(table.path or '(in memory)')),
              ('publish_mode', config.publish_mode),
              ('wheel_speed_source', config.wheel_speed_source)]
    for name, entry in inputs.items():
        values.append((f'{name}_received', entry.count))
    values += [('outputs_published', published), ('inputs_without_output', rejected),
               ('malformed_messages', sum(e.malformed_count for e in inputs.values()))]
    if last_result is not None:
        fields, numbers, flags = last_result
        result = dict(zip(fields, numbers))
        values += [(name, f'{float(result[name]):.6g}') for name in (
            'omega_rad_s', 'deflection_m', 'pressure_Pa', 'load_N', 'drag_N')]
        values.append(('flags', ','.join(flag_names(flags)) or 'none'))
    values.append(('recording', 'off' if recorder is None else (
        f'{recorder.path} ({recorder.count} messages)' if recorder.active
        else f'failed: {recorder.path}: {recorder.error}')))
    return values
