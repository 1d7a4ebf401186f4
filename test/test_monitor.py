"""
The live monitor, seen from a real Foxglove WebSocket client (subprotocol foxglove.sdk.v1).

The monitor runs as a child process on a free port of 127.0.0.1; this process publishes the
tire message types on the contract topic names, connects with ``websockets``, checks the
advertised channels, subscribes, decodes the binary message frames (CDR) and compares them with
what it published.
"""

import asyncio
import json
import os
import queue
import re
import shutil
import signal
import socket
import struct
import subprocess
import sys
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import WrenchStamped
import pytest
import rclpy
from rclpy.qos import QoSProfile
from rclpy.serialization import deserialize_message
from std_msgs.msg import Float64, Float64MultiArray, MultiArrayDimension
import websockets

from tire_shell_ros.bag import ros_schema_text
from tire_shell_ros.outputs import STATE_FIELDS
from tire_shell_ros.ros import monitor

SUBPROTOCOL = 'foxglove.sdk.v1'
MESSAGE_DATA_OPCODE = 0x01  # server -> client binary frame: opcode, u32 subscription, u64 time
# Generous upper bounds so a loaded CI machine does not hang the suite; nothing is timed.
STARTUP_TIMEOUT_S = 60.0
RECEIVE_TIMEOUT_S = 30.0
EXIT_TIMEOUT_S = 20.0
# How long a published sample may take to come back before the next one is sent (a pace for
# lost best-effort samples; nothing is concluded from it).
RESEND_S = 0.5


def child_env():
    """Environment of a child ROS process: DDS on this machine, the inherited domain."""
    env = dict(os.environ)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env.setdefault('PYTHONUNBUFFERED', '1')
    return env


def monitor_command(*params):
    """Return the argv that starts ``tire_shell_monitor`` with ``-p`` parameters."""
    script = shutil.which('tire_shell_monitor', path=os.path.dirname(sys.executable))
    argv = [script] if script else [sys.executable, '-m', 'tire_shell_ros.ros.monitor']
    return argv + ['--ros-args', '--log-level', 'info'] + [a for p in params for a in ('-p', p)]


