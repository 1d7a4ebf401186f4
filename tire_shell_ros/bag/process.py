"""
Offline processing: the node's outputs computed from a recorded bag, without DDS.

Every ``<ns>/wheel_speed`` topic (std_msgs/Float64, rad/s) with a sibling ``<ns>/deflection``
(std_msgs/Float64, m) is one wheel; so is a ``<ns>/joint_states`` topic (sensor_msgs/JointState,
what a node in ``wheel_speed_source: joint_state`` mode records) with a deflection beside it:
the velocity of the wheel joint (``ProcessOptions.wheel_joint``) is the wheel speed. In place
of the deflection, a ``<ns>/wheel_load`` (std_msgs/Float64, N; what a node in
``vertical_input: load`` records) gives the deflection that carries it, solved as the node
does. An optional ``<ns>/inflation_pressure`` (Pa) overrides the default pressure from its
first message on. Each wheel is processed in one vectorized pass: the
inputs in effect at every wheel-speed message (the node's ``on_input`` mode), one table lookup
for all of them, one template-based CDR encoding per output topic, one batch write.

The rules are the node's, from the one module that decides them (``output_policy``, the
README's bad-input table), so the values equal a replay through it:

- an output per wheel-speed message, stamped (header and log time) with that message's log time
  (a replay's ``/clock`` gives the node that time, to the clock's publishing period); from a
  JointState, the header stamp is its stamp (log time where the stamp is zero) and the log
  time is the JointState's log time;
- no output where ``output_policy.series_conditions`` finds a condition that stops outputs (no
  deflection yet, a non-finite input, a negative or stale deflection (its age measured from the
  wheel-speed message), a pressure message <= 0 Pa, a JointState without the wheel joint, a
  malformed message in effect (truncated, a wrong CDR header: the sender's fault, the bag is
  processed all the same), no finite solution);
- a pressure message older than ``stale_timeout`` gives way to the fallback pressure (the
  ``inflation_pressure`` option, else the tire file's), and the output is flagged STALE_INPUT;
- inputs outside the table are clamped and flagged OUT_OF_TABLE (never extrapolated);
- ``/diagnostics`` once a second per wheel, under the node's status name, at the worst level
  the node's status had at that second's inputs, counting the inputs per condition (the node
  publishes its own on change and at 1 Hz, with a text per condition).
"""

import dataclasses
import time

import numpy as np

from tire_shell_ros import output_policy
from tire_shell_ros.bag import folder, limits
from tire_shell_ros.bag.cdr import decode_float64, decode_joint_velocity
from tire_shell_ros.bag.errors import BagError
from tire_shell_ros.bag.reader import BagReader
from tire_shell_ros.bag.tire_messages import (
    encode_diagnostic_array,
    encode_multiarray,
    encode_wrench_stamped,
)
from tire_shell_ros.bag.writer import BagWriter
from tire_shell_ros.model.flags import Flag, flag_names
from tire_shell_ros.outputs import PATCH_FIELDS, REQUIRED_FINITE, STATE_FIELDS

FLOAT64 = 'std_msgs/msg/Float64'
JOINT_STATE = 'sensor_msgs/msg/JointState'
WRENCH = 'geometry_msgs/msg/WrenchStamped'
MULTIARRAY = 'std_msgs/msg/Float64MultiArray'
DIAGNOSTICS = 'diagnostic_msgs/msg/DiagnosticArray'
INPUT_NAMES = ('wheel_speed', 'deflection', 'wheel_load', 'inflation_pressure')
# The vertical input of a wheel: its deflection, or (a node in vertical_input: load) its load.
VERTICAL_INPUTS = ('deflection', 'wheel_load')
# The node's default joint_state_topic, relative to its namespace.
JOINT_STATES = 'joint_states'
SECOND_NS = 1_000_000_000
_INT64_MAX = 2 ** 63 - 1   # log times are int64 [ns]: the last second's stamp stays one


