"""
The monitor against hostile clients (issue 17): a stop ends it, a flood does not fill its log.

Each test crafts its client itself: a raw WebSocket client on a plain socket that subscribes to
every channel and then never reads (the monitor's socket buffers fill while 4 wheels publish
``tire_state`` at 1 kHz), a TCP connection that never finishes its handshake, and a client that
sends 10 000 subscribe requests for channels that do not exist. The monitor runs as a child
process on a free port of 127.0.0.1, its DDS on this machine only.
"""

import asyncio
import base64
import json
import math
import os
import re
import signal
import socket
import struct
import subprocess
import sys
import time

import pytest
from rclpy.serialization import deserialize_message
from std_msgs.msg import Float64MultiArray
import websockets

from test_monitor import (
    Child,
    child_env,
    EXIT_TIMEOUT_S,
    monitor_command,
    parse_message_data,
    read_json,
    RECEIVE_TIMEOUT_S,
    STARTUP_TIMEOUT_S,
    SUBPROTOCOL,
)
from tire_shell_ros.ros import monitor

WHEELS = ('fl', 'fr', 'rl', 'rr')
TOPICS = tuple(f'/{wheel}/tire_state' for wheel in WHEELS)
FLOOD_RATE_HZ = 1000.0   # per wheel
# What issue 17 asks: a stop signal ends the monitor within a second, whatever the clients do.
STOP_LIMIT_S = 1.0
# A full socket: the monitor's send queue to the client [bytes] unchanged over this long [s].
FULL_STABLE_S = 1.0
FULL_TIMEOUT_S = 60.0
UNKNOWN_SUBSCRIBES = 10_000
SUBSCRIBE_BATCH = 500      # requests sent before waiting for the last one's reply
REFUSED_HANDSHAKES = 200
# The publisher ends itself after this long [s], should the test not stop it.
PUBLISHER_LIFETIME_S = 300.0

PUBLISHER = r"""
import sys, time
import rclpy
from std_msgs.msg import Float64MultiArray, MultiArrayDimension
from tire_shell_ros.outputs import STATE_FIELDS
rate_hz, lifetime_s, topics = float(sys.argv[1]), float(sys.argv[2]), sys.argv[3:]
rclpy.init()
node = rclpy.create_node('test_hostile_monitor_publisher')
publishers = [node.create_publisher(Float64MultiArray, topic, 10) for topic in topics]
message = Float64MultiArray()
message.layout.dim = [MultiArrayDimension(label=name, size=1, stride=1) for name in STATE_FIELDS]
print('ready', flush=True)
period_s, start_s = 1.0 / rate_hz, time.monotonic()
for i in range(int(rate_hz * lifetime_s)):
    message.data = [float(i) + 0.25 * k for k in range(len(STATE_FIELDS))]
    for publisher in publishers:
        publisher.publish(message)
    delay_s = start_s + (i + 1) * period_s - time.monotonic()
    if delay_s > 0:
        time.sleep(delay_s)
"""


class Publisher:
    """A child process publishing ``tire_state`` on ``TOPICS`` at ``rate_hz`` each."""

    def __init__(self, rate_hz):
        self.proc = subprocess.Popen(
            [sys.executable, '-c', PUBLISHER, str(rate_hz), str(PUBLISHER_LIFETIME_S), *TOPICS],
            env=child_env(), stdout=subprocess.PIPE, text=True)
        assert self.proc.stdout.readline().strip() == 'ready'

    def kill(self):
        self.proc.kill()
        self.proc.wait()


@pytest.fixture
def publisher(request):
    """Yield a running ``Publisher``; the rate [Hz] is the test's (indirect) parameter."""
    child = Publisher(request.param)
    try:
        yield child
    finally:
        child.kill()


def start_monitor():
    """Start the monitor; return it and its port once it serves every topic of ``TOPICS``."""
    child = Child(monitor_command('port:=0', 'discovery_period:=0.2'))
    port = int(child.wait_for(r'serving Foxglove WebSocket on ws://127\.0\.0\.1:(\d+)').group(1))
    served = set()
    while not set(TOPICS) <= served:
        served.add(child.wait_for(r'serving (/\S+)').group(1))
    return child, port