class Child:
    """A child process whose stderr lines are collected by a thread (never blocks a pipe)."""

    def __init__(self, argv):
        self.proc = subprocess.Popen(argv, env=child_env(), stdout=subprocess.DEVNULL,
                                     stderr=subprocess.PIPE, text=True)
        self.lines = queue.Queue()
        self.text = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self):
        for line in self.proc.stderr:
            self.text.append(line)
            self.lines.put(line)
        self.lines.put(None)

    def wait_for(self, pattern, timeout_s=STARTUP_TIMEOUT_S):
        """Return the first stderr match of ``pattern``; fail with the log if it never comes."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            try:
                line = self.lines.get(timeout=0.1)
            except queue.Empty:
                continue
            if line is None:
                break
            match = re.search(pattern, line)
            if match:
                return match
        pytest.fail(f'no {pattern!r} from the child; its stderr:\n{"".join(self.text)}')

    def stop(self, sig):
        """Send ``sig``, wait for the exit and return the exit code."""
        self.proc.send_signal(sig)
        try:
            code = self.proc.wait(timeout=EXIT_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
            pytest.fail(f'child ignored signal {sig}; its stderr:\n{"".join(self.text)}')
        self._reader.join(timeout=5.0)
        return code

    def kill(self):
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()


@pytest.fixture(scope='module')
def ros_node():
    """Yield an rclpy node of this process, on the local-only DDS of the children."""
    saved = os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE')
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node('test_monitor_publisher', context=context)
    try:
        yield node
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)
        if saved is None:
            os.environ.pop('ROS_AUTOMATIC_DISCOVERY_RANGE', None)
        else:
            os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = saved


def wrench(i):
    msg = WrenchStamped()
    msg.header.frame_id = f'fl_axle_{i}'
    msg.header.stamp.sec = 1000 + i
    msg.header.stamp.nanosec = 123
    msg.wrench.force.z = 3000.0 + 10.0 * i   # load [N]
    msg.wrench.force.x = -40.0 - 0.5 * i     # -drag [N]
    msg.wrench.torque.y = 13.5 + i
    return msg


def tire_state(i):
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label=name, size=1, stride=1) for name in STATE_FIELDS]
    msg.data = [float(i) + 0.25 * k for k in range(len(STATE_FIELDS))]
    return msg


def diagnostics(i):
    msg = DiagnosticArray()
    msg.header.stamp.sec = 2000 + i
    msg.status = [DiagnosticStatus(level=DiagnosticStatus.WARN, name='tire_shell: /fl',
                                   message=f'sample {i}',
                                   values=[KeyValue(key='load_N', value=str(3000 + i))])]
    return msg


# topic -> (type, message factory, key: decoded message -> sample index)
PUBLISHED = {
    '/fl/tire_wrench': (WrenchStamped, wrench, lambda m: m.header.stamp.sec - 1000),
    '/fl/tire_state': (Float64MultiArray, tire_state, lambda m: int(m.data[0])),
    '/diagnostics': (DiagnosticArray, diagnostics, lambda m: m.header.stamp.sec - 2000),
}
TYPE_NAMES = {
    '/fl/tire_wrench': 'geometry_msgs/msg/WrenchStamped',
    '/fl/tire_state': 'std_msgs/msg/Float64MultiArray',
    '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray',
}
UNRELATED_TOPIC = '/fl/odometry_speed'  # not a tire topic: never served by default


async def read_json(ws):
    while True:
        frame = await ws.recv()
        if isinstance(frame, str):
            return json.loads(frame)


async def collect_advertised(ws, wanted):
    """Read control messages until every topic in ``wanted`` is advertised; return them all."""
    channels = {}
    while not wanted <= set(channels):
        message = await read_json(ws)
        if message.get('op') == 'advertise':
            channels.update({c['topic']: c for c in message['channels']})
    return channels


def parse_message_data(frame):
    """Split a server binary frame into (subscription id, log time [ns], payload)."""
    assert frame[0] == MESSAGE_DATA_OPCODE
    subscription_id, log_time_ns = struct.unpack_from('<IQ', frame, 1)
    return subscription_id, log_time_ns, bytes(frame[13:])


async def receive_published(ws, node, publishers, channels, samples_per_topic):
    """
    Subscribe to ``channels``, publish until each topic's samples arrived; return them.

    Publishes in step: sample i on every topic, then the next once each topic's sample i came
    back. The subscriptions are best effort, and the server drops what it gets before the
    client's subscribe takes effect (it acknowledges none), so a sample that has not come back
    after RESEND_S is given up and the next one sent: the wait only paces, no test result
    depends on it.

    Returns a dict topic -> list of (log_time_ns, published message, decoded message).
    """
    subscriptions = dict(enumerate(sorted(channels), start=1))  # subscription id -> topic
    await ws.send(json.dumps({'op': 'subscribe', 'subscriptions': [
        {'id': sub_id, 'channelId': channels[topic]['id']}
        for sub_id, topic in subscriptions.items()]}))
    sent = {topic: {} for topic in channels}
    got = {topic: [] for topic in channels}
    first_publish_ns = time.time_ns()
    arrived = asyncio.Condition()

    def came_back(i):
        return all(any(key(decoded) == i for _t, _p, decoded in got[topic])
                   for topic, (_type, _factory, key) in PUBLISHED.items() if topic in got)

    async def publish_in_step():
        i = 0
        while True:
            for topic, publisher in publishers.items():
                message = PUBLISHED[topic][1](i)
                sent[topic][i] = message
                publisher.publish(message)
            async with arrived:
                try:
                    await asyncio.wait_for(arrived.wait_for(lambda: came_back(i)), RESEND_S)
                except asyncio.TimeoutError:
                    pass  # lost (see above): the next sample goes out
            i += 1

    async def receive_until_done():
        while any(len(v) < samples_per_topic for v in got.values()):
            frame = await ws.recv()
            if isinstance(frame, str):
                continue
            sub_id, log_time_ns, payload = parse_message_data(frame)
            topic = subscriptions[sub_id]
            msg_type, _factory, key = PUBLISHED[topic]
            decoded = deserialize_message(payload, msg_type)
            got[topic].append((log_time_ns, sent[topic][key(decoded)], decoded))
            async with arrived:
                arrived.notify_all()

    publisher_task = asyncio.create_task(publish_in_step())
    try:
        await asyncio.wait_for(receive_until_done(), RECEIVE_TIMEOUT_S)
    except asyncio.TimeoutError:
        pytest.fail(f'received {({t: len(v) for t, v in got.items()})} of '
                    f'{({t: len(v) for t, v in sent.items()})} published')
    finally:
        publisher_task.cancel()
    return first_publish_ns, got


@pytest.fixture
def publishers(ros_node):
    pubs = {topic: ros_node.create_publisher(spec[0], topic, QoSProfile(depth=10))
            for topic, spec in PUBLISHED.items()}
    pubs_unrelated = ros_node.create_publisher(Float64, UNRELATED_TOPIC, 10)
    yield pubs
    for pub in list(pubs.values()) + [pubs_unrelated]:
        ros_node.destroy_publisher(pub)


def start_monitor(topic_count, *params):
    """
    Start the monitor; return it and its port once it serves ``topic_count`` topics.

    The client connects only then: foxglove-sdk 0.30.3 can reject ("Unknown channel ID") a
    subscribe that follows within milliseconds the advertise of a channel created while the
    client was connected, while channels that exist at connect time are always subscribable.
    """
    child = Child(monitor_command('port:=0', 'discovery_period:=0.2', *params))
    match = child.wait_for(r'serving Foxglove WebSocket on ws://127\.0\.0\.1:(\d+)')
    served = {child.wait_for(r'serving (/\S+)').group(1) for _ in range(topic_count)}
    return child, int(match.group(1)), served


def test_monitor_serves_tire_topics_to_a_websocket_client(ros_node, publishers):
    child, port, served = start_monitor(len(PUBLISHED))
    assert served == set(PUBLISHED)
    try:
        async def session():
            async with websockets.connect(f'ws://127.0.0.1:{port}',
                                          subprotocols=[SUBPROTOCOL]) as ws:
                assert ws.subprotocol == SUBPROTOCOL
                server_info = await read_json(ws)
                assert server_info['op'] == 'serverInfo'
                channels = await asyncio.wait_for(
                    collect_advertised(ws, set(PUBLISHED)), STARTUP_TIMEOUT_S)
                received = await receive_published(ws, ros_node, publishers, channels, 3)
                code = child.stop(signal.SIGTERM)
                with pytest.raises(websockets.ConnectionClosed):
                    while True:  # drain frames queued before the server stopped
                        await asyncio.wait_for(ws.recv(), EXIT_TIMEOUT_S)
                return channels, received, code

        channels, (first_publish_ns, received), code = asyncio.run(session())
    except BaseException:
        child.stop(signal.SIGINT)
        print(''.join(child.text))
        raise
    finally:
        child.kill()
    last_ns = time.time_ns()

    assert UNRELATED_TOPIC not in channels
    for topic, type_name in TYPE_NAMES.items():
        channel = channels[topic]
        assert channel['encoding'] == 'cdr'
        assert channel['schemaEncoding'] == 'ros2msg'
        assert channel['schemaName'] == type_name
        assert channel['schema'] == ros_schema_text(type_name)  # as in the bags
    assert 'MSG: geometry_msgs/Vector3' in channels['/fl/tire_wrench']['schema']
    for topic, samples in received.items():
        assert len(samples) >= 3, topic
        for log_time_ns, published, decoded in samples:
            assert decoded == published, topic
            assert first_publish_ns <= log_time_ns <= last_ns  # receive time, in ns
    loads_N = [d.wrench.force.z for _t, _p, d in received['/fl/tire_wrench']]
    assert all(load_N >= 3000.0 for load_N in loads_N)
    assert code == 0
    log = ''.join(child.text)
    assert 'server stopped' in log
    assert 'Traceback' not in log


def test_topics_parameter_selects_exactly_those_topics(ros_node, publishers):
    child, port, served = start_monitor(2, f'topics:=[/fl/tire_wrench,{UNRELATED_TOPIC}]')
    try:
        async def session():
            async with websockets.connect(f'ws://127.0.0.1:{port}',
                                          subprotocols=[SUBPROTOCOL]) as ws:
                channels = await asyncio.wait_for(
                    collect_advertised(ws, {'/fl/tire_wrench', UNRELATED_TOPIC}),
                    STARTUP_TIMEOUT_S)
                return channels

        channels = asyncio.run(session())
        code = child.stop(signal.SIGINT)
    finally:
        child.kill()
    assert set(channels) == {'/fl/tire_wrench', UNRELATED_TOPIC}
    assert channels[UNRELATED_TOPIC]['schemaName'] == 'std_msgs/msg/Float64'
    assert code == 0
    log = ''.join(child.text)
    assert 'server stopped' in log
    # /fl/tire_state and /diagnostics were in the graph all along, yet never served.
    assert sorted(re.findall(r'serving (/\S+)', log)) == sorted(served) == sorted(channels)


def test_old_subprotocol_is_refused_and_no_time_capability(ros_node, publishers):
    """foxglove.websocket.v1-only clients get HTTP 400 (as from foxglove_bridge 3.x); no 'time'."""
    child, port, _served = start_monitor(len(PUBLISHED))
    try:
        async def session():
            with pytest.raises(websockets.InvalidStatus) as refused:
                async with websockets.connect(f'ws://127.0.0.1:{port}',
                                              subprotocols=['foxglove.websocket.v1']):
                    pass
            both = ['foxglove.websocket.v1', SUBPROTOCOL]
            async with websockets.connect(f'ws://127.0.0.1:{port}', subprotocols=both) as ws:
                return refused.value.response.status_code, ws.subprotocol, await read_json(ws)

        status, chosen, info = asyncio.run(session())
        code = child.stop(signal.SIGINT)
    finally:
        child.kill()
    assert status == 400 and chosen == SUBPROTOCOL
    assert info['op'] == 'serverInfo'
    assert 'time' not in info['capabilities']
    assert code == 0
    # The refusal is one line of the SDK's, in the monitor's log (docs/monitor.md).
    assert re.search(r'Dropping client 127\.0\.0\.1:\d+: handshake failed', ''.join(child.text))


def test_port_in_use_is_a_clear_error():
    with socket.socket() as taken:
        taken.bind(('127.0.0.1', 0))
        taken.listen()
        port = taken.getsockname()[1]
        result = subprocess.run(monitor_command(f'port:={port}'), env=child_env(),
                                capture_output=True, text=True, timeout=STARTUP_TIMEOUT_S)
    assert result.returncode == 2
    assert f'port {port}' in result.stderr and 'parameters host, port' in result.stderr
    assert 'Traceback' not in result.stderr


def test_default_selection_is_the_tire_topics():
    assert monitor.is_tire_topic('/fl/tire_wrench')
    assert monitor.is_tire_topic('/car/rr/patch_edges')
    assert monitor.is_tire_topic('/wheel_speed')
    assert monitor.is_tire_topic('/diagnostics')
    assert not monitor.is_tire_topic('/fl/diagnostics')
    assert not monitor.is_tire_topic('/fl/tire_wrench_raw')
    assert not monitor.is_tire_topic('/rosout')