@dataclasses.dataclass
class ProcessOptions:
    """What a node on the replay would have been configured with (its parameter names)."""

    inflation_pressure: float = 0.0            # [Pa]; 0: the tire file's own
    stale_timeout: float = 0.5                 # [s]
    frame_id: str = ''                          # '' : '<wheel>_wheel' (e.g. fl_wheel)
    compression: str = 'zstd'
    # zstd level 1: offline output is written once and fast; level 3 saves ~10 % more space.
    compression_level: int = 1
    diagnostics: bool = True
    # Joint whose velocity is the wheel speed in a JointState bag; {wheel} is the namespace's
    # last part (config/params.yaml names them fl_wheel_joint, fr_wheel_joint, ...).
    wheel_joint: str = '{wheel}_wheel_joint'
    # The node's vertical_input: 'deflection', 'load', or '' to take what the bag has (a wheel
    # with both topics is processed on its deflection).
    vertical_input: str = ''

    def joint_for(self, ns):
        """Return the wheel joint's name for namespace ``ns``."""
        return self.wheel_joint.replace('{wheel}', ns.rpartition('/')[2])

    def vertical_for(self, leaves):
        """Return the vertical input leaf a wheel with input topics ``leaves`` is processed on."""
        if self.vertical_input == 'load':
            return 'wheel_load'
        if self.vertical_input == 'deflection' or 'deflection' in leaves:
            return 'deflection'
        return 'wheel_load'


def wheel_namespaces(topics, wanted=None, options=None):
    """
    Namespaces with a vertical input and a wheel speed (``wheel_speed`` or JointState).

    The vertical input is ``<ns>/deflection``, or ``<ns>/wheel_load`` (``vertical_input:
    load``); ``options.vertical_input`` can ask for one of them.
    """
    options = options or ProcessOptions()
    names = {}
    for topic, info in topics.items():
        ns, _, leaf = topic.rpartition('/')
        if ((leaf in INPUT_NAMES and info.msg_type == FLOAT64)
                or (leaf == JOINT_STATES and info.msg_type == JOINT_STATE)):
            if info.serialization_format != 'cdr':
                raise BagError(f'{topic}: serialization {info.serialization_format} is not '
                               'cdr; tire-shell process reads CDR bags (as rosbag2 writes)')
            names.setdefault(ns, set()).add(leaf)
    found = sorted(ns for ns, leaves in names.items()
                   if options.vertical_for(leaves) in leaves
                   and leaves & {'wheel_speed', JOINT_STATES})
    if wanted:
        wanted = {'/' + w.strip('/') if w.strip('/') else '' for w in wanted}
        found = [ns for ns in found if ns in wanted or ns + '/wheel_speed' in wanted
                 or f'{ns}/{JOINT_STATES}' in wanted]
    return found


def input_topics(topics, ns, options=None):
    """
    ``{leaf: topic}`` of one wheel's inputs: its wheel speed, one vertical input, pressure.

    A Float64 wheel_speed wins over joint_states.
    """
    options = options or ProcessOptions()
    found = {leaf: f'{ns}/{leaf}' for leaf in INPUT_NAMES if f'{ns}/{leaf}' in topics
             and topics[f'{ns}/{leaf}'].msg_type == FLOAT64}
    vertical = options.vertical_for(found)
    for leaf in VERTICAL_INPUTS:
        if leaf != vertical:
            found.pop(leaf, None)
    joints = f'{ns}/{JOINT_STATES}'
    if 'wheel_speed' not in found and joints in topics:
        found['wheel_speed'] = joints
    return found


def _latest(times_ns, event_ns):
    """Index of the last sample at or before each event (-1 before the first)."""
    return np.searchsorted(times_ns, event_ns, side='right') - 1


