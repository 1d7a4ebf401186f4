"""
tire_shell_play: a bag's messages reach a subscriber in this process, in order, on time.

Bags come from BagWriter, from rosbags' writer and (when present) from rosbag2 itself.
"""

import pathlib
import subprocess
import threading
import time

import numpy as np
import pytest
from rosbags.rosbag2 import StoragePlugin, Writer as RosbagsWriter
from rosbags.typesys import get_typestore, Stores

from tire_shell_ros.bag import BagWriter
from tire_shell_ros.bag.cdr import encode_float64

rclpy = pytest.importorskip('rclpy')

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
T0_NS = 1_700_000_000_000_000_000
SHARED_BAGS = pathlib.Path(__file__).resolve().parents[2] / 'shared' / 'rosbag2_bags'
if not SHARED_BAGS.is_dir():
    SHARED_BAGS = pathlib.Path('/work/shared/rosbag2_bags')


class Listener:
    """Subscriptions in this test process, spun in a thread, recording (receive time, msg)."""

    def __init__(self):
        from rclpy.executors import SingleThreadedExecutor
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node('play_test_listener', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.received = {}
        self._arrived = threading.Condition()
        self._stop = False
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def listen(self, topic, msg_class, depth=1000):
        self.received[topic] = []
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        qos = QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE)
        self.node.create_subscription(
            msg_class, topic, lambda msg: self._on_message(topic, msg), qos)

    def _on_message(self, topic, msg):
        with self._arrived:
            self.received[topic].append((time.monotonic(), msg))
            self._arrived.notify_all()

    def _spin(self):
        while not self._stop:
            self.executor.spin_once(timeout_sec=0.05)

    def wait_for(self, topic, count, timeout_s=10.0):
        """Return the number of messages on ``topic`` once ``count`` arrived (or the timeout)."""
        with self._arrived:
            self._arrived.wait_for(lambda: len(self.received[topic]) >= count, timeout_s)
            return len(self.received[topic])

    def close(self):
        self._stop = True
        self._thread.join(timeout=5)
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


@pytest.fixture
def listener():
    lst = Listener()
    yield lst
    lst.close()


def play(venv_bin, ros_env, *args, timeout=60):
    return subprocess.run([str(venv_bin / 'tire_shell_play'), *map(str, args)],
                          capture_output=True, text=True, env=ros_env, timeout=timeout)


@pytest.fixture
def small_bag(tmp_path):
    bag = tmp_path / 'small'
    with BagWriter(bag) as writer:
        writer.add_topic('/play/a', 'std_msgs/msg/Float64')
        writer.add_topic('/play/b', 'std_msgs/msg/Float64')
        times = T0_NS + np.arange(200, dtype=np.int64) * 10_000_000  # 100 Hz for 2 s
        a = encode_float64(np.arange(200.0))
        b = encode_float64(-np.arange(200.0))
        for i, t in enumerate(times.tolist()):
            writer.write('/play/a', a[i], t)
            writer.write('/play/b', b[i], t + 1000)
    return bag


def test_play_rate_order_and_count(listener, small_bag, venv_bin, ros_env):
    from std_msgs.msg import Float64
    listener.listen('/play/a', Float64)
    listener.listen('/play/b', Float64)
    result = play(venv_bin, ros_env, small_bag, '--rate', '2', '--wait-for-subscribers', '10')
    assert result.returncode == 0, result.stderr
    assert listener.wait_for('/play/a', 200) == 200
    assert listener.wait_for('/play/b', 200) == 200
    assert 'Published 400 messages' in result.stdout
    received = listener.received['/play/a']
    assert [m.data for _t, m in received] == list(range(200))
    assert [m.data for _t, m in listener.received['/play/b']] == [-float(i) for i in range(200)]
    # Receive time against bag time: a line of slope 1/rate = 0.5.
    bag_s = np.arange(200) * 0.01
    wall_s = np.array([t for t, _m in received])
    slope = np.polyfit(bag_s, wall_s - wall_s[0], 1)[0]
    assert 0.35 < slope < 0.65
    assert wall_s[-1] - wall_s[0] < 1.99  # faster than the 1.99 s the bag spans


def test_play_topics_remap_and_start_offset(listener, small_bag, venv_bin, ros_env):
    from std_msgs.msg import Float64
    listener.listen('/play/renamed', Float64)
    listener.listen('/play/b', Float64)
    result = play(venv_bin, ros_env, small_bag, '--topics', '/play/a', '/play/none',
                  '--remap', '/play/a:=/play/renamed', '--start-offset', '1.0', '--rate', '5',
                  '--wait-for-subscribers', '10')
    assert result.returncode == 0, result.stderr
    assert 'Skipping /play/none: not in the bag' in result.stderr
    assert listener.wait_for('/play/renamed', 100) == 100
    assert [m.data for _t, m in listener.received['/play/renamed']] == list(range(100, 200))
    # /play/b got no publisher at all (the player reports every topic it published), so no
    # wait can show more than this: nothing arrived, nothing was sent.
    assert result.stdout.splitlines()[-2:] == ['Published 100 messages', '  /play/a: 100']
    assert listener.received['/play/b'] == []


