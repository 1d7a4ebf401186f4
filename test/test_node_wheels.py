"""
The wheels in one process (``tire_shell_wheels``) and the node's serialized-input path.

- The CDR readers (``bag.cdr``) against an independent serializer (rosbags, which writes
  the bytes a DDS publisher sends): same stamp and velocity, or None (then the node takes the
  object path), never a wrong value.
- The callbacks on serialized messages give exactly the outputs, statuses and counters of the
  callbacks on message objects (hypothesis sequences, node in this process).
- ``tire_shell_wheels`` started as the launch file's ``one_process`` mode starts it: four
  nodes ``/<wheel>/tire_shell_node`` in one child process, each with its own section of the
  one params file, answering on its own topics; Ctrl-C ends it cleanly. A global ``__ns``
  remap is refused.
- The launch file's description (with stand-ins for the ``launch`` package, which is not
  installable here) starts ``process_settings`` of the mode asked for.
"""

import signal
import struct
import subprocess
import sys
import types

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from hypothesis import given, HealthCheck, settings, strategies as st
import numpy as np
import pytest
import rclpy
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.typesys import get_typestore, Stores
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray

from node_harness import (
    diagnostic_statuses,
    launch_file_path,
    launch_processes,
    load_launch_module,
    node_script,
    Peer,
    ros_env,
    temp_dir,
)
from tire_shell_ros.bag import cdr
from tire_shell_ros.node import tire_shell_node

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
_JS = TYPESTORE.types['sensor_msgs/msg/JointState']
_HEADER = TYPESTORE.types['std_msgs/msg/Header']
_TIME = TYPESTORE.types['builtin_interfaces/msg/Time']
_F64 = TYPESTORE.types['std_msgs/msg/Float64']

names = st.lists(st.text(st.sampled_from('abz_0é'), max_size=9), max_size=5)
doubles = st.lists(st.floats(allow_nan=False, width=64), max_size=5)


def _rosbags_joint_state(sec, nanosec, frame_id, joint_names, position, velocity, effort):
    msg = _JS(header=_HEADER(stamp=_TIME(sec=sec, nanosec=nanosec), frame_id=frame_id),
              name=list(joint_names), position=np.array(position, dtype=np.float64),
              velocity=np.array(velocity, dtype=np.float64),
              effort=np.array(effort, dtype=np.float64))
    return bytes(TYPESTORE.serialize_cdr(msg, 'sensor_msgs/msg/JointState'))


@settings(max_examples=300, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(0, 999_999_999), st.text('fxy', max_size=7),
       names, doubles, doubles, doubles, st.text(st.sampled_from('abz_0é'), max_size=9))
def test_joint_state_reader_matches_an_independent_serializer(
        sec, nanosec, frame_id, joint_names, position, velocity, effort, joint):
    data = _rosbags_joint_state(sec, nanosec, frame_id, joint_names, position, velocity, effort)
    found = cdr.read_joint_velocity(data, joint.encode())
    if joint in joint_names and joint_names.index(joint) < len(velocity):
        assert found == (sec, nanosec, velocity[joint_names.index(joint)])
    else:
        assert found is None
    # What rclpy's serialize_message returns may carry spare bytes: read right, or not at all.
    padded = serialize_message(deserialize_message(data, JointState))
    assert cdr.read_joint_velocity(padded, joint.encode()) in (found, None)
    # Big endian (or anything not plain little-endian CDR) goes the object path.
    assert cdr.read_joint_velocity(b'\x00\x00' + data[2:], joint.encode()) is None
    # A truncated message is never read.
    for cut in (0, 4, len(data) // 2, len(data) - 4):
        assert cdr.read_joint_velocity(data[:cut], joint.encode()) is None


@given(st.floats(width=64))
def test_float64_reader_matches_an_independent_serializer(value):
    data = bytes(TYPESTORE.serialize_cdr(_F64(data=value), 'std_msgs/msg/Float64'))
    read = cdr.read_float64(data)
    assert read == value or (read != read and value != value)
    assert cdr.read_float64(b'\x00\x00\x00\x00' + struct.pack('>d', value)) is None
    assert cdr.read_float64(data[:8]) is None


# --------------------------------------------------- serialized path == object path, in-process
class _Collector:
    """Stands in for a publisher: keeps each message as its CDR round trip (what goes out)."""

    def __init__(self):
        self.messages = []

    def publish(self, msg):
        # Outputs go out as CDR bytes: kept as they are. For /diagnostics (a message object),
        # repr of the statuses: every field, NaN equal to NaN (its header has the wall clock).
        if isinstance(msg, bytes):
            self.messages.append(msg)
            return
        back = deserialize_message(serialize_message(msg), type(msg))
        self.messages.append(repr(back.status if isinstance(back, DiagnosticArray) else back))

    def get_subscription_count(self):
        return 1


@pytest.fixture(scope='module')
def rig():
    context = rclpy.Context()
    rclpy.init(context=context)
    node = tire_shell_node.TireShellNode(
        context=context, namespace='/cdr', parameter_overrides=[
            Parameter('wheel_speed_source', value='joint_state'),
            Parameter('wheel_joint', value='cdr_wheel_joint'),
            Parameter('stale_timeout', value=0.5)])
    try:
        yield node
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)