def wheel_outputs(table, speed, deflection, pressure, options, joint=None,
                  vertical='deflection'):
    """
    Compute one wheel's outputs from its input series, by the node's rules (module docstring).

    Parameters
    ----------
    table : TireTable
        The lookup table.
    speed, deflection : tuple of (int64 array, float array[, bool array])
        (log times [ns], values) of wheel speed [rad/s] and deflection [m], and optionally
        which messages were well formed (a malformed one is condition ``malformed_input``: no
        output while it is the message in effect, as in the node).
    pressure : tuple or None
        Same for inflation pressure [Pa], or None.
    options : ProcessOptions
        The node's settings (pressure default, staleness).
    joint : tuple of (int64 array, bool array), optional
        For wheel speeds from JointState messages: their header stamps [ns] (0: not set) and
        whether each had a velocity for the wheel joint (no output where not).
    vertical : str
        ``deflection``, or ``wheel_load``: then ``deflection`` holds loads [N] and the
        deflection that carries each is solved, as the node does in ``vertical_input: load``
        (``output_policy.load_deflection``).

    Returns
    -------
    dict
        ``stamps_ns`` (log times) and ``header_stamps_ns`` of the published outputs and
        ``fields`` {name: array}; for every wheel-speed message, ``input_stamps_ns``, its
        status ``levels`` (``output_policy``) and ``conditions`` {name: bool array};
        ``skipped_stamps_ns`` of the wheel-speed messages that gave no output and ``skipped``,
        their counts per reason.

    """
    t_speed, omega, speed_valid = _unpack(speed)
    t_defl, defl, defl_valid = _unpack(deflection)
    stale_ns = int(round(options.stale_timeout * SECOND_NS))
    none = np.zeros(t_speed.shape, dtype=bool)
    defl_bad = p_bad = none
    if len(t_defl):
        i_defl = _latest(t_defl, t_speed)
        has_defl = i_defl >= 0
        H = np.where(has_defl, defl[np.maximum(i_defl, 0)], np.nan)
        defl_stale = has_defl & (t_speed - t_defl[np.maximum(i_defl, 0)] > stale_ns)
        if defl_valid is not None:
            defl_bad = has_defl & ~defl_valid[np.maximum(i_defl, 0)]
    else:                       # no deflection at all: every input waits for one
        has_defl = defl_stale = none
        H = np.full(t_speed.shape, np.nan)
    p0 = np.full(t_speed.shape, output_policy.fallback_pressure_Pa(
        options.inflation_pressure, table.tire))
    extra = np.zeros(t_speed.shape, dtype=np.int64)
    fresh = stale = np.zeros(t_speed.shape, dtype=bool)
    topic_p = p0
    if pressure is not None and len(pressure[0]):
        t_p, values, p_valid = _unpack(pressure)
        i_p = _latest(t_p, t_speed)
        if p_valid is not None:
            p_bad = (i_p >= 0) & ~p_valid[np.maximum(i_p, 0)]
        fresh = (i_p >= 0) & (t_speed - t_p[np.maximum(i_p, 0)] <= stale_ns)
        stale = (i_p >= 0) & ~fresh
        topic_p = values[np.maximum(i_p, 0)]
        p0 = np.where(fresh, topic_p, p0)
        extra = np.where(stale, int(Flag.STALE_INPUT), 0)
    vertical_values = H
    if vertical == 'wheel_load':
        H, inverse_flags = output_policy.load_deflection(table, vertical_values, omega, p0)
        extra = extra | inverse_flags
    result = table.lookup(omega, H, p0)
    flags = np.asarray(result['flags'], dtype=np.int64) | extra
    solved = np.ones(t_speed.shape, dtype=bool)
    for name in REQUIRED_FINITE:
        solved &= np.isfinite(np.asarray(result[name], dtype=float))
    header_ns = t_speed
    has_joint = None
    if joint is not None:
        stamps_ns, has_joint = joint
        header_ns = np.where(stamps_ns != 0, stamps_ns, t_speed)
    conditions = output_policy.series_conditions(
        omega, vertical_values, has_defl, defl_stale, fresh, stale, topic_p, solved, flags,
        has_joint=has_joint, speed_malformed=None if speed_valid is None else ~speed_valid,
        deflection_malformed=defl_bad, pressure_malformed=p_bad, vertical=vertical)
    publish = output_policy.published_mask(conditions)
    fields = {name: np.asarray(result[name], dtype=float)[publish] for name in result}
    fields['flags'] = flags[publish]
    return {
        'stamps_ns': t_speed[publish],
        'header_stamps_ns': header_ns[publish],
        'fields': fields,
        'input_stamps_ns': t_speed,
        'levels': output_policy.levels(conditions),
        'conditions': conditions,
        'skipped_stamps_ns': t_speed[~publish],
        'skipped': _skipped_counts(conditions, joint is not None),
    }


