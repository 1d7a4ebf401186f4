"""
tire_shell_record: graph-discovered topics into a bag both rosbags and mcap read back.

Also: SIGINT and SIGTERM finish the bag; SIGKILL loses at most the open chunk and
``tire-shell bag repair`` keeps everything older.
"""

import signal
import subprocess
import sys
import textwrap
import time

from mcap.reader import make_reader
import pytest
from rosbags.rosbag2 import Reader as RosbagsReader
from rosbags.typesys import get_typestore, Stores

from tire_shell_ros.bag import BagReader
from tire_shell_ros.bag.cdr import decode_float64
from tire_shell_ros.bag.repair import repair_bag

pytest.importorskip('rclpy')
TYPESTORE = get_typestore(Stores.ROS2_JAZZY)

# Transient local: the recorder's subscription may match this publisher a little after this
# side sees it matched (discovery is asymmetric); it then still gets every message from the
# history (depth 1000) instead of losing the first ones. The recorder asks for transient local
# because every publisher offers it. 'done' comes once the recorder acknowledged everything.
PUBLISHER = textwrap.dedent("""
    import sys, time
    import rclpy
    from rclpy.duration import Duration
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64
    topic, rate, count = sys.argv[1], float(sys.argv[2]), int(sys.argv[3])
    rclpy.init()
    node = rclpy.create_node('record_test_publisher')
    pub = node.create_publisher(Float64, topic, QoSProfile(
        depth=1000, reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL))
    deadline = time.monotonic() + 20
    while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
        time.sleep(0.02)
    start = time.monotonic()
    for i in range(count):
        pub.publish(Float64(data=float(i)))
        if i % 25 == 0:
            print(i, time.time_ns(), flush=True)
        delay = start + (i + 1) / rate - time.monotonic()
        if delay > 0:
            time.sleep(delay)
    if pub.wait_for_all_acked(Duration(seconds=30)):
        print('done', flush=True)
""")


