"""
Live and offline follow one output policy (``output_policy``): the same inputs give the same.

A real ``tire_shell_node`` in a child process, on simulated time that this test drives through
``/clock``, records what it receives and publishes. Each step of the sequence below sits in a
second of its own and ends with one wheel-speed message, so the node's status right after that
message and ``tire-shell process``'s status for that second describe the same input. The
recorded bag then goes through ``process_bag``, and the test asserts:

- the same outputs, byte for byte, with the same log times and stamps;
- the same level for every step, each bad-input case of the README's table included, and the
  level ``output_policy.CONDITIONS`` gives the condition the step is built to raise;
- the same status name.

Every wait is on a condition: the node's /diagnostics stamp (its clock) and its message counts.
"""

import math

from diagnostic_msgs.msg import DiagnosticArray
import numpy as np
import pytest
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from node_harness import diagnostic_statuses, Peer, start_node, status_level, temp_dir
from tire_shell_ros import output_policy
from tire_shell_ros.bag import BagReader
from tire_shell_ros.bag.process import process_bag, ProcessOptions
from tire_shell_ros.bag.tire_messages import decode_multiarray, decode_wrench_stamped
from tire_shell_ros.table import default_table

NS = '/pt'
JOINT = 'pt_wheel_joint'
T0_NS = 1_000 * 1_000_000_000
STALE_TIMEOUT_S = 0.5
GOOD_H = 0.02            # [m]
GOOD_OMEGA = 60.0        # [rad/s], below the bias-ply tire's critical speed
PAST_CRITICAL = 100.0    # [rad/s], about 120 km/h: past it

# (name, expected condition or None, [(offset s, input, value)]): each step's messages, in
# order, at T0 + step + offset; the last is the wheel speed that triggers the evaluation.
TOPIC_STEPS = [
    ('waiting', 'waiting', [(0.0, 'speed', GOOD_OMEGA)]),
    ('ok', None, [(0.0, 'deflection', GOOD_H), (0.0, 'speed', GOOD_OMEGA)]),
    ('speed_nan', 'not_finite', [(0.0, 'deflection', GOOD_H), (0.0, 'speed', math.nan)]),
    ('negative', 'negative_deflection', [(0.0, 'deflection', -0.01),
                                         (0.0, 'speed', GOOD_OMEGA)]),
    ('deflection_inf', 'not_finite', [(0.0, 'deflection', math.inf),
                                      (0.0, 'speed', GOOD_OMEGA)]),
    ('stale', 'stale', [(0.0, 'deflection', GOOD_H), (0.7, 'speed', GOOD_OMEGA)]),
    ('out_of_table', 'out_of_table', [(0.0, 'deflection', GOOD_H), (0.0, 'speed', 2_000.0)]),
    ('past_critical', 'model_flags', [(0.0, 'deflection', GOOD_H),
                                      (0.0, 'speed', PAST_CRITICAL)]),
    ('reversed', None, [(0.0, 'deflection', GOOD_H), (0.0, 'speed', -GOOD_OMEGA)]),
    ('no_contact', 'model_flags', [(0.0, 'deflection', 0.0), (0.0, 'speed', GOOD_OMEGA)]),
    ('good_again', None, [(0.0, 'deflection', GOOD_H), (0.0, 'speed', GOOD_OMEGA)]),
    # Last: once a pressure message came, it stays in effect (stale from then on).
    ('pressure_invalid', 'pressure_invalid', [(0.0, 'pressure', -5.0),
                                              (0.0, 'deflection', GOOD_H),
                                              (0.0, 'speed', GOOD_OMEGA)]),
    ('pressure_topic', None, [(0.0, 'pressure', 180_000.0), (0.0, 'deflection', GOOD_H),
                              (0.0, 'speed', GOOD_OMEGA)]),
    ('pressure_stale', 'pressure_stale', [(0.0, 'deflection', GOOD_H),
                                          (0.0, 'speed', GOOD_OMEGA)]),
]
JOINT_STEPS = [
    ('ok', None, [(0.0, 'deflection', GOOD_H), (0.0, 'joints', ([JOINT], [GOOD_OMEGA]))]),
    ('joint_missing', 'joint_missing', [(0.0, 'deflection', GOOD_H),
                                        (0.0, 'joints', (['other_joint'], [GOOD_OMEGA]))]),
    ('no_velocity', 'joint_missing', [(0.0, 'deflection', GOOD_H),
                                      (0.0, 'joints', ([JOINT], []))]),
    ('joint_missing_and_stale', 'stale', [(0.0, 'deflection', GOOD_H),
                                          (0.7, 'joints', (['other_joint'], [1.0]))]),
    ('speed_nan', 'not_finite', [(0.0, 'deflection', GOOD_H),
                                 (0.0, 'joints', ([JOINT], [math.nan]))]),
    ('good_again', None, [(0.0, 'deflection', GOOD_H), (0.0, 'joints', ([JOINT], [GOOD_OMEGA]))]),
]


