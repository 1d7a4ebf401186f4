"""
Benchmark tire_shell_node: four wheels, each fed wheel speed and deflection at 1 kHz.

The four nodes start the way launch/tire_shell.launch.py starts them (its
``wheel_node_settings``, the installed config/params.yaml), in JointState mode so each input
carries a stamp: latency is output receive time minus that stamp (same machine, same clock).
One feeder process per wheel publishes ``/<w>/joint_states`` and ``/<w>/deflection`` on a
fixed schedule and receives ``/<w>/tire_wrench``. The run is repeated for each executor (the
node parameter ``executor``) and printed side by side, with the events executor's figures as a
ratio of the default (single_threaded) executor's from the same run. A baseline row,
``echo_events``, runs do-nothing rclpy nodes (same topics, same executor, JointState stamp
copied into a wrench) in place of the tire nodes: what rclpy and DDS cost before any tire
work. The feeders spin an EventsExecutor (the lightest here) with ``spin_once``.

    .venv/bin/python bench/bench_node.py                 # 30 s per executor
    .venv/bin/python bench/bench_node.py --duration 5    # a quick try

Drops are JointState messages published minus wrenches received (after a 1 s drain).
"""

import argparse
import json
import os
import pathlib
import subprocess
import sys
import tempfile
import time

HERE = pathlib.Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / 'test'))

# echo_events: the baseline, a do-nothing rclpy node per wheel with the same I/O.
EXECUTORS = ('echo_events', 'single_threaded', 'events')