def test_play_sample_drive_tail(listener, venv_bin, ros_env, source_root):
    from std_msgs.msg import Float64
    listener.listen('/fl/deflection', Float64)
    result = play(venv_bin, ros_env, source_root / 'bags' / 'sample_drive', '--topics',
                  '/fl/deflection', '--start-offset', '58', '--rate', '2',
                  '--wait-for-subscribers', '10')
    assert result.returncode == 0, result.stderr
    assert listener.wait_for('/fl/deflection', 400) == 400  # the last 2 s at 200 Hz
    values = [m.data for _t, m in listener.received['/fl/deflection']]
    assert all(0.015 < v < 0.03 for v in values)


def test_play_publishes_clock(listener, small_bag, venv_bin, ros_env):
    from rosgraph_msgs.msg import Clock
    listener.listen('/clock', Clock, depth=100)
    result = play(venv_bin, ros_env, small_bag, '--clock', '50', '--rate', '4',
                  '--topics', '/play/a', '--delay', '1.0')
    assert result.returncode == 0, result.stderr
    assert listener.wait_for('/clock', 5) >= 5
    stamps = [m.clock.sec * 1_000_000_000 + m.clock.nanosec
              for _t, m in listener.received['/clock']]
    assert stamps == sorted(stamps)
    assert T0_NS <= stamps[0] and stamps[-1] <= T0_NS + 2_100_000_000


def test_play_accepts_bags_written_by_rosbags(listener, tmp_path, venv_bin, ros_env):
    from std_msgs.msg import Float64
    bag = tmp_path / 'by_rosbags'
    msg_type = 'std_msgs/msg/Float64'
    with RosbagsWriter(bag, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection('/play/rosbags', msg_type, typestore=TYPESTORE)
        for i in range(50):
            writer.write(conn, T0_NS + i * 5_000_000, TYPESTORE.serialize_cdr(
                TYPESTORE.types[msg_type](data=i * 0.5), msg_type))
    listener.listen('/play/rosbags', Float64)
    result = play(venv_bin, ros_env, bag, '--wait-for-subscribers', '10')
    assert result.returncode == 0, result.stderr
    assert listener.wait_for('/play/rosbags', 50) == 50
    assert [m.data for _t, m in listener.received['/play/rosbags']] == [i * 0.5
                                                                        for i in range(50)]


shared = pytest.mark.skipif(not SHARED_BAGS.is_dir(), reason='shared rosbag2 bags absent')


@shared
def test_play_rosbag2_talker_bag(listener, venv_bin, ros_env):
    from rcl_interfaces.msg import Log
    from std_msgs.msg import String
    listener.listen('/talker/topic', String)
    listener.listen('/talker/rosout', Log)
    result = play(venv_bin, ros_env, SHARED_BAGS / 'talker', '--rate', '10',
                  '--topics', '/topic', '/rosout', '--remap', '/topic:=/talker/topic',
                  '--remap', '/rosout:=/talker/rosout', '--wait-for-subscribers', '10')
    assert result.returncode == 0, result.stderr
    assert listener.wait_for('/talker/topic', 10) == 10
    assert listener.wait_for('/talker/rosout', 10) == 10
    texts = [m.data for _t, m in listener.received['/talker/topic']]
    assert texts == [f'Hello, world! {i}' for i in range(10)]
    assert all(isinstance(m.msg, str) for _t, m in listener.received['/talker/rosout'])


@shared
def test_play_skips_types_it_cannot_load(venv_bin, ros_env):
    result = play(venv_bin, ros_env, SHARED_BAGS / 'cdr_test')
    assert result.returncode == 2
    assert 'Skipping /test_topic: type test_msgs/msg/BasicTypes is not installed' in result.stderr
    assert 'nothing to play' in result.stderr


def test_play_bad_arguments(venv_bin, ros_env, tmp_path):
    result = play(venv_bin, ros_env, tmp_path / 'nope')
    assert result.returncode == 2 and 'nope' in result.stderr
    result = play(venv_bin, ros_env, tmp_path, '--remap', 'broken')
    assert result.returncode == 2 and 'OLD:=NEW' in result.stderr


def test_play_waits_for_the_number_of_subscribers_asked_for(listener, small_bag, venv_bin,
                                                             ros_env):
    """One subscriber each: --min-subscribers 1 starts at once, 2 waits out its timeout."""
    from std_msgs.msg import Float64
    listener.listen('/play/a', Float64)
    listener.listen('/play/b', Float64)
    result = play(venv_bin, ros_env, small_bag, '--rate', '20', '--wait-for-subscribers', '10',
                  '--min-subscribers', '1')
    assert result.returncode == 0, result.stderr
    assert 'not every topic has a subscriber' not in result.stderr
    start = time.monotonic()
    result = play(venv_bin, ros_env, small_bag, '--rate', '20', '--wait-for-subscribers', '3',
                  '--min-subscribers', '2')
    assert result.returncode == 0, result.stderr
    assert 'not every topic has a subscriber; playing anyway' in result.stderr
    assert time.monotonic() - start > 3.0                # it waited the whole timeout
    assert listener.wait_for('/play/a', 400) == 400      # both plays arrived in full