def _reset(node, clock_ns):
    for entry in node.inputs.values():
        entry.value, entry.received_ns, entry.stamp, entry.count = None, None, None, 0
    node.health = tire_shell_node.diagnostics.Health()
    node.published = node.rejected = 0
    node.last_result = None
    node._now_ns = lambda: clock_ns[0]
    node._last_status, node._last_status_wall, node._checked_version = None, 0.0, None
    collectors = [_Collector() for _ in range(4)]
    node.wrench_pub, node.patch_pub, node.state_pub, node.diagnostics_pub = collectors
    return collectors


def _run(node, sequence, serialized):
    clock_ns = [1_800_000_000_000_000_000]
    collectors = _reset(node, clock_ns)
    for kind, value in sequence:
        clock_ns[0] += int(value * 1e9) if kind == 'advance_s' else 1_000_000
        if kind == 'deflection' or kind == 'inflation_pressure':
            getattr(node, f'on_{kind}_cdr')(serialize_message(Float64(data=value)))
        elif kind == 'joint_state':
            joint_names, velocity, (sec, nanosec) = value
            if serialized:
                node.on_joint_state_cdr(_rosbags_joint_state(sec, nanosec, '', joint_names, [],
                                                             velocity, []))
            else:
                # The validating path: the message object the node builds when its CDR reader
                # declines (big endian, no velocity for the joint).
                msg = JointState(name=joint_names, velocity=velocity)
                msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
                node._take_joint_state(msg, node._now_ns())
    return ([c.messages for c in collectors], node.published, node.rejected,
            node.health.summary())


speeds = st.one_of(st.floats(width=64), st.floats(-150.0, 150.0))
sequences = st.lists(st.one_of(
    st.tuples(st.just('deflection'), st.one_of(st.floats(width=64), st.floats(0.0, 0.06))),
    st.tuples(st.just('inflation_pressure'), st.floats(50_000.0, 400_000.0)),
    st.tuples(st.just('joint_state'), st.tuples(
        st.lists(st.sampled_from(['cdr_wheel_joint', 'other']), max_size=3),
        st.lists(speeds, max_size=3),
        st.tuples(st.integers(0, 2**31 - 1), st.integers(0, 999_999_999)))),
    st.tuples(st.just('advance_s'), st.sampled_from([0.01, 0.6]))), min_size=1, max_size=15)


