"""
Offline processing (tire-shell process).

Outputs equal the table at the inputs in effect, every bag it writes reads back with two
independent readers, and it never overwrites.
"""

import os
import pathlib
import subprocess

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
import numpy as np
import pytest
from rclpy.serialization import deserialize_message
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import StoragePlugin, Writer as RosbagsWriter
from rosbags.typesys import get_typestore, Stores

from tire_shell_ros import paths
from tire_shell_ros.bag.cdr import encode_float64
from tire_shell_ros.bag.process import process_bag, ProcessOptions
from tire_shell_ros.bag.tire_messages import (
    decode_multiarray,
    decode_wrench_stamped,
    encode_diagnostic_array,
    encode_multiarray,
    encode_wrench_stamped,
)
from tire_shell_ros.model import Flag
from tire_shell_ros.outputs import PATCH_FIELDS, STATE_FIELDS
from tire_shell_ros.table import default_table

SAMPLE = paths.share_dir() / 'bags' / 'sample_drive'


@pytest.fixture(scope='module')
def table():
    return default_table('bias_ply_7.50x14')


@pytest.fixture(scope='module')
def processed(tmp_path_factory, table):
    out = tmp_path_factory.mktemp('process') / 'out'
    summary = process_bag(SAMPLE, out, table)
    return out, summary


def mcap_files(bag):
    return sorted(pathlib.Path(bag).glob('*.mcap'))


def test_every_message_decodes_with_mcap_crc_checks(processed):
    out, summary = processed
    counts = {}
    for path in mcap_files(out):
        with open(path, 'rb') as stream:
            reader = make_reader(stream, validate_crcs=True, decoder_factories=[DecoderFactory()])
            assert reader.get_header().profile == 'ros2'
            for schema, channel, message, decoded in reader.iter_decoded_messages():
                assert schema.encoding == 'ros2msg' and channel.message_encoding == 'cdr'
                assert decoded is not None
                counts[channel.topic] = counts.get(channel.topic, 0) + 1
    assert sum(counts.values()) == summary['messages_in'] + summary['messages_out']
    for ns in ('/fl', '/fr', '/rl', '/rr'):
        outputs = counts[f'{ns}/wheel_speed'] - summary['skipped'][ns]['no_deflection_yet']
        assert counts[f'{ns}/tire_wrench'] == counts[f'{ns}/tire_state'] == outputs
        assert counts[f'{ns}/patch_edges'] == outputs
    assert counts['/diagnostics'] >= 4 * 55      # once a second per wheel over ~60 s