def _unpack(series):
    """Return (times, values, valid mask or None) of a ``(times, values[, valid])`` series."""
    return series[0], series[1], series[2] if len(series) > 2 else None


# The summary's reasons for inputs without output, each input counted once, the first reason
# that applies in this order.
_SKIPPED_REASONS = (
    ('joint_missing', ('joint_missing',)),
    ('malformed_input', ('malformed_input',)),
    ('no_deflection_yet', ('waiting',)),
    ('stale_deflection', ('stale',)),
    ('invalid_input', ('not_finite', 'negative_deflection', 'negative_load',
                       'pressure_invalid')),
    ('no_solution', ('no_solution',)),
)


def _skipped_counts(conditions, from_joint_states):
    """Count inputs without output per reason of ``_SKIPPED_REASONS``."""
    taken = np.zeros(len(next(iter(conditions.values()))), dtype=bool)
    counts = {}
    for reason, names in _SKIPPED_REASONS:
        mask = np.zeros(taken.shape, dtype=bool)
        for name in names:
            if name in conditions:      # negative_deflection or negative_load
                mask |= conditions[name]
        counts[reason] = int(np.count_nonzero(mask & ~taken))
        taken |= mask
    if not from_joint_states:
        del counts['joint_missing']
    return counts


def state_rows(fields):
    """(n, len(STATE_FIELDS)) rows of tire_state, flags as float."""
    return np.column_stack([np.asarray(fields[name], dtype=float) for name in STATE_FIELDS])


def patch_rows(fields):
    """(n, len(PATCH_FIELDS)) rows of patch_edges."""
    return np.column_stack([np.asarray(fields[name], dtype=float) for name in PATCH_FIELDS])


def wrench_values(fields):
    """
    Force and torque [N, N·m] in the wheel frame (REP 103: x forward, y left, z up).

    As the node (``node.messages``): force.z = load, force.x = -drag, torque.y = -moment (the
    rolling moment resists the forward roll, a positive rotation about +y); both signs flip for
    a wheel turning backwards (REVERSED_ROTATION), so drag still opposes the motion.
    """
    n = len(fields['load_N'])
    sign = np.where((np.asarray(fields['flags'], dtype=np.int64)
                     & int(Flag.REVERSED_ROTATION)) != 0, -1.0, 1.0)
    force = np.zeros((n, 3))
    torque = np.zeros((n, 3))
    force[:, 0] = -sign * fields['drag_N']
    force[:, 2] = fields['load_N']
    torque[:, 1] = -sign * fields['moment_Nm']
    return force, torque


