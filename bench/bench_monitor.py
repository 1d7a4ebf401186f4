"""
Cost of the live monitor: CPU per forwarded message, next to a bare raw rclpy subscriber.

Publishes geometry_msgs/WrenchStamped on /fl/tire_wrench at --rate Hz for --seconds, twice:
once to a baseline child (an rclpy node with one raw subscription, same QoS, that counts) and once
to tire_shell_monitor with a WebSocket client subscribed. After a warm-up second, prints for
each the child's CPU time per 1000 messages published in the window, the share of all messages
that arrived (at the client, for the monitor), and the ratio monitor / baseline. Both run in
the same invocation, on the same load.

    .venv/bin/python bench/bench_monitor.py --rate 1000 --seconds 5
"""

import argparse
import asyncio
import json
import os
import re
import signal
import subprocess
import sys
import threading
import time

from geometry_msgs.msg import WrenchStamped
import psutil
import rclpy
from rclpy.qos import QoSProfile
import websockets

TOPIC = '/fl/tire_wrench'
BASELINE = r"""
import signal, sys, rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.qos import QoSProfile, ReliabilityPolicy
from geometry_msgs.msg import WrenchStamped
rclpy.init()
node = rclpy.create_node('bench_monitor_baseline')
count = [0]
def on_message(data):
    count[0] += 1
qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT)
node.create_subscription(WrenchStamped, sys.argv[1], on_message, qos, raw=True)
print('ready', flush=True)
try:
    rclpy.spin(node)
except (KeyboardInterrupt, ExternalShutdownException):
    pass
print('count', count[0], flush=True)
"""


def env():
    child_env = dict(os.environ)
    child_env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    child_env['PYTHONUNBUFFERED'] = '1'
    return child_env


def publish(node, publisher, rate_hz, seconds):
    """Publish at ``rate_hz`` (absolute schedule, so a late tick does not drift); return count."""
    period_ns = int(1e9 / rate_hz)
    start_ns = time.monotonic_ns()
    count = int(rate_hz * seconds)
    msg = WrenchStamped()
    for i in range(count):
        msg.wrench.force.z = 3000.0 + i
        publisher.publish(msg)
        delay_ns = start_ns + (i + 1) * period_ns - time.monotonic_ns()
        if delay_ns > 0:
            time.sleep(delay_ns / 1e9)
    return count


def wait_subscribed(publisher, timeout_s=30.0):
    end = time.monotonic() + timeout_s
    while publisher.get_subscription_count() == 0 and time.monotonic() < end:
        time.sleep(0.05)


def run_baseline(node, publisher, rate_hz, seconds):
    proc = subprocess.Popen([sys.executable, '-c', BASELINE, TOPIC], env=env(),
                            stdout=subprocess.PIPE, text=True)
    proc.stdout.readline()
    wait_subscribed(publisher)
    # A warm-up second (not in the CPU window) lets discovery match both ways.
    warm = publish(node, publisher, rate_hz, 1.0)
    cpu0 = psutil.Process(proc.pid).cpu_times()
    sent = publish(node, publisher, rate_hz, seconds)
    time.sleep(0.2)
    cpu1 = psutil.Process(proc.pid).cpu_times()
    proc.send_signal(signal.SIGINT)
    out, _ = proc.communicate(timeout=20)
    received = int(re.search(r'count (\d+)', out).group(1))
    return warm + sent, sent, received, (cpu1.user + cpu1.system) - (cpu0.user + cpu0.system)


def run_monitor(node, publisher, rate_hz, seconds):
    script = os.path.join(os.path.dirname(sys.executable), 'tire_shell_monitor')
    proc = subprocess.Popen([script, '--ros-args', '-p', 'port:=0', '-p', 'qos_depth:=100'],
                            env=env(), stderr=subprocess.PIPE, text=True)
    lines = []
    port = None
    while port is None:
        line = proc.stderr.readline()
        lines.append(line)
        match = re.search(r'ws://127\.0\.0\.1:(\d+)', line)
        if match:
            port = int(match.group(1))
    while not any(f'serving {TOPIC}' in line for line in lines):
        lines.append(proc.stderr.readline())
    threading.Thread(target=lambda: [lines.append(x) for x in proc.stderr], daemon=True).start()
    received = [0]
    subscribed = threading.Event()
    done = threading.Event()

    async def client():
        async with websockets.connect(f'ws://127.0.0.1:{port}',
                                      subprotocols=['foxglove.sdk.v1'], max_queue=None) as ws:
            channel_id = None
            while channel_id is None:
                message = json.loads(await ws.recv())
                if message.get('op') == 'advertise':
                    for channel in message['channels']:
                        if channel['topic'] == TOPIC:
                            channel_id = channel['id']
            await ws.send(json.dumps({'op': 'subscribe',
                                      'subscriptions': [{'id': 1, 'channelId': channel_id}]}))
            subscribed.set()
            while not done.is_set():
                try:
                    frame = await asyncio.wait_for(ws.recv(), 0.5)
                except asyncio.TimeoutError:
                    continue
                if isinstance(frame, bytes):
                    received[0] += 1

    thread = threading.Thread(target=lambda: asyncio.run(client()), daemon=True)
    thread.start()
    subscribed.wait(30)
    wait_subscribed(publisher)
    warm = publish(node, publisher, rate_hz, 1.0)
    cpu0 = psutil.Process(proc.pid).cpu_times()
    sent = publish(node, publisher, rate_hz, seconds)
    time.sleep(0.2)
    cpu1 = psutil.Process(proc.pid).cpu_times()
    time.sleep(0.5)
    done.set()
    thread.join(5)
    proc.send_signal(signal.SIGINT)
    proc.wait(timeout=20)
    return warm + sent, sent, received[0], (cpu1.user + cpu1.system) - (cpu0.user + cpu0.system)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--rate', type=float, default=1000.0, help='publish rate [Hz]')
    parser.add_argument('--seconds', type=float, default=5.0, help='measured window [s]')
    args = parser.parse_args()
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    rclpy.init()
    node = rclpy.create_node('bench_monitor_publisher')
    publisher = node.create_publisher(WrenchStamped, TOPIC, QoSProfile(depth=100))
    try:
        results = {
            'baseline raw subscriber': run_baseline(node, publisher, args.rate, args.seconds),
            'tire_shell_monitor + client': run_monitor(node, publisher, args.rate, args.seconds),
        }
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    print(f'{args.rate:.0f} Hz WrenchStamped for {args.seconds:.1f} s, '
          f'ROS_DOMAIN_ID={os.environ.get("ROS_DOMAIN_ID", "0")}')
    per_k = {}
    for name, (total, window, received, cpu_s) in results.items():
        per_k[name] = 1000.0 * cpu_s / window
        print(f'  {name:30s} received {received}/{total} ({100.0 * received / total:.1f} %), '
              f'CPU {per_k[name] * 1000.0:.1f} ms per 1000 messages published')
    names = list(per_k)
    print(f'  ratio monitor / baseline CPU per message: {per_k[names[1]] / per_k[names[0]]:.2f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