def start_recorder(venv_bin, ros_env, bag, *args):
    return subprocess.Popen([str(venv_bin / 'tire_shell_record'), '-o', str(bag), *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=ros_env)


def start_publisher(ros_env, topic, rate, count):
    return subprocess.Popen([sys.executable, '-c', PUBLISHER, topic, str(rate), str(count)],
                            stdout=subprocess.PIPE, text=True, env=ros_env)


def stop(process, sig, timeout=30):
    process.send_signal(sig)
    try:
        out, err = process.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        process.kill()
        out, err = process.communicate()
    return process.returncode, out, err


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_record_named_topics_and_finish_on_signal(tmp_path, venv_bin, ros_env, sig):
    bag = tmp_path / 'rec'
    recorder = start_recorder(venv_bin, ros_env, bag, '/rec/speed', '/rec/never')
    publisher = start_publisher(ros_env, '/rec/speed', 500, 600)
    try:
        pub_out, _ = publisher.communicate(timeout=60)
    finally:
        code, out, err = stop(recorder, sig)
    assert 'done' in pub_out
    assert code == 0, err
    assert 'Subscribed to /rec/speed (std_msgs/msg/Float64)' in out
    assert 'Recorded 600 messages' in out
    assert '/rec/never: never appeared' in out
    assert (bag / 'metadata.yaml').exists()

    with RosbagsReader(bag) as reader:
        values = [TYPESTORE.deserialize_cdr(raw, c.msgtype).data
                  for c, _t, raw in reader.messages()]
        qos = reader.connections[0].ext.offered_qos_profiles
    assert values == [float(i) for i in range(600)]
    assert qos and qos[0].reliability.name == 'RELIABLE'
    assert qos[0].durability.name == 'TRANSIENT_LOCAL'
    with open(bag / 'rec_0.mcap', 'rb') as stream:
        count = sum(1 for _ in make_reader(stream, validate_crcs=True).iter_messages())
    assert count == 600
    with BagReader(bag) as reader:
        info = reader.topics['/rec/speed']
        assert info.type_description_hash.startswith('RIHS01_')
        messages = list(reader.messages())
    # Log time is the receive time, publish time the sender's: the latter is never later.
    assert all(m.publish_time_ns <= m.log_time_ns for m in messages)
    assert abs(messages[0].log_time_ns - time.time_ns()) < 120e9


def test_record_refuses_existing_bag(tmp_path, venv_bin, ros_env):
    bag = tmp_path / 'exists'
    bag.mkdir()
    result = subprocess.run([str(venv_bin / 'tire_shell_record'), '-o', str(bag), '/x'],
                            capture_output=True, text=True, env=ros_env, timeout=60)
    assert result.returncode == 2
    assert 'exists' in result.stderr and str(bag) in result.stderr


def test_sigkill_recorder_then_repair_keeps_all_but_the_open_chunk(tmp_path, venv_bin, ros_env):
    bag = tmp_path / 'killed'
    window_s = 0.5
    recorder = start_recorder(venv_bin, ros_env, bag, '--max-chunk-duration', str(window_s),
                              '/rec/kill')
    publisher = start_publisher(ros_env, '/rec/kill', 400, 100_000)
    progress = []
    try:
        for line in publisher.stdout:
            progress.append(tuple(int(x) for x in line.split()))
            if progress[-1][0] >= 1600:  # 4 s of messages
                break
        killed_at = time.time_ns()
        recorder.send_signal(signal.SIGKILL)
        recorder.wait(timeout=30)
    finally:
        publisher.kill()
        publisher.wait(timeout=30)
        recorder.stdout.close()
        recorder.stderr.close()
    report = repair_bag(bag)
    assert len(report['files']) == 1
    with BagReader(bag) as reader:
        assert reader.unfinished == []
        values = decode_float64(reader.read_topic('/rec/kill')[1])
    # Messages published more than the chunk window (plus delivery slack) before the kill
    # are all in the repaired bag, in order, none missing.
    slack_ns = int((window_s + 0.5) * 1e9)
    safe = max(i for i, t in progress if t < killed_at - slack_ns)
    assert safe > 500
    assert values[:safe + 1].tolist() == [float(i) for i in range(safe + 1)]
    assert report['files'][0]['messages'] == len(values)


SIM_PUBLISHER = textwrap.dedent("""
    import time
    import rclpy
    from rclpy.duration import Duration
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Float64
    rclpy.init()
    node = rclpy.create_node('record_sim_publisher')
    clock = node.create_publisher(Clock, '/clock', 10)
    pub = node.create_publisher(Float64, '/simt/x', QoSProfile(
        depth=1000, reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL))
    deadline = time.monotonic() + 20
    while (pub.get_subscription_count() == 0 or clock.get_subscription_count() == 0) \\
            and time.monotonic() < deadline:
        time.sleep(0.02)
    for k in range(40):
        msg = Clock()
        msg.clock.sec, msg.clock.nanosec = 1000 + k, 0
        clock.publish(msg)
        time.sleep(0.02)            # pacing only: the test does not rely on the order
        pub.publish(Float64(data=float(k)))
    if pub.wait_for_all_acked(Duration(seconds=30)):
        print('done', flush=True)
""")


def test_use_sim_time_stamps_messages_with_the_simulated_clock(tmp_path, venv_bin, ros_env):
    bag = tmp_path / 'sim_bag'
    recorder = start_recorder(venv_bin, ros_env, bag, '/simt/x', '--ros-args', '-p',
                              'use_sim_time:=true')
    publisher = subprocess.Popen([sys.executable, '-c', SIM_PUBLISHER], stdout=subprocess.PIPE,
                                 text=True, env=ros_env)
    out, _ = publisher.communicate(timeout=60)
    assert 'done' in out
    code, _out, err = stop(recorder, signal.SIGINT)
    assert code == 0, err
    with BagReader(bag) as reader:
        times, datas = reader.read_topics(['/simt/x'])['/simt/x']
    assert len(times) == 40
    clock_values = {(1000 + k) * 1_000_000_000 for k in range(40)}
    # Every log time is a /clock value the simulation published (it was 0 before: no
    # executor ran the node's time source), and they never go back.
    assert {int(t) for t in times} <= clock_values
    by_value = [int(t) for _value, t in sorted(zip(decode_float64(datas), times))]
    assert by_value == sorted(by_value)
