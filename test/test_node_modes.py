"""
tire_shell_node set-ups beyond the defaults, each with its own child node.

Namespace and remapping, JointState input, sim time, rate mode, recording (and a failing
disk), start-up errors, and the launch file's four wheels.

The nodes of this module start together (one start-up cost) and each test talks to its own.
"""

import pathlib
import resource
import signal

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
import pytest
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray

from node_harness import (
    diagnostic_statuses,
    launch_file_path,
    launch_wheels,
    load_launch_module,
    Peer,
    start_node,
    status_level,
    temp_dir,
)
from tire_shell_ros.bag import BagReader
from tire_shell_ros.outputs import STATE_FIELDS


def _limit_file_size():
    """Child set-up: files may not grow past 6 kB (a full disk), and SIGXFSZ is ignored."""
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    resource.setrlimit(resource.RLIMIT_FSIZE, (6000, 6000))


@pytest.fixture(scope='module')
def setup():
    log_dir = temp_dir()
    existing = log_dir / 'existing_bag'
    existing.mkdir()
    (existing / 'keep.txt').write_text('a user bag')
    nodes = {
        'remap': start_node(log_dir, namespace='/rm',
                            remaps=[('wheel_speed', 'omega_cmd'), ('tire_wrench', 'wrench_out')]),
        'joint': start_node(log_dir, namespace='/js', params={
            'wheel_speed_source': 'joint_state', 'joint_state_topic': '/joint_states',
            'wheel_joint': 'js_wheel_joint', 'stale_timeout': 30.0}),
        'sim': start_node(log_dir, namespace='/st', params={'use_sim_time': True}),
        'rate': start_node(log_dir, namespace='/rt', params={
            'publish_mode': 'rate', 'publish_rate': 20.0, 'stale_timeout': 30.0}),
        'record': start_node(log_dir, namespace='/rec', params={
            'record': True, 'record_path': str(existing), 'stale_timeout': 30.0}),
        'record_int': start_node(log_dir, namespace='/ri', params={
            'record': True, 'record_path': str(log_dir / 'ctrl_c_bag'), 'stale_timeout': 30.0}),
        'full_disk': start_node(log_dir, namespace='/fd', cwd=log_dir, params={
            'record': True, 'record_path': str(log_dir / 'full_disk_bag'),
            'stale_timeout': 30.0},
            preexec_fn=_limit_file_size),
    }
    peer = Peer()
    try:
        yield {'peer': peer, 'nodes': nodes, 'log_dir': log_dir, 'existing': existing}
    finally:
        peer.close()
        for node in nodes.values():
            node.stop()


def _drive(peer, ns, speed_pub, speed_msg, predicate, deflection_m=0.02):
    """Publish a deflection and a speed message until ``predicate()`` (the graph is matched)."""
    deflection = peer.publisher(Float64, f'{ns}/deflection')
    done = peer.publish_until([(deflection, Float64(data=deflection_m)), (speed_pub, speed_msg)],
                              predicate, timeout=60.0)
    # Let the outputs of repeated sends still in flight arrive before a test clears its lists.
    peer.spin_for(0.3)
    return done


def _statuses(peer, node_name):
    return diagnostic_statuses(peer.received.get('/diagnostics', []), node_name)


def test_namespace_and_remapping(setup):
    peer = setup['peer']
    wrenches = peer.collect(WrenchStamped, '/rm/wrench_out')
    states = peer.collect(Float64MultiArray, '/rm/tire_state')
    speed = peer.publisher(Float64, '/rm/omega_cmd')
    assert peer.wait_for_graph(publishers=[speed], topics=['/rm/wrench_out'], timeout=60.0), \
        setup['nodes']['remap'].output()
    assert _drive(peer, '/rm', speed, Float64(data=25.0), lambda: wrenches and states)
    assert dict(zip(STATE_FIELDS, states[-1].data))['omega_rad_s'] == pytest.approx(25.0)
    assert peer.node.count_publishers('/rm/tire_wrench') == 0


def test_joint_state_mode_carries_the_stamp(setup):
    peer = setup['peer']
    wrenches = peer.collect(WrenchStamped, '/js/tire_wrench')
    states = peer.collect(Float64MultiArray, '/js/tire_state')
    diagnostics = peer.collect(DiagnosticArray, '/diagnostics')
    joints = peer.publisher(JointState, '/joint_states')
    assert peer.wait_for_graph(publishers=[joints], topics=['/js/tire_wrench'], timeout=60.0)
    msg = JointState(name=['other_joint', 'js_wheel_joint'], velocity=[3.0, 33.0])
    msg.header.stamp.sec, msg.header.stamp.nanosec = 1234, 567000
    assert _drive(peer, '/js', joints, msg, lambda: wrenches and states)
    assert (wrenches[-1].header.stamp.sec, wrenches[-1].header.stamp.nanosec) == (1234, 567000)
    assert dict(zip(STATE_FIELDS, states[-1].data))['omega_rad_s'] == pytest.approx(33.0)
    # A JointState without the wheel's joint: ERROR naming the joint, no output.
    wrenches.clear()
    diagnostics.clear()
    joints.publish(JointState(name=['other_joint'], velocity=[1.0]))

    def error():
        return [s for s in _statuses(peer, '/js/tire_shell_node')
                if status_level(s) == 2 and 'js_wheel_joint' in s.message]
    assert peer.spin_until(error, 5.0)
    assert 'wheel_joint' in error()[-1].message
    assert not wrenches