# vertical_input: load, the load in place of the deflection (the table reaches about 5 kN at
# GOOD_OMEGA; 1e6 N is beyond it, 100 N below the viscous law's jump at the contact onset).
GOOD_LOAD = 3000.0
MALFORMED_FLOAT64 = b'\x00\x01\x00\x00\x00\x00'       # a header and 2 of 8 value bytes
LOAD_STEPS = [
    ('waiting', 'waiting', [(0.0, 'speed', GOOD_OMEGA)]),
    ('ok', None, [(0.0, 'load', GOOD_LOAD), (0.0, 'speed', GOOD_OMEGA)]),
    ('load_nan', 'not_finite', [(0.0, 'load', math.nan), (0.0, 'speed', GOOD_OMEGA)]),
    ('negative', 'negative_load', [(0.0, 'load', -10.0), (0.0, 'speed', GOOD_OMEGA)]),
    ('zero', 'model_flags', [(0.0, 'load', 0.0), (0.0, 'speed', GOOD_OMEGA)]),
    ('beyond_table', 'out_of_table', [(0.0, 'load', 1.0e6), (0.0, 'speed', GOOD_OMEGA)]),
    ('below_the_jump', 'out_of_table', [(0.0, 'load', 100.0), (0.0, 'speed', GOOD_OMEGA)]),
    ('stale', 'stale', [(0.0, 'load', GOOD_LOAD), (0.7, 'speed', GOOD_OMEGA)]),
    ('malformed_load', 'malformed_input', [(0.0, 'load', MALFORMED_FLOAT64),
                                           (0.0, 'speed', GOOD_OMEGA)]),
    ('malformed_speed', 'malformed_input', [(0.0, 'load', GOOD_LOAD),
                                            (0.0, 'speed', MALFORMED_FLOAT64)]),
    ('reversed', None, [(0.0, 'load', GOOD_LOAD), (0.0, 'speed', -GOOD_OMEGA)]),
    ('good_again', None, [(0.0, 'load', GOOD_LOAD), (0.0, 'speed', GOOD_OMEGA)]),
]

# The node's key values that count each input it received.
RECEIVED = {'deflection': 'deflection_received', 'load': 'wheel_load_received',
            'pressure': 'inflation_pressure_received'}


def _key_values(status):
    return {kv.key: kv.value for kv in status.values}