def run_feeder(wheel, duration_s, rate_hz, start_at_ns, reliability='reliable', omega_rad_s=40.0,
               deflection_m=0.02):
    """Feed one wheel on schedule and measure its outputs; print one JSON line."""
    from geometry_msgs.msg import WrenchStamped
    import rclpy
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64

    rclpy.init()
    node = rclpy.create_node(f'bench_feeder_{wheel}')
    from rclpy.experimental import EventsExecutor
    # The lightest executor here for the feeders, so the nodes get the CPU (spin_once only:
    # see tire_shell_node.spin).
    executor = EventsExecutor()
    executor.add_node(node)
    latencies_ns = []
    received = [0]

    def on_wrench(msg):
        now_ns = time.time_ns()
        stamp = msg.header.stamp
        latencies_ns.append(now_ns - (stamp.sec * 1_000_000_000 + stamp.nanosec))
        received[0] += 1

    from rclpy.qos import QoSProfile, ReliabilityPolicy
    # The same depth as the nodes' (config/params.yaml qos_depth).
    qos = QoSProfile(depth=100, reliability=(
        ReliabilityPolicy.BEST_EFFORT if reliability == 'best_effort'
        else ReliabilityPolicy.RELIABLE))
    joints = node.create_publisher(JointState, f'/{wheel}/joint_states', qos)
    deflection = node.create_publisher(Float64, f'/{wheel}/deflection', qos)
    node.create_subscription(WrenchStamped, f'/{wheel}/tire_wrench', on_wrench,
                             QoSProfile(depth=100, reliability=qos.reliability))
    deadline = time.monotonic() + 60.0
    while time.monotonic() < deadline and not (
            joints.get_subscription_count() and deflection.get_subscription_count()
            and node.count_publishers(f'/{wheel}/tire_wrench')):
        executor.spin_once(timeout_sec=0.05)
    # Prime: make sure the node has matched us both ways before the clock starts.
    js = JointState(name=[f'{wheel}_wheel_joint'], velocity=[omega_rad_s])
    d_msg = Float64(data=deflection_m)
    while time.monotonic() < deadline and received[0] == 0:
        deflection.publish(d_msg)
        _stamp(js.header.stamp, time.time_ns())
        joints.publish(js)
        end = time.monotonic() + 0.1
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.02)
    while time.time_ns() < start_at_ns:
        executor.spin_once(timeout_sec=max(0.0, min(0.05, (start_at_ns - time.time_ns()) * 1e-9)))
    latencies_ns.clear()
    received[0] = 0
    period_ns = int(1e9 / rate_hz)
    count = int(duration_s * rate_hz)
    next_ns = start_at_ns
    sent = 0
    lag_max_ns = 0
    while sent < count:
        now_ns = time.time_ns()
        if now_ns >= next_ns:
            lag_max_ns = max(lag_max_ns, now_ns - next_ns)
            deflection.publish(d_msg)
            _stamp(js.header.stamp, time.time_ns())
            joints.publish(js)
            sent += 1
            next_ns += period_ns
        else:
            executor.spin_once(timeout_sec=(next_ns - now_ns) * 1e-9)
    sent_done_ns = time.time_ns()
    end = time.monotonic() + 1.0
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.05)
    result = {'wheel': wheel, 'sent': sent, 'received': received[0],
              'send_s': (sent_done_ns - start_at_ns) * 1e-9, 'max_send_lag_ms': lag_max_ns * 1e-6,
              'latencies_ns': latencies_ns}
    print(json.dumps(result), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()


def run_echo(wheel, executor_name, reliability='reliable'):
    """Baseline: the same I/O as one tire node with no work (JointState stamp -> wrench)."""
    from geometry_msgs.msg import WrenchStamped
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64

    from tire_shell_ros.node.tire_shell_node import make_executor, spin

    rclpy.init()
    node = rclpy.create_node('echo_node', namespace=f'/{wheel}')
    qos = QoSProfile(depth=100, reliability=(
        ReliabilityPolicy.BEST_EFFORT if reliability == 'best_effort'
        else ReliabilityPolicy.RELIABLE))
    wrench = WrenchStamped()
    publisher = node.create_publisher(WrenchStamped, 'tire_wrench', qos)
    latest = [0.0]

    def on_joint_state(msg):
        wrench.header.stamp = msg.header.stamp
        wrench.wrench.force.z = latest[0]
        publisher.publish(wrench)

    def on_deflection(msg):
        latest[0] = msg.data

    node.create_subscription(JointState, 'joint_states', on_joint_state, qos)
    node.create_subscription(Float64, 'deflection', on_deflection, qos)
    executor = make_executor(executor_name)
    executor.add_node(node)
    try:
        spin(executor, executor_name)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


class _Child:
    """A baseline echo process with the NodeProcess ``pid``/``stop`` interface."""

    def __init__(self, command, env):
        self.process = subprocess.Popen(command, env=env, stdout=subprocess.DEVNULL,
                                        stderr=subprocess.DEVNULL)
        self.pid = self.process.pid

    def stop(self):
        self.process.send_signal(2)
        try:
            return self.process.wait(timeout=20)
        except subprocess.TimeoutExpired:
            self.process.kill()
            return self.process.wait(timeout=10)


def _stamp(stamp, ns):
    stamp.sec, stamp.nanosec = divmod(ns, 1_000_000_000)


def _percentile(values, q):
    import numpy as np
    return float(np.percentile(np.asarray(values, dtype=float), q)) if values else float('nan')


def run_executor(executor, params_file, duration_s, rate_hz, log_dir, wheels=None,
                 reliability='reliable'):
    """Start four wheels with ``executor``, feed them, return the summary dict."""
    import psutil

    from node_harness import launch_wheels, ros_env

    if executor.startswith('echo_'):
        # Baseline: do-nothing rclpy nodes with the same topics and executor.
        nodes = {w: _Child([sys.executable, __file__, '--echo', w, '--echo-executor',
                            executor[len('echo_'):], '--reliability', reliability], ros_env())
                 for w in (wheels or ('fl', 'fr', 'rl', 'rr'))}
    else:
        nodes = launch_wheels(params_file, log_dir, wheels=wheels, extra_params={
            'executor': executor, 'wheel_speed_source': 'joint_state',
            'joint_state_topic': 'joint_states', 'stale_timeout': 5.0,
            'qos_reliability': reliability})
    feeders = {}
    try:
        start_at_ns = time.time_ns() + int(12e9)  # start-up, discovery and priming
        for wheel in nodes:
            feeders[wheel] = subprocess.Popen(
                [sys.executable, __file__, '--feeder', wheel, '--duration', str(duration_s),
                 '--rate', str(rate_hz), '--start-at', str(start_at_ns),
                 '--reliability', reliability],
                stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=ros_env(), text=True)
        processes = {w: psutil.Process(p.pid) for w, p in nodes.items()}
        feeder_ps = {w: psutil.Process(p.pid) for w, p in feeders.items()}
        while time.time_ns() < start_at_ns:
            time.sleep(0.01)
        cpu0 = {w: p.cpu_times() for w, p in processes.items()}
        fcpu0 = {w: p.cpu_times() for w, p in feeder_ps.items()}
        t0 = time.monotonic()
        time.sleep(duration_s)
        cpu1 = {w: p.cpu_times() for w, p in processes.items()}
        fcpu1 = {w: p.cpu_times() for w, p in feeder_ps.items()}
        elapsed = time.monotonic() - t0
        results = {}
        for wheel, feeder in feeders.items():
            out, err = feeder.communicate(timeout=duration_s + 120)
            lines = [line for line in out.splitlines() if line.startswith('{')]
            if not lines:
                raise RuntimeError(f'feeder {wheel} failed:\n{err[-2000:]}')
            results[wheel] = json.loads(lines[-1])
    finally:
        for feeder in feeders.values():
            if feeder.poll() is None:
                feeder.kill()
        codes = {w: p.stop() for w, p in nodes.items()}

    def cpu_percent(before, after):
        return sum((after[w].user + after[w].system) - (before[w].user + before[w].system)
                   for w in before) / elapsed * 100.0

    latencies = [v for r in results.values() for v in r['latencies_ns']]
    sent = sum(r['sent'] for r in results.values())
    received = sum(r['received'] for r in results.values())
    send_s = max(r['send_s'] for r in results.values())
    return {
        'executor': executor, 'wheels': len(results), 'sent': sent, 'received': received,
        'drops': sent - received,
        # Each JointState comes with a deflection: two messages in per output.
        'node_in_per_s': 2 * sent / send_s, 'wrench_out_per_s': received / send_s,
        'send_rate_per_wheel': sent / len(results) / send_s,
        'node_cpu_percent': cpu_percent(cpu0, cpu1),
        'feeder_cpu_percent': cpu_percent(fcpu0, fcpu1),
        'p50_ms': _percentile(latencies, 50) * 1e-6, 'p99_ms': _percentile(latencies, 99) * 1e-6,
        'max_ms': (max(latencies) * 1e-6) if latencies else float('nan'),
        'max_send_lag_ms': max(r['max_send_lag_ms'] for r in results.values()),
        'node_exit_codes': codes,
    }


def main(argv=None):
    """Run the benchmark (or, with --feeder, one wheel's feeder)."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    parser.add_argument('--duration', type=float, default=30.0, help='seconds per executor')
    parser.add_argument('--rate', type=float, default=1000.0, help='input rate per wheel [Hz]')
    parser.add_argument('--executors', default=','.join(EXECUTORS),
                        help='comma separated: single_threaded,events')
    parser.add_argument('--params-file', default=None,
                        help='parameters file (default: the installed config/params.yaml)')
    parser.add_argument('--wheels', default=None,
                        help='comma separated subset of the launch file wheels (default: all 4)')
    parser.add_argument('--reliability', default='reliable', choices=('reliable', 'best_effort'),
                        help='QoS of inputs and outputs (node parameter qos_reliability)')
    parser.add_argument('--json', default=None, help='also write the summaries here')
    parser.add_argument('--feeder', default=None, help=argparse.SUPPRESS)
    parser.add_argument('--echo', default=None, help=argparse.SUPPRESS)
    parser.add_argument('--echo-executor', default='events', help=argparse.SUPPRESS)
    parser.add_argument('--start-at', type=int, default=0, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    os.environ.setdefault('ROS_DOMAIN_ID', '11')
    if args.echo:
        run_echo(args.echo, args.echo_executor, args.reliability)
        return 0
    if args.feeder:
        run_feeder(args.feeder, args.duration, args.rate, args.start_at, args.reliability)
        return 0
    from tire_shell_ros import paths
    params_file = args.params_file or str(paths.config_dir() / 'params.yaml')
    log_dir = pathlib.Path(tempfile.mkdtemp(prefix='bench_node_'))
    summaries = []
    for executor in args.executors.split(','):
        print(f'running {executor}: 4 wheels x {args.rate:g} Hz for {args.duration:g} s ...',
              flush=True)
        summaries.append(run_executor(executor, params_file, args.duration, args.rate, log_dir,
                                      wheels=args.wheels.split(',') if args.wheels else None,
                                      reliability=args.reliability))
    header = (f'{"executor":16s} {"in/s":>8s} {"out/s":>8s} {"drops":>6s} {"node CPU%":>9s} '
              f'{"feed CPU%":>9s} {"p50 ms":>7s} {"p99 ms":>7s} {"max ms":>7s}')
    print(f'\n{summaries[0]["wheels"]} wheels, {args.rate:g} Hz wheel speed (JointState) + '
          f'deflection each, {args.duration:g} s, {os.cpu_count()} cores')
    print(f'nodes started as launch/tire_shell.launch.py starts them, from {params_file}')
    print(header)
    for s in summaries:
        print(f'{s["executor"]:16s} {s["node_in_per_s"]:8.0f} {s["wrench_out_per_s"]:8.0f} '
              f'{s["drops"]:6d} {s["node_cpu_percent"]:9.1f} {s["feeder_cpu_percent"]:9.1f} '
              f'{s["p50_ms"]:7.3f} {s["p99_ms"]:7.3f} {s["max_ms"]:7.2f}')
    by_name = {s['executor']: s for s in summaries}
    for name, base_name in (('events', 'single_threaded'), ('events', 'echo_events'),
                            ('single_threaded', 'echo_events')):
        if name in by_name and base_name in by_name:
            other, base = by_name[name], by_name[base_name]
            print(f'ratio {name}/{base_name}: p50 {other["p50_ms"] / base["p50_ms"]:.2f}, '
                  f'p99 {other["p99_ms"] / base["p99_ms"]:.2f}, node CPU '
                  f'{other["node_cpu_percent"] / base["node_cpu_percent"]:.2f}')
    met = [s['executor'] for s in summaries if s['drops'] == 0 and s['p99_ms'] < 2.0
           and not s['executor'].startswith('echo_')]
    print(f'goal (0 drops, p99 < 2 ms) met by: {", ".join(met) or "none"}')
    if args.json:
        pathlib.Path(args.json).write_text(json.dumps(summaries, indent=2))
    return 0


if __name__ == '__main__':
    sys.exit(main())