def test_sim_time_stamps_outputs_with_the_clock(setup):
    peer = setup['peer']
    wrenches = peer.collect(WrenchStamped, '/st/tire_wrench')
    clock = peer.publisher(Clock, '/clock')
    speed = peer.publisher(Float64, '/st/wheel_speed')
    assert peer.wait_for_graph(publishers=[clock, speed], timeout=60.0)
    sim_now = Clock()
    sim_now.clock.sec, sim_now.clock.nanosec = 1000, 500_000_000
    # The node sees /clock in its own time; publish it until the node's clock has it.
    for _ in range(5):
        clock.publish(sim_now)
        peer.spin_for(0.05)
    assert _drive(peer, '/st', speed, Float64(data=20.0), lambda: wrenches)
    stamp = wrenches[-1].header.stamp
    assert (stamp.sec, stamp.nanosec) == (1000, 500_000_000)
    # With sim time, staleness is measured in simulated time: a paused clock keeps inputs fresh.
    wrenches.clear()
    peer.spin_for(0.8)
    speed.publish(Float64(data=20.0))
    assert peer.spin_until(lambda: wrenches)


def test_rate_mode_publishes_without_new_speed_messages(setup):
    peer = setup['peer']
    wrenches = peer.collect(WrenchStamped, '/rt/tire_wrench')
    speed = peer.publisher(Float64, '/rt/wheel_speed')
    assert peer.wait_for_graph(publishers=[speed], topics=['/rt/tire_wrench'], timeout=60.0)
    assert _drive(peer, '/rt', speed, Float64(data=20.0), lambda: wrenches)
    wrenches.clear()
    # No further speed message: the 20 Hz timer keeps publishing from the latest inputs.
    assert peer.spin_until(lambda: len(wrenches) >= 4, 10.0)


def test_recording_writes_inputs_and_outputs_and_never_overwrites(setup):
    peer = setup['peer']
    wrenches = peer.collect(WrenchStamped, '/rec/tire_wrench')
    speed = peer.publisher(Float64, '/rec/wheel_speed')
    assert peer.wait_for_graph(publishers=[speed], topics=['/rec/tire_wrench'], timeout=60.0)
    assert _drive(peer, '/rec', speed, Float64(data=1.0), lambda: wrenches)
    primed = len(wrenches)
    wrenches.clear()
    for i in range(20):
        speed.publish(Float64(data=20.0 + i))
        peer.spin_for(0.01)
    assert peer.spin_until(lambda: len(wrenches) >= 20), [
        round(w.wrench.force.z) for w in wrenches]
    peer.spin_for(0.2)
    node = setup['nodes']['record']
    assert node.stop(signal.SIGTERM) == 0, node.output()
    existing = setup['existing']
    assert sorted(p.name for p in existing.iterdir()) == ['keep.txt']
    bags = sorted(existing.parent.glob('existing_bag_*'))
    assert len(bags) == 1, node.output()
    assert (bags[0] / 'metadata.yaml').is_file()
    by_topic = {}
    for message in BagReader(bags[0]).messages():
        by_topic.setdefault(message.topic, []).append(message)
    speeds = [deserialize_message(m.data, Float64).data for m in by_topic['/rec/wheel_speed']]
    # Every speed message the node got is in the bag, the 20 of this phase last, and each
    # gave one of each output (the priming ones included).
    assert speeds[-20:] == [20.0 + i for i in range(20)]
    assert len(by_topic['/rec/deflection']) >= 1
    assert len(speeds) >= 20 + primed
    # A priming speed that beat the first deflection to the node gave no output (by design).
    first_deflection = min(m.log_time_ns for m in by_topic['/rec/deflection'])
    answered = [m for m in by_topic['/rec/wheel_speed'] if m.log_time_ns >= first_deflection]
    assert len(answered) >= len(speeds) - primed - 1
    for topic in ('/rec/tire_wrench', '/rec/tire_state', '/rec/patch_edges'):
        assert len(by_topic[topic]) == len(answered)
    last = by_topic['/rec/tire_wrench'][-1]
    assert last.msg_type == 'geometry_msgs/msg/WrenchStamped'
    decoded = deserialize_message(last.data, WrenchStamped)
    assert decoded.wrench.force.z == pytest.approx(wrenches[-1].wrench.force.z)