@settings(max_examples=120, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(sequences)
def test_serialized_inputs_give_exactly_the_object_path_outputs(rig, sequence):
    original_time = tire_shell_node.time
    try:
        runs = []
        for serialized in (True, False):
            # The diagnostics throttle reads the wall clock: a fake one that moves a second
            # per reading, the same for both runs.
            wall = iter(range(1000, 10**9))
            tire_shell_node.time = types.SimpleNamespace(monotonic=lambda: float(next(wall)))
            runs.append(_run(rig, sequence, serialized))
        assert runs[0] == runs[1]
    finally:
        tire_shell_node.time = original_time


# ---------------------------------------------------------------- tire_shell_wheels, live
def test_one_process_hosts_the_four_wheels_of_the_params_file():
    module = load_launch_module()
    params_file = launch_file_path().parent.parent / 'config' / 'params.yaml'
    [settings_] = module.process_settings(str(params_file), mode='one_process')
    assert settings_['executable'] == 'tire_shell_wheels'
    assert settings_['wheels'] == module.WHEELS
    assert not any('__ns' in a for a in module.command_arguments(settings_))
    log_dir = temp_dir()
    processes = launch_processes(params_file, log_dir, 'one_process')
    assert list(processes) == ['wheels']
    process = processes['wheels']
    peer = Peer()
    try:
        diagnostics = peer.collect(DiagnosticArray, '/diagnostics')
        frames = {}
        for wheel in module.WHEELS:
            wrenches = peer.collect(WrenchStamped, f'/{wheel}/tire_wrench')
            states = peer.collect(Float64MultiArray, f'/{wheel}/tire_state')
            speed = peer.publisher(Float64, f'/{wheel}/wheel_speed')
            deflection = peer.publisher(Float64, f'/{wheel}/deflection')
            assert peer.wait_for_graph(publishers=[speed, deflection],
                                       topics=[f'/{wheel}/tire_wrench'], timeout=60.0), \
                process.output()
            assert peer.publish_until([(deflection, Float64(data=0.02)),
                                       (speed, Float64(data=30.0))],
                                      lambda: wrenches and states, timeout=60.0), \
                process.output()
            frames[wheel] = wrenches[-1].header.frame_id
        # One params file: /** for all, each wheel's own section for its frame_id.
        assert frames == {w: f'{w}_wheel' for w in module.WHEELS}
        found = set(peer.node.get_node_names_and_namespaces())
        assert {('tire_shell_node', f'/{w}') for w in module.WHEELS} <= found
        assert peer.spin_until(lambda: all(
            diagnostic_statuses(diagnostics, f'/{w}/tire_shell_node') for w in module.WHEELS),
            5.0)
    finally:
        peer.close()
        code = process.stop(signal.SIGINT)
    assert code == 0, process.output()
    assert 'Traceback' not in process.output()


@pytest.mark.parametrize('args, words', [
    (['--ros-args', '-r', '__ns:=/car'], '--wheels'),
    (['--wheels', 'fl,fl', '--ros-args'], 'twice'),
    (['--wheels', 'f-l', '--ros-args'], 'namespace'),
])
def test_wheels_refuses_what_would_merge_or_break_the_wheels(args, words):
    result = subprocess.run([node_script('tire_shell_wheels'), *args], capture_output=True,
                            text=True, env=ros_env(), timeout=120)
    assert result.returncode == 2, result.stderr
    assert words in result.stderr
    assert 'Traceback' not in result.stderr


# ----------------------------------------------------------------------- the launch file
def _stand_in_launch_packages(monkeypatch):
    """Minimal stand-ins for launch and launch_ros: record what the description builds."""
    def recorder(kind):
        class Action:
            def __init__(self, *args, **kwargs):
                self.kind, self.args, self.kwargs = kind, args, kwargs
        return Action

    class Substitution:
        def __init__(self, name):
            self.name = name

        def perform(self, context):
            return context[self.name]

    modules = {
        'launch': types.SimpleNamespace(LaunchDescription=recorder('description')),
        'launch.actions': types.SimpleNamespace(DeclareLaunchArgument=recorder('argument'),
                                                OpaqueFunction=recorder('opaque')),
        'launch.substitutions': types.SimpleNamespace(LaunchConfiguration=Substitution,
                                                      PathJoinSubstitution=recorder('path')),
        'launch_ros': types.SimpleNamespace(),
        'launch_ros.actions': types.SimpleNamespace(Node=recorder('node')),
        'launch_ros.substitutions': types.SimpleNamespace(FindPackageShare=recorder('share')),
    }
    for name, module in modules.items():
        monkeypatch.setitem(sys.modules, name, module)


def test_launch_file_offers_one_process_and_per_wheel(monkeypatch):
    module = load_launch_module()
    _stand_in_launch_packages(monkeypatch)
    description = module.generate_launch_description()
    arguments = {a.args[0]: a.kwargs for a in description.args[0] if a.kind == 'argument'}
    assert set(arguments) == {'params_file', 'mode'}
    assert arguments['mode']['default_value'] == module.DEFAULT_MODE
    assert set(arguments['mode']['choices']) == set(module.MODES) == {'one_process', 'per_wheel'}
    [opaque] = [a for a in description.args[0] if a.kind == 'opaque']
    for mode in module.MODES:
        context = {'params_file': '/p.yaml', 'mode': mode}
        nodes = opaque.kwargs['function'](context, *opaque.kwargs['args'])
        expected = module.process_settings('/p.yaml', mode=mode)
        assert [(n.kwargs['executable'], n.kwargs['namespace'], n.kwargs['name'],
                 n.kwargs['arguments'], n.kwargs['parameters']) for n in nodes] == [
            (s['executable'], s['namespace'], s['name'], s['arguments'], s['params_files'])
            for s in expected]
    per_wheel = module.process_settings('/p.yaml', mode='per_wheel')
    assert [s['namespace'] for s in per_wheel] == list(module.WHEELS)
    assert [module.ros_arguments(s) for s in per_wheel] == [
        module.ros_arguments(s) for s in module.wheel_node_settings('/p.yaml')]
    with pytest.raises(ValueError, match='mode'):
        module.process_settings('/p.yaml', mode='container')