def start_monitor_without_topics():
    """Start the monitor on a free port; return it and its port (no topic needed)."""
    child = Child(monitor_command('port:=0', 'topics:=[/test_hostile_monitor/none]'))
    port = int(child.wait_for(r'serving Foxglove WebSocket on ws://127\.0\.0\.1:(\d+)').group(1))
    return child, port


def stop_within_limit(child):
    """SIGINT the monitor; return (exit code, seconds from the signal to the exit)."""
    start_s = time.monotonic()
    child.proc.send_signal(signal.SIGINT)
    try:
        code = child.proc.wait(timeout=EXIT_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        pytest.fail(f'monitor still up {EXIT_TIMEOUT_S} s after SIGINT; its stderr:\n'
                    f'{"".join(child.text)}')
    elapsed_s = time.monotonic() - start_s
    child._reader.join(timeout=5.0)
    return code, elapsed_s


class RawClient:
    """
    A Foxglove WebSocket client on a plain socket, so nothing reads behind the test's back.

    ``websockets`` reads its socket in the background; this one reads only when told to, and
    with a small receive buffer its socket is full after a few frames.
    """

    def __init__(self, port, receive_buffer_bytes=4096):
        self.sock = socket.socket()
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, receive_buffer_bytes)
        self.sock.settimeout(RECEIVE_TIMEOUT_S)
        self.sock.connect(('127.0.0.1', port))
        key = base64.b64encode(os.urandom(16)).decode()
        self.sock.sendall(
            f'GET / HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\n'
            f'Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n'
            f'Sec-WebSocket-Protocol: {SUBPROTOCOL}\r\n\r\n'.encode())
        response = b''
        while not response.endswith(b'\r\n\r\n'):
            response += self._exactly(1)
        assert response.startswith(b'HTTP/1.1 101'), response

    @property
    def local_port(self):
        return self.sock.getsockname()[1]

    def _exactly(self, count):
        data = b''
        while len(data) < count:
            chunk = self.sock.recv(count - len(data))
            if not chunk:
                raise EOFError('server closed the connection')
            data += chunk
        return data

    def read_frame(self):
        """Return (opcode, payload) of the next server frame (servers never mask)."""
        head = self._exactly(2)
        length = head[1] & 0x7F
        if length == 126:
            length = struct.unpack('>H', self._exactly(2))[0]
        elif length == 127:
            length = struct.unpack('>Q', self._exactly(8))[0]
        return head[0] & 0x0F, self._exactly(length)

    def send_text(self, text):
        """Send one masked text frame (a client must mask, RFC 6455 section 5.3)."""
        data = text.encode()
        mask = os.urandom(4)
        if len(data) < 126:
            length = bytes([0x80 | len(data)])
        else:
            length = bytes([0x80 | 126]) + struct.pack('>H', len(data))
        masked = bytes(byte ^ mask[i % 4] for i, byte in enumerate(data))
        self.sock.sendall(bytes([0x81]) + length + mask + masked)

    def channels(self, topics):
        """Read until every topic of ``topics`` is advertised; return {topic: channel id}."""
        found = {}
        while not set(topics) <= set(found):
            opcode, payload = self.read_frame()
            message = json.loads(payload) if opcode == 0x1 else {}
            if message.get('op') == 'advertise':
                found.update({c['topic']: c['id'] for c in message['channels']})
        return found

    def close(self):
        self.sock.close()


def server_send_queue_bytes(server_port, client_port):
    """
    Return the bytes the server's socket holds for the client, unsent or unacknowledged.

    Read from the kernel's table of TCP sockets (``/proc/net/tcp``: ``tx_queue``), for the
    connection from ``server_port`` to ``client_port``; None if there is none.
    """
    for table in ('/proc/net/tcp', '/proc/net/tcp6'):
        with open(table, encoding='ascii') as rows:
            for row in list(rows)[1:]:
                fields = row.split()
                local_port = int(fields[1].rsplit(':', 1)[1], 16)
                remote_port = int(fields[2].rsplit(':', 1)[1], 16)
                if (local_port, remote_port) == (server_port, client_port):
                    return int(fields[4].split(':')[0], 16)
    return None


def wait_until_full(server_port, client_port, monitor_child):
    """Wait until the server's send queue to the client stops growing; return its size."""
    deadline_s = time.monotonic() + FULL_TIMEOUT_S
    last, stable_since_s = None, None
    while time.monotonic() < deadline_s:
        assert monitor_child.proc.poll() is None, ''.join(monitor_child.text)
        queued = server_send_queue_bytes(server_port, client_port)
        now_s = time.monotonic()
        if not queued or queued != last:
            last, stable_since_s = queued, now_s
        elif now_s - stable_since_s >= FULL_STABLE_S:
            return queued
        time.sleep(0.1)
    pytest.fail(f'the send queue to the client never filled (last {last} bytes)')