def diagnostics_messages(ns, out, hardware_id):
    """
    One DiagnosticArray per second of input for one wheel (``output_policy``'s levels).

    Each second's level is the worst status of its inputs, as the node's was at those inputs;
    the message counts the inputs per condition. Stamped at the end of the second;
    ``hardware_id`` is the tire's name, as the node gives it.
    """
    every = out['input_stamps_ns']
    if len(every) == 0:
        return [], []
    start = int(every.min())
    # Only the seconds that hold inputs: a bag spanning years (a damaged log time) costs no
    # more than one spanning a minute.
    seconds, bins = np.unique((every - start) // SECOND_NS, return_inverse=True)
    n_bins = len(seconds)
    conditions = {name: np.bincount(bins[mask], minlength=n_bins)
                  for name, mask in out['conditions'].items()}
    published = output_policy.published_mask(out['conditions'])
    outputs = np.bincount(bins[published], minlength=n_bins)
    dropped = np.bincount(bins[~published], minlength=n_bins)
    flags_seen = np.zeros(n_bins, dtype=np.int64)   # OR of the published flags per second
    np.bitwise_or.at(flags_seen, bins[published], out['fields']['flags'])
    name = output_policy.status_name(output_policy.node_fqn(ns))
    times, datas = [], []
    for index in range(n_bins):
        seen = int(flags_seen[index])
        level, message = output_policy.summary_text(
            {key: int(counts[index]) for key, counts in conditions.items()}, seen)
        values = [('outputs', str(int(outputs[index]))), ('dropped', str(int(dropped[index]))),
                  ('flags', ','.join(flag_names(seen)) or 'none')]
        stamp = min(start + (int(seconds[index]) + 1) * SECOND_NS - 1, _INT64_MAX)
        times.append(stamp)
        datas.append(encode_diagnostic_array(stamp, [(level, name, message, hardware_id, values)]))
    return times, datas


def process_bag(in_path, out_path, table, options=None, *, wheels=None, overwrite=False,
                progress=None, max_chunk_bytes=limits.MAX_CHUNK_BYTES):
    """
    Run the model over a recorded bag and write inputs plus outputs to a new bag.

    The output is written into a staging folder beside ``out_path`` and moved into place only
    when it is complete (``folder.staged_bag``): a failure, or an interrupt, leaves no partial
    output, and ``overwrite`` replaces an existing bag only once the new one is whole.

    Parameters
    ----------
    in_path, out_path : path-like
        Input bag (folder or .mcap) and output bag folder (refused if it exists, unless
        ``overwrite``).
    table : TireTable
        The lookup table the node would use.
    options : ProcessOptions
        The node's settings.
    wheels : sequence of str, optional
        Namespaces (or wheel_speed topics) to process; default every wheel found.
    overwrite : bool
        Replace ``out_path`` if it exists.
    progress : callable, optional
        Called with one line of text per step.
    max_chunk_bytes : int
        Refuse an input chunk declaring more uncompressed bytes (``limits``).

    Returns
    -------
    dict
        Summary: wheels, messages read and written, seconds, skipped inputs, and
        ``flagged``: the outputs with a flag set (``tire_state.flags`` != 0).

    Raises
    ------
    BagError
        If the input cannot be read (naming the file and byte) or the output written.

    """
    options = options or ProcessOptions()
    say = progress or (lambda _text: None)
    started = time.perf_counter()
    reader = BagReader(in_path, max_chunk_bytes=max_chunk_bytes)
    try:
        try:
            namespaces = wheel_namespaces(reader.topics, wheels, options)
        except BagError as exc:
            raise BagError(f'{in_path}: {exc}') from None
        if not namespaces:
            have = ', '.join(sorted(reader.topics)) or 'none'
            raise BagError(f'{in_path}: no wheel found: need <ns>/wheel_speed (std_msgs/Float64) '
                           f'or <ns>/{JOINT_STATES} (sensor_msgs/JointState) and '
                           f'<ns>/deflection or <ns>/wheel_load (std_msgs/Float64); topics: '
                           f'{have}')
        wheel_inputs = {ns: input_topics(reader.topics, ns, options) for ns in namespaces}
        inputs = [topic for ns in namespaces for topic in wheel_inputs[ns].values()]
        bag = _Inputs(namespaces, wheel_inputs, inputs, reader.read_topics(inputs),
                      {topic: reader.topics[topic].offered_qos_profiles for topic in inputs},
                      {topic: reader.topics[topic].msg_type for topic in inputs})
    finally:
        reader.close()
    count_in = sum(len(bag.raw[t][1]) for t in inputs)
    say(f'read {count_in} input messages of {len(namespaces)} wheel(s) '
        f'in {time.perf_counter() - started:.2f} s')
    summary = {'wheels': namespaces, 'messages_in': count_in, 'messages_out': 0,
               'skipped': {}, 'flagged': 0}
    with folder.staged_bag(out_path, overwrite=overwrite) as staging:
        _write_bag(staging, in_path, table, options, bag, summary, say)
    summary['seconds'] = time.perf_counter() - started
    return summary


@dataclasses.dataclass
class _Inputs:
    """What process read: the wheels, their input topics and the topics' messages."""

    namespaces: list
    wheel_inputs: dict     # ns -> {leaf: topic}
    inputs: list           # every input topic, wheel by wheel
    raw: dict              # topic -> (log times [ns], list of bytes)
    qos: dict              # topic -> offered QoS profiles
    types: dict            # topic -> message type


def _write_bag(bag_dir, in_path, table, options, bag, summary, say):
    """Write the inputs and every wheel's outputs into a new bag at ``bag_dir``."""
    namespaces, wheel_inputs, inputs = bag.namespaces, bag.wheel_inputs, bag.inputs
    raw, qos, types = bag.raw, bag.qos, bag.types
    level = options.compression_level if options.compression != 'none' else None
    with BagWriter(bag_dir, compression=options.compression, compression_level=level,
                   custom_data={'tire_shell_ros.process': f'{in_path}',
                                'tire': table.tire.name, 'loss_law': table.loss_law}) as writer:
        for topic in inputs:
            writer.add_topic(topic, types[topic], qos=qos.get(topic) or None)
            times, datas = raw[topic]
            writer.write_batch(topic, times, datas)
        if options.diagnostics:
            writer.add_topic('/diagnostics', DIAGNOSTICS)
        diagnostics = []
        for ns in namespaces:
            series, joint = {}, None
            for leaf, topic in wheel_inputs[ns].items():
                times, datas = raw[topic]
                order = np.argsort(times, kind='stable')
                datas = [datas[i] for i in order]
                # A malformed message is the sender's fault, as in the node: it gives no
                # output (condition malformed_input) and the bag is processed all the same.
                if types[topic] == JOINT_STATE:
                    stamps_ns, values, found, valid = decode_joint_velocity(
                        datas, options.joint_for(ns), where=topic, strict=False)
                    joint = (stamps_ns, found)
                else:
                    values, valid = decode_float64(datas, where=topic, strict=False)
                series[leaf] = (np.asarray(times, dtype=np.int64)[order], values, valid)
            vertical = 'wheel_load' if 'wheel_load' in series else 'deflection'
            out = wheel_outputs(table, series['wheel_speed'], series[vertical],
                                series.get('inflation_pressure'), options, joint=joint,
                                vertical=vertical)
            stamps, fields = out['stamps_ns'], out['fields']
            frame_id = options.frame_id or f'{ns.strip("/").replace("/", "_")}_wheel'
            force, torque = wrench_values(fields)
            outputs = {
                f'{ns}/tire_wrench': (WRENCH, encode_wrench_stamped(
                    out['header_stamps_ns'], frame_id, force, torque, as_rows=True)),
                f'{ns}/patch_edges': (MULTIARRAY, encode_multiarray(
                    PATCH_FIELDS, patch_rows(fields), as_rows=True)),
                f'{ns}/tire_state': (MULTIARRAY, encode_multiarray(
                    STATE_FIELDS, state_rows(fields), as_rows=True)),
            }
            for topic, (msg_type, datas) in outputs.items():
                writer.add_topic(topic, msg_type)
                writer.write_batch(topic, stamps, datas)
                summary['messages_out'] += len(datas)
            summary['skipped'][ns] = out['skipped']
            summary['flagged'] += int(np.count_nonzero(fields['flags']))
            if options.diagnostics:
                diagnostics.append(diagnostics_messages(ns, out, table.tire.name))
            say(f'{ns or "/"}: {len(stamps)} outputs, skipped {out["skipped"]}')
        for times, datas in diagnostics:
            writer.write_batch('/diagnostics', times, datas)
            summary['messages_out'] += len(datas)