def test_ctrl_c_finishes_the_bag(setup):
    peer = setup['peer']
    wrenches = peer.collect(WrenchStamped, '/ri/tire_wrench')
    speed = peer.publisher(Float64, '/ri/wheel_speed')
    assert peer.wait_for_graph(publishers=[speed], topics=['/ri/tire_wrench'], timeout=60.0)
    assert _drive(peer, '/ri', speed, Float64(data=15.0), lambda: len(wrenches) >= 3)
    node = setup['nodes']['record_int']
    assert node.stop(signal.SIGINT) == 0, node.output()
    bag = setup['log_dir'] / 'ctrl_c_bag'
    assert (bag / 'metadata.yaml').is_file(), node.output()
    topics = {m.topic for m in BagReader(bag).messages()}
    assert {'/ri/wheel_speed', '/ri/deflection', '/ri/tire_wrench'} <= topics
    assert 'recorded' in node.output()


def test_failed_recording_keeps_publishing_and_reports(setup):
    peer = setup['peer']
    wrenches = peer.collect(WrenchStamped, '/fd/tire_wrench')
    peer.collect(DiagnosticArray, '/diagnostics')
    speed = peer.publisher(Float64, '/fd/wheel_speed')
    assert peer.wait_for_graph(publishers=[speed], topics=['/fd/tire_wrench'], timeout=60.0), \
        setup['nodes']['full_disk'].output()
    assert _drive(peer, '/fd', speed, Float64(data=20.0), lambda: wrenches)

    def recording_failed():
        return [s for s in _statuses(peer, '/fd/tire_shell_node')
                if status_level(s) == 1 and 'record' in s.message]
    # Enough messages (and time: chunks close every second) to fill 6 kB.
    for i in range(300):
        speed.publish(Float64(data=20.0 + 0.01 * i))
        peer.spin_for(0.005)
        if recording_failed():
            break
    assert peer.spin_until(recording_failed, 5.0), setup['nodes']['full_disk'].output()
    wrenches.clear()
    speed.publish(Float64(data=21.0))
    assert peer.spin_until(lambda: wrenches), 'outputs stopped after the recording failed'
    assert setup['nodes']['full_disk'].poll() is None


@pytest.mark.parametrize('params, words', [
    ({'inflation_pressure': 165474}, "'inflation_pressure'"),
    ({'loss_law': 'elastic'}, 'loss_law'),
    ({'stale_timeout': -1.0}, 'stale_timeout'),
    ({'wheel_speed_source': 'joint_state'}, 'wheel_joint'),
    ({'tire': '/nonexistent/tire.yaml'}, 'tire'),
])
def test_bad_start_up_value_fails_fast_naming_the_parameter(params, words):
    log_dir = temp_dir()
    node = start_node(log_dir, namespace='/bad', params=params)
    code = node.wait(timeout=60.0)
    text = node.output()
    assert code == 2, text
    assert words in text
    assert 'Traceback' not in text


def test_params_file_yaml_error_fails_fast():
    log_dir = temp_dir()
    broken = log_dir / 'broken.yaml'
    broken.write_text('/**:\n  ros__parameters:\n    tire: [unclosed\n')
    node = start_node(log_dir, namespace='/bad', params_files=[broken])
    code = node.wait(timeout=60.0)
    text = node.output()
    assert code == 2, text
    assert 'broken.yaml' in text and 'cannot start' in text
    assert 'Traceback' not in text


def test_launch_file_settings_start_four_wheels(setup):
    module = load_launch_module()
    assert module.WHEELS == ('fl', 'fr', 'rl', 'rr')
    params_file = launch_file_path().parent.parent / 'config' / 'params.yaml'
    assert params_file.is_file()
    settings = module.wheel_node_settings(str(params_file))
    assert [s['namespace'] for s in settings] == list(module.WHEELS)
    assert module.ros_arguments(settings[0])[:5] == [
        '--ros-args', '-r', '__node:=tire_shell_node', '-r', '__ns:=/fl']
    peer = setup['peer']
    processes = launch_wheels(params_file, setup['log_dir'])
    try:
        frames = {}
        for wheel in module.WHEELS:
            wrenches = peer.collect(WrenchStamped, f'/{wheel}/tire_wrench')
            speed = peer.publisher(Float64, f'/{wheel}/wheel_speed')
            assert peer.wait_for_graph(publishers=[speed], topics=[f'/{wheel}/tire_wrench'],
                                       timeout=60.0), processes[wheel].output()
            assert _drive(peer, f'/{wheel}', speed, Float64(data=30.0), lambda: wrenches), \
                processes[wheel].output()
            frames[wheel] = wrenches[-1].header.frame_id
        # One params file, per-wheel sections: each wheel has its own frame.
        assert frames == {w: f'{w}_wheel' for w in module.WHEELS}
    finally:
        for process in processes.values():
            assert process.stop() == 0


def test_launch_file_is_installed_with_the_config():
    path = launch_file_path()
    assert path.name == 'tire_shell.launch.py'
    assert 'generate_launch_description' in pathlib.Path(path).read_text()