@pytest.mark.parametrize('publisher', [FLOOD_RATE_HZ], indirect=True)
def test_sigint_ends_the_monitor_within_a_second_with_a_client_that_never_reads(publisher):
    child, port = start_monitor()
    client = None
    try:
        client = RawClient(port)
        channels = client.channels(TOPICS)
        client.send_text(json.dumps({'op': 'subscribe', 'subscriptions': [
            {'id': i, 'channelId': channel_id}
            for i, channel_id in enumerate(channels.values(), start=1)]}))
        # From here on the client reads nothing: the kernel buffers between the two fill.
        queued = wait_until_full(port, client.local_port, child)
        code, elapsed_s = stop_within_limit(child)
    finally:
        child.kill()
        if client is not None:
            client.close()
    log = ''.join(child.text)
    assert queued > 0
    assert code == 0, log
    assert elapsed_s < STOP_LIMIT_S, f'exit {elapsed_s:.3f} s after SIGINT\n{log}'
    # The client was dropped, not waited for, and the stop was otherwise complete.
    assert re.search(r'1 client connection\(s\) did not take the close .*: reset', log), log
    assert 'server stopped; messages forwarded' in log
    assert 'Traceback' not in log


def test_sigint_ends_the_monitor_within_a_second_with_a_handshake_never_finished():
    child, port = start_monitor_without_topics()
    silent = socket.create_connection(('127.0.0.1', port))
    half = socket.create_connection(('127.0.0.1', port))
    try:
        half.sendall(b'GET / HTTP/1.1\r\nHost: 127.0.0.1\r\n')  # and never the blank line
        # The server accepted both (they appear in the kernel's table from its port).
        deadline_s = time.monotonic() + STARTUP_TIMEOUT_S
        while any(server_send_queue_bytes(port, s.getsockname()[1]) is None
                  for s in (silent, half)) and time.monotonic() < deadline_s:
            time.sleep(0.05)
        code, elapsed_s = stop_within_limit(child)
    finally:
        child.kill()
        silent.close()
        half.close()
    log = ''.join(child.text)
    assert code == 0, log
    assert elapsed_s < STOP_LIMIT_S, f'exit {elapsed_s:.3f} s after SIGINT\n{log}'
    assert 'Traceback' not in log


async def flood_unknown_subscribes(port, count):
    """Send ``count`` subscribe requests for channels that do not exist; return the seconds."""
    start_s = time.monotonic()
    async with websockets.connect(f'ws://127.0.0.1:{port}', subprotocols=[SUBPROTOCOL],
                                  max_queue=None) as ws:
        for first in range(0, count, SUBSCRIBE_BATCH):
            last = min(first + SUBSCRIBE_BATCH, count) - 1
            for i in range(first, last + 1):
                await ws.send(json.dumps({'op': 'subscribe', 'subscriptions': [
                    {'id': i + 1, 'channelId': 1_000_000 + i}]}))
            # The replies come in order: the batch's last one means all of it was handled.
            while True:
                reply = await asyncio.wait_for(read_json(ws), RECEIVE_TIMEOUT_S)
                if reply.get('op') == 'status' and reply['message'].endswith(
                        f': {1_000_000 + last}'):
                    break
    return time.monotonic() - start_s


async def refused_handshakes(port, count):
    """Open ``count`` connections that offer only the old subprotocol (each refused)."""
    start_s = time.monotonic()
    for _ in range(count):
        with pytest.raises(websockets.InvalidStatus):
            async with websockets.connect(f'ws://127.0.0.1:{port}',
                                          subprotocols=['foxglove.websocket.v1']):
                pass
    return time.monotonic() - start_s


