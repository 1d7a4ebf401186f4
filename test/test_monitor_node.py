"""
The real tire node and the monitor together: what Foxglove receives is what the node published.

``tire_shell_node`` runs in namespace /fl, ``tire_shell_monitor`` next to it; this process
drives the node's inputs, collects its outputs over DDS, and compares them with the messages a
WebSocket client decodes from the monitor.
"""

import asyncio
import json

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
import pytest
from rclpy.serialization import deserialize_message
from std_msgs.msg import Float64, Float64MultiArray
import websockets

from node_harness import Peer, start_node, temp_dir
from test_monitor import (
    Child,
    monitor_command,
    parse_message_data,
    read_json,
    RECEIVE_TIMEOUT_S,
    RESEND_S,
    STARTUP_TIMEOUT_S,
    SUBPROTOCOL,
)
from tire_shell_ros.outputs import STATE_FIELDS

NS = '/fl'
OUTPUTS = {
    f'{NS}/tire_wrench': WrenchStamped,
    f'{NS}/tire_state': Float64MultiArray,
    f'{NS}/patch_edges': Float64MultiArray,
}
SAMPLES_PER_TOPIC = 3


@pytest.fixture(scope='module')
def wheel():
    """Yield (peer, publishers, collected outputs) once the node answers its inputs."""
    node = start_node(temp_dir(), namespace=NS, params={'frame_id': 'fl_wheel'})
    peer = Peer('test_monitor_node_peer')
    try:
        speed = peer.publisher(Float64, f'{NS}/wheel_speed')
        deflection = peer.publisher(Float64, f'{NS}/deflection')
        collected = {topic: peer.collect(msg_type, topic) for topic, msg_type in OUTPUTS.items()}
        peer.collect(DiagnosticArray, '/diagnostics')
        assert peer.wait_for_graph(publishers=[speed, deflection], topics=list(OUTPUTS),
                                   timeout=STARTUP_TIMEOUT_S), node.output()
        assert peer.publish_until(
            [(deflection, Float64(data=0.02)), (speed, Float64(data=30.0))],
            lambda: all(collected.values()), STARTUP_TIMEOUT_S), node.output()
        yield peer, speed, deflection, collected
    finally:
        peer.close()
        code = node.stop()
        assert code == 0, node.output()


def test_monitor_forwards_exactly_what_the_node_published(wheel):
    peer, speed, deflection, collected = wheel
    child = Child(monitor_command('port:=0', 'discovery_period:=0.2'))
    try:
        port = int(child.wait_for(r'ws://127\.0\.0\.1:(\d+)').group(1))
        served = set()
        while not set(OUTPUTS) | {'/diagnostics'} <= served:
            served.add(child.wait_for(r'serving (/\S+)').group(1))

        async def session():
            async with websockets.connect(f'ws://127.0.0.1:{port}',
                                          subprotocols=[SUBPROTOCOL]) as ws:
                channels = {}
                while not set(OUTPUTS) <= set(channels):
                    message = await read_json(ws)
                    if message['op'] == 'advertise':
                        channels.update({c['topic']: c for c in message['channels']})
                by_id = dict(enumerate(sorted(OUTPUTS), start=1))
                await ws.send(json.dumps({'op': 'subscribe', 'subscriptions': [
                    {'id': i, 'channelId': channels[t]['id']} for i, t in by_id.items()]}))
                received = {topic: [] for topic in OUTPUTS}
                step = 0
                while any(len(v) < SAMPLES_PER_TOPIC for v in received.values()):
                    # A new operating point each round, so matching values are not a fluke.
                    # Deflection and speed are two topics, not ordered against each other: a
                    # round's output may use the last round's deflection, never an old speed.
                    step += 1
                    before = {topic: len(collected[topic]) for topic in OUTPUTS}
                    forwarded = {topic: len(got) for topic, got in received.items()}
                    deflection.publish(Float64(data=0.015 + 0.0005 * step))
                    speed.publish(Float64(data=20.0 + step))
                    # The round's outputs, over DDS and through the monitor. RESEND_S only
                    # paces: a best-effort sample lost on the way is made up by the next round,
                    # and the checks below judge what arrived, not when.
                    peer.spin_until(lambda: all(len(collected[topic]) > before[topic]
                                                for topic in OUTPUTS), RESEND_S)
                    try:
                        while any(len(received[topic]) <= forwarded[topic] for topic in OUTPUTS):
                            frame = await asyncio.wait_for(ws.recv(), RESEND_S)
                            if isinstance(frame, bytes):
                                sub_id, _log_time_ns, payload = parse_message_data(frame)
                                topic = by_id[sub_id]
                                received[topic].append(
                                    deserialize_message(payload, OUTPUTS[topic]))
                    except asyncio.TimeoutError:
                        pass  # a sample was lost: the next round sends another
                return channels, received

        channels, received = asyncio.run(asyncio.wait_for(session(), RECEIVE_TIMEOUT_S))
        # The DDS copies of the last messages may still be in flight to this process.
        peer.spin_until(lambda: all(
            message in collected[topic] for topic, got in received.items() for message in got),
            STARTUP_TIMEOUT_S)
    finally:
        child.kill()

    assert channels[f'{NS}/tire_wrench']['schemaName'] == 'geometry_msgs/msg/WrenchStamped'
    for topic, got in received.items():
        assert len(got) >= SAMPLES_PER_TOPIC, topic
        for message in got:
            assert message in collected[topic], topic
    loads_N = {m.wrench.force.z for m in received[f'{NS}/tire_wrench']}
    assert len(loads_N) > 1 and all(load_N > 0.0 for load_N in loads_N)
    assert all(m.header.frame_id == 'fl_wheel' for m in received[f'{NS}/tire_wrench'])
    assert all([d.label for d in m.layout.dim] == list(STATE_FIELDS)
               for m in received[f'{NS}/tire_state'])
