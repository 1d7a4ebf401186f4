"""
Malformed and oversized input messages reach a live node (issue 17).

Each is the sender's fault: a named condition, cleared by the next good message; the node
stays up and its status returns to OK.

Real nodes in child processes (one per wheel-speed mode); this process publishes the crafted
CDR bytes themselves (rclpy publishes ``bytes`` as a serialized message) and reads the node's
/diagnostics, whose counts say when each message has been taken.
"""

import struct

from diagnostic_msgs.msg import DiagnosticArray
import numpy as np
import psutil
import pytest
from rclpy.serialization import serialize_message
from rosbags.typesys import get_typestore, Stores
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray

from node_harness import diagnostic_statuses, Peer, start_node, status_level, temp_dir
from tire_shell_ros.bag import cdr_scan

JOINT = 'hx_wheel_joint'
TYPESTORE = get_typestore(Stores.ROS2_JAZZY)


def _joint_state(names, velocities):
    return bytes(serialize_message(JointState(name=names, velocity=velocities)))


def _names_count_at(data):
    pos = 16 + struct.unpack_from('<I', data, 12)[0]
    return pos + (-(pos - 4)) % 4


def _huge_count(data):
    bad = bytearray(data)
    struct.pack_into('<I', bad, _names_count_at(data), 0xFFFF_FFF0)
    return bytes(bad)


def _big_endian_joint_state(names, velocities):
    types = TYPESTORE.types
    msg = types['sensor_msgs/msg/JointState'](
        header=types['std_msgs/msg/Header'](
            stamp=types['builtin_interfaces/msg/Time'](sec=0, nanosec=0), frame_id=''),
        name=names, position=np.zeros(0), velocity=np.array(velocities, dtype=np.float64),
        effort=np.zeros(0))
    return bytes(TYPESTORE.serialize_cdr(msg, 'sensor_msgs/msg/JointState',
                                         little_endian=False))