class LiveRun:
    """The node under test, the peer that drives it, and what the node said after each step."""

    def __init__(self, log_dir, mode):
        self.mode = mode
        params = {'use_sim_time': True, 'stale_timeout': STALE_TIMEOUT_S, 'record': True,
                  'record_path': str(log_dir / 'live'), 'diagnostics_period': 0.05}
        if mode == 'joint_state':
            params.update(wheel_speed_source='joint_state', wheel_joint=JOINT)
        if mode == 'load':
            params.update(vertical_input='load')
        self.bag = log_dir / 'live'
        self.node = start_node(log_dir, NS, params)
        self.peer = Peer('parity_peer')
        peer = self.peer
        self.clock = peer.publisher(Clock, '/clock')
        self.pubs = {
            'deflection': peer.publisher(Float64, f'{NS}/deflection', 100),
            'load': peer.publisher(Float64, f'{NS}/wheel_load', 100),
            'pressure': peer.publisher(Float64, f'{NS}/inflation_pressure', 100),
            'speed': peer.publisher(Float64, f'{NS}/wheel_speed', 100),
            'joints': peer.publisher(JointState, f'{NS}/joint_states', 100),
        }
        self.diagnostics = peer.collect(DiagnosticArray, '/diagnostics', 100)
        self.sent = {'deflection': 0, 'load': 0, 'pressure': 0, 'speed': 0}
        speed_pub = self.pubs['joints' if mode == 'joint_state' else 'speed']
        vertical_pub = self.pubs['load' if mode == 'load' else 'deflection']
        assert peer.wait_for_graph([self.clock, vertical_pub, self.pubs['pressure'],
                                    speed_pub], ['/diagnostics'], timeout=30.0), \
            self.node.output()

    def _statuses(self):
        return diagnostic_statuses(self.diagnostics, f'{NS}/tire_shell_node')

    def set_clock(self, t_ns):
        """Publish /clock = ``t_ns`` until the node's /diagnostics carry that time."""
        msg = Clock()
        msg.clock.sec, msg.clock.nanosec = divmod(t_ns, 1_000_000_000)

        def reached():
            return any(s for a in self.diagnostics for s in a.status
                       if a.header.stamp.sec * 1_000_000_000 + a.header.stamp.nanosec >= t_ns)
        assert self.peer.publish_until([(self.clock, msg)], reached, timeout=20.0), \
            self.node.output()

    def _latest_values(self):
        statuses = self._statuses()
        return _key_values(statuses[-1]) if statuses else {}

    def send(self, kind, value):
        """Publish one input; a deflection or pressure is waited for until the node has it."""
        if kind == 'joints':
            names, velocities = value
            self.pubs['joints'].publish(JointState(name=names, velocity=velocities))
            self.sent['speed'] += 1
            return
        # bytes go out as they are: a malformed message, crafted by the step.
        self.pubs[kind].publish(value if isinstance(value, bytes) else Float64(data=value))
        self.sent[kind] += 1
        if kind != 'speed':
            # Topics do not keep an order between them: the wheel speed that follows must
            # find this value in the node.
            key = RECEIVED[kind]
            assert self.peer.spin_until(
                lambda: int(self._latest_values().get(key, 0)) == self.sent[kind],
                timeout=20.0), self.node.output()

    def status_after_inputs(self):
        """Return the first status whose counts show every wheel speed sent so far evaluated."""
        def current():
            for status in reversed(self._statuses()):
                values = _key_values(status)
                done = (int(values['outputs_published'])
                        + int(values['inputs_without_output']))
                if done == self.sent['speed'] and all(
                        int(values.get(key, 0)) == self.sent[kind]
                        for kind, key in RECEIVED.items()):
                    return status
            return None

        assert self.peer.spin_until(lambda: current() is not None, timeout=20.0), \
            (self.node.output(), [s.message for s in self._statuses()[-3:]])
        return current()

    def close(self):
        code = self.node.stop()
        self.peer.close()
        assert code == 0, self.node.output()