def test_every_message_decodes_with_rosbags(processed):
    out, summary = processed
    total = 0
    with AnyReader([pathlib.Path(out)], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as r:
        for connection, _timestamp, raw in r.messages():
            message = r.deserialize(raw, connection.msgtype)
            total += 1
            if connection.topic == '/fl/tire_state':
                labels = [d.label for d in message.layout.dim]
                assert labels == list(STATE_FIELDS)
                assert len(message.data) == len(STATE_FIELDS)
    assert total == summary['messages_in'] + summary['messages_out']


def test_outputs_equal_the_table_at_the_inputs_in_effect(processed, table):
    out, _summary = processed
    from tire_shell_ros.bag import BagReader
    with BagReader(out) as reader:
        topics = reader.read_topics(['/rl/wheel_speed', '/rl/deflection', '/rl/tire_state',
                                     '/rl/tire_wrench', '/rl/patch_edges'])
    from tire_shell_ros.bag.cdr import decode_float64
    t_w, omega = topics['/rl/wheel_speed'][0], decode_float64(topics['/rl/wheel_speed'][1])
    t_d, defl = topics['/rl/deflection'][0], decode_float64(topics['/rl/deflection'][1])
    t_s, state_msgs = topics['/rl/tire_state']
    labels, state = decode_multiarray(state_msgs)
    stamps, force, torque = decode_wrench_stamped(topics['/rl/tire_wrench'][1])
    _l, patch = decode_multiarray(topics['/rl/patch_edges'][1])
    assert np.array_equal(stamps, t_s)             # header stamp = log time = input time
    assert set(t_s.tolist()) <= set(t_w.tolist())
    pick = np.searchsorted(t_w, t_s)
    latest = np.searchsorted(t_d, t_s, side='right') - 1
    expected = table.lookup(omega[pick], defl[latest], table.tire.inflation_pressure_Pa)
    column = {name: state[:, i] for i, name in enumerate(labels)}
    for name in ('load_N', 'drag_N', 'theta_fwd', 'theta_aft', 'max_pressure_Pa'):
        np.testing.assert_array_equal(column[name], expected[name])
    np.testing.assert_array_equal(force[:, 2], expected['load_N'])
    np.testing.assert_array_equal(force[:, 0], -expected['drag_N'])
    np.testing.assert_array_equal(torque[:, 1], -expected['moment_Nm'])
    for i, name in enumerate(PATCH_FIELDS):
        np.testing.assert_array_equal(patch[:, i], expected[name])
    assert np.all(column['load_N'] > 0)                     # the sample drive keeps contact
    assert np.all(patch[:, PATCH_FIELDS.index('x_aft_m')] < 0)   # REP 103: aft edge at -x


def test_encoders_match_rclpy_deserialization():
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import WrenchStamped
    from std_msgs.msg import Float64MultiArray
    raw = encode_wrench_stamped([1_700_000_001_250_000_000], 'fl_wheel',
                                [[-12.5, 0.0, 3500.0]], [[0.0, -4.0, 0.0]])[0]
    msg = deserialize_message(raw, WrenchStamped)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (1_700_000_001, 250_000_000)
    assert msg.header.frame_id == 'fl_wheel'
    assert (msg.wrench.force.x, msg.wrench.force.z, msg.wrench.torque.y) == (-12.5, 3500.0, -4.0)
    row = np.arange(len(STATE_FIELDS), dtype=float) * 1.5
    msg = deserialize_message(encode_multiarray(STATE_FIELDS, [row])[0], Float64MultiArray)
    assert [d.label for d in msg.layout.dim] == list(STATE_FIELDS)
    assert [d.size for d in msg.layout.dim] == [1] * len(STATE_FIELDS)
    assert list(msg.data) == row.tolist()
    raw = encode_diagnostic_array(5_000_000_007, [(1, 'tire: fl', 'stale', '/fl',
                                                   [('flags', 'stale_input'), ('n', '3')])])
    msg = deserialize_message(raw, DiagnosticArray)
    assert msg.header.stamp.sec == 5 and msg.header.stamp.nanosec == 7
    status = msg.status[0]
    assert (status.level, status.name, status.message, status.hardware_id) == (
        b'\x01', 'tire: fl', 'stale', '/fl')
    assert [(v.key, v.value) for v in status.values] == [('flags', 'stale_input'), ('n', '3')]


def write_rosbags_input(path, deflections, speeds, times_ns):
    """Write an input bag with the independent rosbags library."""
    typestore = get_typestore(Stores.ROS2_JAZZY)
    Float64 = typestore.types['std_msgs/msg/Float64']
    with RosbagsWriter(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        speed = writer.add_connection('/w/wheel_speed', Float64.__msgtype__, typestore=typestore)
        defl = writer.add_connection('/w/deflection', Float64.__msgtype__, typestore=typestore)
        for t, h, w in zip(times_ns, deflections, speeds):
            writer.write(defl, int(t), typestore.serialize_cdr(Float64(data=float(h)),
                                                              Float64.__msgtype__))
            writer.write(speed, int(t) + 1000, typestore.serialize_cdr(Float64(data=float(w)),
                                                                      Float64.__msgtype__))


def test_rosbags_written_bag_is_processed_and_bad_inputs_are_not_published(tmp_path, table):
    n = 50
    times = 1_000_000_000 + np.arange(n) * 10_000_000
    deflections = np.full(n, 0.022)
    deflections[10] = np.nan          # invalid: no output for the speed sample that uses it
    deflections[20] = -0.01
    speeds = np.linspace(0.0, 80.0, n)
    write_rosbags_input(tmp_path / 'in', deflections, speeds, times)
    summary = process_bag(tmp_path / 'in', tmp_path / 'out', table)
    assert summary['wheels'] == ['/w']
    assert summary['skipped']['/w'] == {'no_deflection_yet': 0, 'stale_deflection': 0,
                                        'invalid_input': 2, 'no_solution': 0,
                                        'malformed_input': 0}
    from tire_shell_ros.bag import BagReader
    with BagReader(tmp_path / 'out') as reader:
        _t, states = reader.read_topic('/w/tire_state')
        _t, diags = reader.read_topic('/diagnostics')
    _labels, state = decode_multiarray(states)
    assert len(state) == n - 2 and np.all(np.isfinite(state))
    from diagnostic_msgs.msg import DiagnosticArray
    levels = [deserialize_message(d, DiagnosticArray).status[0].level for d in diags]
    assert b'\x02' in levels        # the second with the invalid inputs is an ERROR


def test_stale_inputs_follow_the_node(tmp_path, table):
    """A stale deflection stops the output; a stale pressure gives way to the default, flagged."""
    times = 1_000_000_000 + np.arange(40) * 100_000_000       # 10 Hz for 4 s
    from tire_shell_ros.bag import BagWriter
    with BagWriter(tmp_path / 'in') as writer:
        for leaf in ('wheel_speed', 'deflection', 'inflation_pressure'):
            writer.add_topic(f'/w/{leaf}', 'std_msgs/msg/Float64')
        writer.write_batch('/w/deflection', times[:25], encode_float64(np.full(25, 0.02)))
        writer.write_batch('/w/inflation_pressure', times[:1], encode_float64([2.5e5]))
        writer.write_batch('/w/wheel_speed', times + 1, encode_float64(np.full(40, 30.0)))
    summary = process_bag(tmp_path / 'in', tmp_path / 'out', table,
                          ProcessOptions(stale_timeout=1.0))
    # deflection ends at 2.4 s: outputs stop once it is older than 1 s (from 3.4 s + 1 ns)
    assert summary['skipped']['/w'] == {'no_deflection_yet': 0, 'stale_deflection': 6,
                                        'invalid_input': 0, 'no_solution': 0,
                                        'malformed_input': 0}
    from tire_shell_ros.bag import BagReader
    with BagReader(tmp_path / 'out') as reader:
        _t, states = reader.read_topic('/w/tire_state')
    labels, state = decode_multiarray(states)
    flags = state[:, labels.index('flags')].astype(np.int64)
    pressure = state[:, labels.index('pressure_Pa')]
    stale = (flags & int(Flag.STALE_INPUT)) != 0
    assert not stale[:10].any() and stale[10:].all()     # pressure older than 1 s from 1.0 s
    assert np.all(pressure[:10] == 2.5e5)
    assert np.all(pressure[10:] == table.tire.inflation_pressure_Pa)


def test_cli_refuses_to_overwrite_and_overwrites_when_asked(tmp_path, venv_bin, ros_env):
    out = tmp_path / 'out'
    out.mkdir()
    (out / 'keep.txt').write_text('user data')
    cmd = [str(venv_bin / 'tire-shell'), 'process', str(SAMPLE), '-o', str(out),
           '--topics', '/fl']
    refused = subprocess.run(cmd, capture_output=True, text=True, env=ros_env, timeout=300)
    assert refused.returncode == 2 and '--overwrite' in refused.stderr
    assert 'Traceback' not in refused.stderr
    done = subprocess.run(cmd + ['--overwrite'], capture_output=True, text=True, env=ros_env,
                          timeout=300)
    assert done.returncode == 0, done.stderr
    assert 'messages/s' in done.stdout and (out / 'metadata.yaml').is_file()
    assert os.path.exists(out / 'keep.txt')


def test_joint_state_decoder_matches_rclpy_serialization():
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    from tire_shell_ros.bag.cdr import decode_joint_velocity
    from tire_shell_ros.bag.errors import BagFormatError
    msgs = [
        JointState(name=['steer', 'fl_wheel_joint'], position=[0.1, 2.0],
                   velocity=[0.5, 42.25], effort=[1.0]),
        JointState(name=['fl_wheel_joint'], velocity=[]),          # no velocity for it
        JointState(name=['fr_wheel_joint'], velocity=[7.0]),       # not this wheel's joint
        JointState(name=[], velocity=[]),
    ]
    msgs[0].header.stamp.sec, msgs[0].header.stamp.nanosec = 12, 345
    msgs[0].header.frame_id = 'base_link_with_a_long_frame'
    datas = [serialize_message(m) for m in msgs]
    stamps, velocity, found = decode_joint_velocity(datas, 'fl_wheel_joint')
    assert stamps.tolist() == [12_000_000_345, 0, 0, 0]
    assert found.tolist() == [True, False, False, False]
    assert velocity[0] == 42.25 and np.all(np.isnan(velocity[1:]))
    for cut in (3, 9, len(datas[0]) - 20):
        with pytest.raises(BagFormatError, match='message 1 is not a sensor_msgs/JointState'):
            decode_joint_velocity([datas[1], datas[0][:cut]], 'fl_wheel_joint')


def test_joint_state_bag_is_processed_like_the_node(tmp_path, table):
    """A bag recorded in joint_state mode: wheel speed from the joint, stamps carried."""
    typestore = get_typestore(Stores.ROS2_JAZZY)
    JointState = typestore.types['sensor_msgs/msg/JointState']
    Header = typestore.types['std_msgs/msg/Header']
    Time = typestore.types['builtin_interfaces/msg/Time']
    Float64 = typestore.types['std_msgs/msg/Float64']
    n = 40
    times = 2_000_000_000 + np.arange(n) * 10_000_000
    speeds = np.linspace(5.0, 90.0, n)
    stamps = times - 3_000_000                     # the sim's stamps, 3 ms before logging
    stamps[5] = 0                                  # unset stamp: the log time is used
    with RosbagsWriter(tmp_path / 'in', version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        joints = writer.add_connection('/fl/joint_states', JointState.__msgtype__,
                                       typestore=typestore)
        defl = writer.add_connection('/fl/deflection', Float64.__msgtype__, typestore=typestore)
        writer.write(defl, int(times[0]) - 1000, typestore.serialize_cdr(
            Float64(data=0.021), Float64.__msgtype__))
        for k, (t, w, s) in enumerate(zip(times, speeds, stamps)):
            names = ['rr_wheel_joint', 'fl_wheel_joint'] if k != 7 else ['rr_wheel_joint']
            msg = JointState(
                header=Header(stamp=Time(sec=int(s) // 10**9, nanosec=int(s) % 10**9),
                              frame_id=''),
                name=names, position=np.zeros(len(names)),
                velocity=np.array([-1.0, w][:len(names)]), effort=np.zeros(0))
            writer.write(joints, int(t), typestore.serialize_cdr(msg, JointState.__msgtype__))
    summary = process_bag(tmp_path / 'in', tmp_path / 'out', table)
    assert summary['wheels'] == ['/fl']
    assert summary['skipped']['/fl'] == {'no_deflection_yet': 0, 'stale_deflection': 0,
                                         'invalid_input': 0, 'no_solution': 0,
                                         'joint_missing': 1, 'malformed_input': 0}
    from tire_shell_ros.bag import BagReader
    with BagReader(tmp_path / 'out') as reader:
        assert reader.topics['/fl/joint_states'].msg_type == 'sensor_msgs/msg/JointState'
        log_times, wrenches = reader.read_topic('/fl/tire_wrench')
        _t, states = reader.read_topic('/fl/tire_state')
    kept = np.arange(n) != 7
    np.testing.assert_array_equal(np.asarray(log_times), times[kept])
    header, force, _torque = decode_wrench_stamped(wrenches)
    expected_stamps = np.where(stamps == 0, times, stamps)[kept]
    np.testing.assert_array_equal(header, expected_stamps)
    expected = table.lookup(speeds[kept], np.full(kept.sum(), 0.021))
    np.testing.assert_allclose(force[:, 2], expected['load_N'], rtol=1e-12)
    labels, state = decode_multiarray(states)
    np.testing.assert_allclose(state[:, labels.index('omega_rad_s')], speeds[kept])