GOOD_JS = _joint_state([JOINT], [40.0])
MALFORMED_JOINT_STATES = {
    'truncated': GOOD_JS[:len(GOOD_JS) // 2],
    'wrong_header': b'\x07\x07\x00\x00' + GOOD_JS[4:],
    'huge_name_count': _huge_count(GOOD_JS),
    'three_bytes': b'\x00\x01\x00',
}
MALFORMED_FLOAT64 = {
    'truncated': bytes(serialize_message(Float64(data=0.02)))[:8],
    'wrong_header': b'\x09\x09\x00\x00' + bytes(serialize_message(Float64(data=0.02)))[4:],
}


class Rig:
    """One node under test, the peer's publishers and what the node reports."""

    def __init__(self, namespace, params):
        self.ns = namespace
        self.node = start_node(temp_dir('tire_shell_hostile_'), namespace, {
            'diagnostics_period': 0.05, 'stale_timeout': 3600.0, **params})
        self.peer = Peer(f'hostile_peer_{namespace.strip("/")}')
        self.joint_states = self.peer.publisher(JointState, f'{namespace}/joint_states', 100)
        self.speed = self.peer.publisher(Float64, f'{namespace}/wheel_speed', 100)
        self.deflection = self.peer.publisher(Float64, f'{namespace}/deflection', 100)
        self.pressure = self.peer.publisher(Float64, f'{namespace}/inflation_pressure', 100)
        self.diagnostics = self.peer.collect(DiagnosticArray, '/diagnostics', 100)
        self.states = self.peer.collect(Float64MultiArray, f'{namespace}/tire_state', 100)
        assert self.peer.wait_for_graph([self.deflection, self.pressure], ['/diagnostics'],
                                        timeout=30.0), self.node.output()

    def statuses(self):
        return diagnostic_statuses(self.diagnostics, f'{self.ns}/tire_shell_node')

    def latest(self):
        statuses = self.statuses()
        if not statuses:
            return None, {}
        return statuses[-1], {kv.key: kv.value for kv in statuses[-1].values}

    def wait_counts(self, key, at_least, timeout=20.0):
        """Wait until the node's status counts ``key`` >= ``at_least``; return that status."""
        def reached():
            status, values = self.latest()
            return status if status is not None and int(values.get(key, -1)) >= at_least \
                else None
        assert self.peer.spin_until(lambda: reached() is not None, timeout), \
            (self.node.output()[-2000:], self.latest()[0])
        return reached()

    def count(self, key):
        self.peer.spin_for(0.0)
        return int(self.latest()[1].get(key, 0))

    def publish_until_counted(self, publisher, data, key):
        """Publish once the graph is proven; wait until the node counted it under ``key``."""
        before = self.count(key)
        publisher.publish(data)
        return self.wait_counts(key, before + 1)

    def settle_good(self, speed_publisher, speed_data):
        """Good deflection then good wheel speed until an OK status follows an output."""
        self.peer.publish_until([(self.deflection, Float64(data=0.02))],
                                lambda: self.count('deflection_received') > 0, timeout=30.0)
        self.publish_until_counted(self.deflection, Float64(data=0.02), 'deflection_received')
        before = self.count('outputs_published')
        assert self.peer.publish_until(
            [(speed_publisher, speed_data)],
            lambda: self.count('outputs_published') > before, timeout=30.0), \
            self.node.output()[-2000:]
        assert self.peer.spin_until(lambda: status_level(self.latest()[0]) == 0, 10.0), \
            self.latest()[0].message

    def close(self):
        self.peer.close()
        code = self.node.stop()
        assert code == 0, self.node.output()[-3000:]


@pytest.fixture(scope='module')
def joint_rig():
    rig = Rig('/hj', {'wheel_speed_source': 'joint_state', 'wheel_joint': JOINT})
    try:
        rig.settle_good(rig.joint_states, GOOD_JS)
        yield rig
    finally:
        rig.close()


@pytest.fixture(scope='module')
def topic_rig():
    rig = Rig('/hf', {})
    try:
        rig.settle_good(rig.speed, Float64(data=40.0))
        yield rig
    finally:
        rig.close()


def _assert_recovers(rig, speed_publisher, speed_data):
    before = rig.count('outputs_published')
    rig.publish_until_counted(rig.deflection, Float64(data=0.02), 'deflection_received')
    speed_publisher.publish(speed_data)
    rig.wait_counts('outputs_published', before + 1)
    assert rig.peer.spin_until(lambda: status_level(rig.latest()[0]) == 0, 10.0), \
        rig.latest()[0].message


@pytest.mark.parametrize('case', sorted(MALFORMED_JOINT_STATES))
def test_a_malformed_joint_state_is_named_and_cleared_by_a_good_one(joint_rig, case):
    rig = joint_rig
    malformed = rig.count('malformed_messages')
    rejected = rig.count('inputs_without_output')
    rig.joint_states.publish(MALFORMED_JOINT_STATES[case])
    status = rig.wait_counts('malformed_messages', malformed + 1)
    status = rig.wait_counts('inputs_without_output', rejected + 1)
    assert status_level(status) == 2
    assert f'malformed JointState on {rig.ns}/joint_states' in status.message
    assert 'internal' not in status.message and 'RMWError' not in status.message
    _assert_recovers(rig, rig.joint_states, GOOD_JS)


@pytest.mark.parametrize('input_name', ['deflection', 'inflation_pressure'])
@pytest.mark.parametrize('case', sorted(MALFORMED_FLOAT64))
def test_a_malformed_float64_is_named_and_cleared_by_a_good_one(topic_rig, input_name, case):
    rig = topic_rig
    publisher = getattr(rig, 'deflection' if input_name == 'deflection' else 'pressure')
    malformed = rig.count('malformed_messages')
    publisher.publish(MALFORMED_FLOAT64[case])
    rig.wait_counts('malformed_messages', malformed + 1)
    rejected = rig.count('inputs_without_output')
    rig.speed.publish(Float64(data=40.0))
    status = rig.wait_counts('inputs_without_output', rejected + 1)
    assert status_level(status) == 2
    assert f'malformed Float64 on {rig.ns}/{input_name}' in status.message, status.message
    if input_name == 'inflation_pressure':
        rig.publish_until_counted(rig.pressure, Float64(data=170_000.0),
                                  'inflation_pressure_received')
    _assert_recovers(rig, rig.speed, Float64(data=40.0))


def test_a_malformed_wheel_speed_gives_no_output_and_is_cleared(topic_rig):
    rig = topic_rig
    rejected = rig.count('inputs_without_output')
    rig.speed.publish(MALFORMED_FLOAT64['truncated'])
    status = rig.wait_counts('inputs_without_output', rejected + 1)
    assert status_level(status) == 2
    assert f'malformed Float64 on {rig.ns}/wheel_speed' in status.message
    _assert_recovers(rig, rig.speed, Float64(data=40.0))


def test_fewer_velocities_than_names_is_a_missing_joint(joint_rig):
    rig = joint_rig
    rejected = rig.count('inputs_without_output')
    rig.joint_states.publish(_joint_state([JOINT, 'other'], []))
    status = rig.wait_counts('inputs_without_output', rejected + 1)
    assert status_level(status) == 2 and f'joint {JOINT!r} has no velocity' in status.message
    _assert_recovers(rig, rig.joint_states, GOOD_JS)


def test_a_big_endian_joint_state_is_read_by_the_validating_path(joint_rig):
    rig = joint_rig
    before = rig.count('outputs_published')
    rig.publish_until_counted(rig.deflection, Float64(data=0.02), 'deflection_received')
    rig.joint_states.publish(_big_endian_joint_state(['a', JOINT], [1.0, 40.0]))
    rig.wait_counts('outputs_published', before + 1)
    assert status_level(rig.latest()[0]) == 0


def test_a_joint_state_of_100000_joints_without_the_wheel_costs_little_memory(joint_rig):
    rig = joint_rig
    names = [f'joint_{i}' for i in range(100_000)]
    huge = _joint_state(names, [1.0] * len(names))
    assert cdr_scan.scan_joint_state(huge, JOINT.encode())[0] == cdr_scan.ABSENT
    process = psutil.Process(rig.node.pid)

    def send(count):
        for _ in range(count):
            rejected = rig.count('inputs_without_output')
            rig.joint_states.publish(huge)
            rig.wait_counts('inputs_without_output', rejected + 1)

    send(10)                                  # DDS grows its fragment buffers once
    before = process.memory_info().rss
    send(60)
    grown_mb = (process.memory_info().rss - before) / 2**20
    status = rig.latest()[0]
    assert f'joint {JOINT!r} has no velocity' in status.message
    assert 'joint_0, joint_1' in status.message and 'joint_99999' not in status.message
    # 60 messages of 2.4 MB: no per-message objects kept (rclpy's lists took up to 100 MB).
    assert grown_mb < 25.0, grown_mb
    _assert_recovers(rig, rig.joint_states, GOOD_JS)