async def receive_one(port, topic):
    """Subscribe to ``topic`` as a well-behaved client; return one message decoded."""
    async with websockets.connect(f'ws://127.0.0.1:{port}', subprotocols=[SUBPROTOCOL]) as ws:
        channel_id = None
        while channel_id is None:
            message = await read_json(ws)
            if message.get('op') == 'advertise':
                channel_id = next((c['id'] for c in message['channels']
                                   if c['topic'] == topic), None)
        await ws.send(json.dumps({'op': 'subscribe',
                                  'subscriptions': [{'id': 7, 'channelId': channel_id}]}))
        while True:
            frame = await ws.recv()
            if isinstance(frame, bytes):
                subscription_id, _log_time_ns, payload = parse_message_data(frame)
                assert subscription_id == 7
                return deserialize_message(payload, Float64MultiArray)


def windows_in(seconds):
    """Rate-limit windows a flood lasting ``seconds`` can touch."""
    return 1 + math.ceil(seconds / monitor.LOG_WINDOW_S)


def suppressed(log, pattern):
    """Sum the counts of the summary lines about lines like ``pattern``."""
    return sum(int(n) for n in re.findall(rf'(\d+) more line\(s\) like .*{pattern}', log))


@pytest.mark.parametrize('publisher', [50.0], indirect=True)
def test_a_flood_of_bad_requests_writes_a_few_log_lines_and_good_clients_are_served(publisher):
    child, port = start_monitor()
    try:
        async def session():
            flood_s = await flood_unknown_subscribes(port, UNKNOWN_SUBSCRIBES)
            refused_s = await refused_handshakes(port, REFUSED_HANDSHAKES)
            good = await asyncio.wait_for(receive_one(port, TOPICS[0]), RECEIVE_TIMEOUT_S)
            return flood_s, refused_s, good

        flood_s, refused_s, good = asyncio.run(session())
        code = child.stop(signal.SIGINT)
    finally:
        child.kill()
    log = ''.join(child.text)
    assert code == 0, log

    # Every bad request is either logged or counted in a summary line; the log holds a few.
    unknown = re.findall(r'attempted to subscribe to unknown channel: \d+', log)
    unknown_summaries = re.findall(r'more line\(s\) like .*unknown channel', log)
    assert len(unknown) + suppressed(log, 'unknown channel') == UNKNOWN_SUBSCRIBES
    assert len(unknown) <= monitor.LOG_BURST * windows_in(flood_s)
    assert len(unknown_summaries) <= windows_in(flood_s)
    refused = re.findall(r'Dropping client 127\.0\.0\.1:\d+: handshake failed', log)
    assert len(refused) + suppressed(log, 'handshake failed') == REFUSED_HANDSHAKES
    assert len(refused) <= monitor.LOG_BURST * windows_in(refused_s)
    assert len(log.splitlines()) < 40, log

    # A good client, after all that, gets what the wheels publish.
    assert [d.label for d in good.layout.dim][:2] == ['omega_rad_s', 'deflection_m']
    assert good.data[1] == good.data[0] + 0.25
    assert 'Traceback' not in log


def test_log_rate_limit_keeps_a_burst_per_key_and_counts_the_rest():
    limit = monitor.LogRateLimit(burst=3, window_s=10.0, max_keys=4)
    a, b = ('10.0.0.1', 'kind a'), ('10.0.0.2', 'kind a')
    assert [limit.admit(a, 40, 100.0 + 0.001 * i) for i in range(10)] == [True] * 3 + [False] * 7
    assert limit.admit(b, 40, 100.5)          # another client has a budget of its own
    assert limit.summaries(105.0) == []       # the windows are still open
    assert limit.admit(a, 40, 110.0)          # a new window for a ...
    assert limit.summaries(110.0) == [(a, 7, 40)]   # ... closes the old one, counted once
    assert limit.summaries(130.0) == []       # b suppressed nothing; a's new window neither
    for i in range(10):                       # more keys than tracked share one budget
        limit.admit((f'10.0.1.{i}', 'kind a'), 30, 200.0)
    assert limit.summaries(None) == [(monitor.LOG_OVERFLOW_KEY, 3, 30)]


def test_log_key_blanks_addresses_and_numbers():
    host, kind = monitor.log_key('Client 127.0.0.1:5555 attempted to subscribe to unknown '
                                 'channel: 123')
    assert host == '127.0.0.1'
    assert kind == 'Client <client> attempted to subscribe to unknown channel: #'
    assert monitor.log_key('Dropping client [::1]:40000: handshake failed') == (
        '::1', 'Dropping client <client>: handshake failed')
    assert monitor.log_key('Shutting down') == (None, 'Shutting down')
    assert len(monitor.log_key('x' * 10_000)[1]) == 80