def _offline_levels(bag):
    """Return {second index: (level, status name)} from a processed bag's /diagnostics."""
    out = {}
    with BagReader(bag) as reader:
        times, datas = reader.read_topics(['/diagnostics'])['/diagnostics']
    for stamp, data in zip(times, datas):
        status = deserialize_message(bytes(data), DiagnosticArray).status[0]
        out[int((int(stamp) - T0_NS) // 1_000_000_000)] = (status_level(status), status.name)
    return out


def _raw(bag, topic):
    """Return [(log time, CDR bytes)] of ``topic`` in ``bag``."""
    with BagReader(bag) as reader:
        times, datas = reader.read_topics([topic])[topic]
    return [(int(t), bytes(d)) for t, d in zip(times, datas)]


def _outputs(bag):
    """Return the wheel's outputs: log times and decoded values of its three output topics."""
    topics = [f'{NS}/tire_wrench', f'{NS}/patch_edges', f'{NS}/tire_state']
    with BagReader(bag) as reader:
        raw = reader.read_topics([t for t in topics if t in reader.topics])
    empty = (np.zeros(0, dtype=np.int64), [])
    times = {topic: np.asarray(raw.get(topic, empty)[0], dtype=np.int64) for topic in topics}
    stamps, force, torque = decode_wrench_stamped(raw.get(topics[0], empty)[1])
    values = {'wrench_stamp_ns': stamps, 'force': force, 'torque': torque}
    for topic in topics[1:]:
        labels, rows = decode_multiarray(raw.get(topic, empty)[1])
        values[topic] = (list(labels), rows)
    frame_ids = {bytes(d)[16:16 + bytes(d)[12]] for d in raw.get(topics[0], empty)[1]}
    return times, values, frame_ids


@pytest.mark.parametrize('mode, steps', [('topic', TOPIC_STEPS), ('joint_state', JOINT_STEPS),
                                         ('load', LOAD_STEPS)],
                         ids=['topic', 'joint_state', 'load'])
def test_live_and_offline_agree_on_outputs_levels_and_names(mode, steps):
    log_dir = temp_dir('tire_shell_parity_')
    live = LiveRun(log_dir, mode)
    seen = []
    try:
        for index, (name, _condition, messages) in enumerate(steps):
            for offset_s, kind, value in messages:
                live.set_clock(T0_NS + index * 1_000_000_000 + int(offset_s * 1e9))
                live.send(kind, value)
            status = live.status_after_inputs()
            seen.append((name, status_level(status), status.name, status.message))
    finally:
        live.close()

    offline = log_dir / 'offline'
    table = default_table('bias_ply_7.50x14', 'viscous')
    process_bag(live.bag, offline, table, ProcessOptions(
        stale_timeout=STALE_TIMEOUT_S, frame_id='wheel', wheel_joint=JOINT,
        vertical_input='load' if mode == 'load' else 'deflection'))

    # The same outputs, byte for byte (both are encoded from bag.tire_messages' templates),
    # at the same log times, and so value for value.
    for topic in (f'{NS}/tire_wrench', f'{NS}/patch_edges', f'{NS}/tire_state'):
        assert _raw(offline, topic) == _raw(live.bag, topic), topic
    live_times, live_values, live_frames = _outputs(live.bag)
    offline_times, offline_values, offline_frames = _outputs(offline)
    assert len(live_times[f'{NS}/tire_state']), 'the sequence published nothing'
    for topic, times in live_times.items():
        np.testing.assert_array_equal(offline_times[topic], times, err_msg=topic)
    for key, value in live_values.items():
        if isinstance(value, tuple):
            assert offline_values[key][0] == value[0], key
            np.testing.assert_array_equal(offline_values[key][1], value[1], err_msg=key)
        else:
            np.testing.assert_array_equal(offline_values[key], value, err_msg=key)
    assert offline_frames == live_frames == {b'wheel\x00'}

    # The same level per step, as the policy says; the same status name.
    levels = _offline_levels(offline)
    expected_name = output_policy.status_name(output_policy.node_fqn(NS))
    for index, (name, level, status_name, message) in enumerate(seen):
        condition = steps[index][1]
        expected = output_policy.OK if condition is None else output_policy.level_of(condition)
        assert level == expected, (name, message)
        assert levels[index] == (level, status_name), (name, message, levels[index])
        assert status_name == expected_name
        if condition is not None:
            assert condition in output_policy.CONDITIONS
