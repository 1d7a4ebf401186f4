"""
Benchmark tire_shell_node: four wheels, each fed wheel speed and deflection at 1 kHz.

The wheels start the way launch/tire_shell.launch.py starts them (its ``process_settings``
for a ``mode``, the installed config/params.yaml), in JointState mode so each input carries a
stamp: latency is the wrench's receive time minus the stamp of the JointState it answers,
stamped just before that JointState is published (same machine, same clock). One feeder
process serves every wheel: each millisecond it publishes, for each wheel in turn,
``/<w>/deflection`` then a freshly stamped ``/<w>/joint_states``, and it receives every
``/<w>/tire_wrench``. The feeder is apparatus, so it is kept light: an EventsExecutor, one
process, no garbage collection while it measures, percentiles computed after the run.

Each row is one configuration, run in turn in the same invocation and printed side by side:
``<mode>/<executor>`` starts the tire nodes in launch ``mode`` (``one_process`` or
``per_wheel``) with node parameter ``executor``; ``echo/<mode>/<executor>`` is the baseline,
do-nothing rclpy nodes with the same topics hosted the same way (the JointState stamp copied
into a wrench): what rclpy and DDS cost before any tire work.

    .venv/bin/python bench/bench_node.py                 # 30 s per row
    .venv/bin/python bench/bench_node.py --duration 5    # a quick try
    .venv/bin/python bench/bench_node.py --rows one_process/events --wheels fl

Drops are JointState messages published minus wrenches received (after a 1 s drain). CPU is
per process group (the wheel processes, the feeder; every thread), in % of one core;
``us/out`` is the wheel processes' CPU time per wrench received; ``RSS MiB`` their resident
memory at the end. ``load`` is the 1-minute
load average when the row started: the machine is shared, and other work shows there.
"""

import argparse
import array
import gc
import json
import os
import pathlib
import struct
import subprocess
import sys
import tempfile
import time

HERE = pathlib.Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / 'test'))

WHEELS = ('fl', 'fr', 'rl', 'rr')
# Baseline first, then the default executor and the fastest, in the launch file's default
# mode, then the fastest one process per wheel (what the process count costs).
ROWS = ('echo/one_process/events', 'one_process/single_threaded', 'one_process/events',
        'per_wheel/events')
MODES = ('one_process', 'per_wheel')
EXECUTORS = ('single_threaded', 'events')
GOAL_P99_MS = 2.0


def parse_row(text):
    """Return ``(is_echo, mode, executor)`` for a row name such as ``echo/one_process/events``."""
    parts = text.split('/')
    echo = parts[0] == 'echo'
    if echo:
        parts = parts[1:]
    if len(parts) != 2 or parts[0] not in MODES or parts[1] not in EXECUTORS:
        raise argparse.ArgumentTypeError(
            f'row {text!r}: expected [echo/]MODE/EXECUTOR, MODE one of {", ".join(MODES)}, '
            f'EXECUTOR one of {", ".join(EXECUTORS)}')
    return echo, parts[0], parts[1]


def _qos(reliability):
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    # The same depth as the nodes' (config/params.yaml qos_depth).
    return QoSProfile(depth=1000, reliability=(
        ReliabilityPolicy.BEST_EFFORT if reliability == 'best_effort'
        else ReliabilityPolicy.RELIABLE))


def joint_state_cdr(joint, velocity):
    """
    Return a sensor_msgs/JointState with one joint as CDR bytes (a bytearray) to stamp in place.

    The exact bytes a DDS publisher of ``JointState(name=[joint], velocity=[velocity])`` sends
    (little-endian plain CDR); the stamp is at bytes 4..12 (int32 sec, uint32 nanosec).
    """
    name = joint.encode() + b'\x00'
    body = bytearray(struct.pack('<iII', 0, 0, 1) + b'\x00\x00\x00\x00')  # stamp, frame_id ''
    body += struct.pack('<II', 1, len(name)) + name
    body += b'\x00' * (-len(body) % 4)
    body += struct.pack('<II', 0, 1)                        # position: none; velocity: one
    body += b'\x00' * (-len(body) % 8)
    body += struct.pack('<dI', velocity, 0)                 # the velocity; effort: none
    return bytearray(b'\x00\x01\x00\x00') + body


def run_feeder(wheels, duration_s, rate_hz, start_at_ns, reliability='reliable',
               omega_rad_s=40.0, deflection_m=0.02, trace=None):
    """Feed every wheel on schedule from one process, measure the outputs; print one JSON line."""
    from geometry_msgs.msg import WrenchStamped
    import rclpy
    from rclpy.experimental import EventsExecutor
    from rclpy.serialization import deserialize_message, serialize_message
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64

    rclpy.init()
    node = rclpy.create_node('bench_feeder')
    # The lightest executor here, so the nodes get the CPU (spin_once only: see
    # runner.spin).
    executor = EventsExecutor()
    executor.add_node(node)
    qos = _qos(reliability)
    latencies_ns = array.array('q')
    arrivals_ns = array.array('q')    # with --trace: when each wrench came, for a time series
    received = [0] * len(wheels)
    stamp_of = struct.Struct('<iI').unpack_from
    # Messages go out and come in as CDR bytes: the feeder does no message conversion.
    deflection_cdr = serialize_message(Float64(data=deflection_m))
    feeds = []
    for index, wheel in enumerate(wheels):
        def on_wrench(data, index=index):
            sec, nanosec = stamp_of(data, 4)
            now_ns = time.time_ns()
            latencies_ns.append(now_ns - (sec * 1_000_000_000 + nanosec))
            received[index] += 1
            if trace:
                arrivals_ns.append(now_ns)

        node.create_subscription(WrenchStamped, f'/{wheel}/tire_wrench', on_wrench, qos,
                                 raw=True)
        js = joint_state_cdr(f'{wheel}_wheel_joint', omega_rad_s)
        decoded = deserialize_message(bytes(js), JointState)
        assert list(decoded.name) == [f'{wheel}_wheel_joint'], decoded
        assert list(decoded.velocity) == [omega_rad_s], decoded
        feeds.append((node.create_publisher(Float64, f'/{wheel}/deflection', qos).publish,
                      node.create_publisher(JointState, f'/{wheel}/joint_states', qos), js))
    deadline = time.monotonic() + 90.0

    def matched():
        return all(node.count_subscribers(f'/{w}/deflection')
                   and j.get_subscription_count() and node.count_publishers(f'/{w}/tire_wrench')
                   for w, (_d, j, _m) in zip(wheels, feeds))
    while time.monotonic() < deadline and not matched():
        executor.spin_once(timeout_sec=0.05)
    pack_stamp = struct.Struct('<iI').pack_into
    # Prime: every node has matched us both ways (an answer came back) before the clock starts.
    while time.monotonic() < deadline and not all(received):
        for publish_deflection, joints, js in feeds:
            publish_deflection(deflection_cdr)
            pack_stamp(js, 4, *divmod(time.time_ns(), 1_000_000_000))
            joints.publish(bytes(js))
        end = time.monotonic() + 0.1
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.02)
    primed = all(received)
    while time.time_ns() < start_at_ns:
        executor.spin_once(timeout_sec=max(0.0, min(0.05, (start_at_ns - time.time_ns()) * 1e-9)))
    del latencies_ns[:]
    del arrivals_ns[:]
    received[:] = [0] * len(wheels)
    feeds = [(d, j.publish, js) for d, j, js in feeds]
    gc.collect()
    gc.disable()
    period_ns = int(1e9 / rate_hz)
    count = int(duration_s * rate_hz)
    next_ns = start_at_ns
    ticks = 0
    lag_max_ns = 0
    time_ns = time.time_ns
    spin_once = executor.spin_once
    while ticks < count:
        now_ns = time_ns()
        if now_ns >= next_ns:
            if now_ns - next_ns > lag_max_ns:
                lag_max_ns = now_ns - next_ns
            for publish_deflection, publish_joints, js in feeds:
                publish_deflection(deflection_cdr)
                # Stamped just before it is published: latency counts from here.
                pack_stamp(js, 4, *divmod(time_ns(), 1_000_000_000))
                publish_joints(bytes(js))
            ticks += 1
            next_ns += period_ns
        else:
            spin_once(timeout_sec=(next_ns - now_ns) * 1e-9)
    sent_done_ns = time_ns()
    end = time.monotonic() + 1.0
    while time.monotonic() < end:
        spin_once(timeout_sec=0.05)
    gc.enable()
    import numpy as np
    values = np.frombuffer(latencies_ns, dtype=np.int64) * 1e-6 if latencies_ns else None
    if trace:
        np.savez(trace, arrival_s=(np.frombuffer(arrivals_ns, dtype=np.int64) - start_at_ns)
                 * 1e-9, latency_ms=values if values is not None else np.zeros(0))
    result = {'wheels': list(wheels), 'primed': primed, 'sent_per_wheel': ticks,
              'received': dict(zip(wheels, received)),
              'send_s': (sent_done_ns - start_at_ns) * 1e-9,
              'max_send_lag_ms': lag_max_ns * 1e-6,
              'p50_ms': float(np.percentile(values, 50)) if values is not None else None,
              'p99_ms': float(np.percentile(values, 99)) if values is not None else None,
              'max_ms': float(values.max()) if values is not None else None}
    print(json.dumps(result), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()


def run_echo(wheels, executor_name, reliability='reliable'):
    """Baseline: the same I/O as the tire nodes with no work (JointState stamp -> wrench)."""
    from geometry_msgs.msg import WrenchStamped
    from rclpy.node import Node
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64

    from tire_shell_ros.node.runner import run_nodes

    class Echo(Node):
        """One do-nothing wheel: JointState in, its stamp out in a wrench."""

        def __init__(self, wheel):
            super().__init__('echo_node', namespace=f'/{wheel}')
            qos = _qos(reliability)
            self.wrench = WrenchStamped()
            self.publisher = self.create_publisher(WrenchStamped, 'tire_wrench', qos)
            self.latest = 0.0
            self.create_subscription(JointState, 'joint_states', self.on_joint_state, qos)
            self.create_subscription(Float64, 'deflection', self.on_deflection, qos)

        def on_joint_state(self, msg):
            self.wrench.header.stamp = msg.header.stamp
            self.wrench.wrench.force.z = self.latest
            self.publisher.publish(self.wrench)

        def on_deflection(self, msg):
            self.latest = msg.data

    def create(nodes):
        nodes.extend(Echo(wheel) for wheel in wheels)

    return run_nodes(create, label='bench_echo', executor=executor_name)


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


def run_row(row, params_file, duration_s, rate_hz, log_dir, wheels=WHEELS,
            reliability='reliable', trace=None):
    """Start the wheels (or echo nodes) of ``row``, feed them, return the summary dict."""
    import psutil

    from node_harness import launch_processes, ros_env

    echo, mode, executor = parse_row(row)
    wheels = tuple(wheels)
    if echo:
        groups = [wheels] if mode == 'one_process' else [(w,) for w in wheels]
        nodes = {','.join(g): _Child([sys.executable, __file__, '--echo', ','.join(g),
                                      '--echo-executor', executor, '--reliability',
                                      reliability], ros_env()) for g in groups}
    else:
        nodes = launch_processes(params_file, log_dir, mode, wheels=wheels, extra_params={
            'executor': executor, 'wheel_speed_source': 'joint_state',
            'joint_state_topic': 'joint_states', 'stale_timeout': 5.0,
            'qos_reliability': reliability})
    load_avg = os.getloadavg()[0]
    feeder = None
    try:
        start_at_ns = time.time_ns() + int(15e9)  # start-up, discovery and priming
        feeder = subprocess.Popen(
            [sys.executable, __file__, '--feeder', ','.join(wheels), '--duration',
             str(duration_s), '--rate', str(rate_hz), '--start-at', str(start_at_ns),
             '--reliability', reliability]
            + (['--trace', f'{trace}_{row.replace("/", "_")}.npz'] if trace else []),
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=ros_env(), text=True)
        processes = [psutil.Process(p.pid) for p in nodes.values()]
        feeder_ps = psutil.Process(feeder.pid)
        while time.time_ns() < start_at_ns:
            time.sleep(0.01)

        def cpu_s(process_list):
            return sum(t.user + t.system for t in (p.cpu_times() for p in process_list))
        node0, feed0, t0 = cpu_s(processes), cpu_s([feeder_ps]), time.monotonic()
        time.sleep(duration_s)
        node1, feed1 = cpu_s(processes), cpu_s([feeder_ps])
        rss_mib = sum(p.memory_info().rss for p in processes) / 2**20
        elapsed = time.monotonic() - t0
        out, err = feeder.communicate(timeout=duration_s + 150)
        lines = [line for line in out.splitlines() if line.startswith('{')]
        if not lines:
            raise RuntimeError(f'feeder failed:\n{err[-2000:]}')
        result = json.loads(lines[-1])
    finally:
        if feeder is not None and feeder.poll() is None:
            feeder.kill()
        codes = {label: p.stop() for label, p in nodes.items()}
    sent = result['sent_per_wheel'] * len(wheels)
    received = sum(result['received'].values())
    send_s = result['send_s']
    return {
        'row': row, 'wheels': len(wheels), 'processes': len(nodes), 'sent': sent,
        'received': received, 'drops': sent - received, 'primed': result['primed'],
        'drops_per_wheel': {w: result['sent_per_wheel'] - n
                            for w, n in result['received'].items()},
        # Each JointState comes with a deflection: two messages in per output.
        'node_in_per_s': 2 * sent / send_s, 'wrench_out_per_s': received / send_s,
        'node_cpu_percent': (node1 - node0) / elapsed * 100.0,
        'feeder_cpu_percent': (feed1 - feed0) / elapsed * 100.0,
        'node_cpu_us_per_output': (node1 - node0) / max(received, 1) * 1e6,
        'node_rss_mib': rss_mib,
        'p50_ms': result['p50_ms'], 'p99_ms': result['p99_ms'], 'max_ms': result['max_ms'],
        'max_send_lag_ms': result['max_send_lag_ms'], 'load_average_1min': load_avg,
        'node_exit_codes': codes,
    }


def meets_goal(summary):
    """Tell whether a tire row has 0 drops and p99 under the goal."""
    return (summary['drops'] == 0 and summary['p99_ms'] is not None
            and summary['p99_ms'] < GOAL_P99_MS)


def _ms(value):
    return f'{value:7.2f}' if value is not None else f'{"-":>7s}'


def print_report(summaries, args, params_file):
    """Print the rows side by side, the ratios and the verdict."""
    print(f'\n{summaries[0]["wheels"]} wheels x {args.rate:g} Hz wheel speed (JointState) + '
          f'deflection each, {args.duration:g} s per row, {os.cpu_count()} cores, one feeder '
          'process')
    print(f'wheels started as launch/tire_shell.launch.py starts them, from {params_file}')
    print(f'{"row":30s} {"procs":>5s} {"in/s":>6s} {"out/s":>6s} {"drops":>6s} '
          f'{"node%":>6s} {"feed%":>6s} {"us/out":>6s} {"p50 ms":>7s} '
          f'{"p99 ms":>7s} {"max ms":>7s} {"RSS MiB":>7s} {"load":>5s}')
    for s in summaries:
        print(f'{s["row"]:30s} {s["processes"]:5d} {s["node_in_per_s"]:6.0f} '
              f'{s["wrench_out_per_s"]:6.0f} {s["drops"]:6d} {s["node_cpu_percent"]:6.1f} '
              f'{s["feeder_cpu_percent"]:6.1f} '
              f'{s["node_cpu_us_per_output"]:6.0f} {_ms(s["p50_ms"])} {_ms(s["p99_ms"])} '
              f'{_ms(s["max_ms"])} {s["node_rss_mib"]:7.0f} {s["load_average_1min"]:5.1f}')
    tire = [s for s in summaries if not s['row'].startswith('echo/')]
    echoes = [s for s in summaries if s['row'].startswith('echo/')]
    if tire:
        fastest = min(tire, key=lambda s: (s['drops'], s['p99_ms'] or float('inf')))
        print(f'fastest: {fastest["row"]}')
        for other in summaries:
            if other is fastest or not other['p99_ms'] or not fastest['p99_ms']:
                continue
            print(f'ratio {fastest["row"]} / {other["row"]}: p50 '
                  f'{fastest["p50_ms"] / other["p50_ms"]:.2f}, p99 '
                  f'{fastest["p99_ms"] / other["p99_ms"]:.2f}, CPU per output '
                  f'{fastest["node_cpu_us_per_output"] / other["node_cpu_us_per_output"]:.2f}')
        if echoes:
            base = echoes[0]
            print(f'tire work per output over the {base["row"]} baseline: '
                  f'{fastest["node_cpu_us_per_output"] - base["node_cpu_us_per_output"]:.0f} '
                  f'us of {fastest["node_cpu_us_per_output"]:.0f} us')
    met = [s['row'] for s in tire if meets_goal(s)]
    print(f'goal (0 drops, p99 < {GOAL_P99_MS:g} ms) met by: {", ".join(met) or "none"}')


def main(argv=None):
    """Run the benchmark (or, with --feeder / --echo, one of its child processes)."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    parser.add_argument('--duration', type=float, default=30.0, help='seconds per row')
    parser.add_argument('--rate', type=float, default=1000.0, help='input rate per wheel [Hz]')
    parser.add_argument('--rows', default=','.join(ROWS),
                        help='comma separated [echo/]MODE/EXECUTOR (default: %(default)s)')
    parser.add_argument('--params-file', default=None,
                        help='parameters file (default: the installed config/params.yaml)')
    parser.add_argument('--wheels', default=','.join(WHEELS),
                        help='comma separated subset of the launch file wheels (default: all 4)')
    parser.add_argument('--reliability', default='reliable', choices=('reliable', 'best_effort'),
                        help='QoS of inputs and outputs (node parameter qos_reliability)')
    parser.add_argument('--json', default=None, help='also write the summaries here')
    parser.add_argument('--feeder', default=None, help=argparse.SUPPRESS)
    parser.add_argument('--echo', default=None, help=argparse.SUPPRESS)
    parser.add_argument('--echo-executor', default='events', help=argparse.SUPPRESS)
    parser.add_argument('--start-at', type=int, default=0, help=argparse.SUPPRESS)
    parser.add_argument('--trace', default=None,
                        help="write each row's arrival times and latencies to TRACE_<row>.npz")
    args = parser.parse_args(argv)
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    os.environ.setdefault('ROS_DOMAIN_ID', '43')
    if args.echo:
        return run_echo(args.echo.split(','), args.echo_executor, args.reliability)
    if args.feeder:
        run_feeder(args.feeder.split(','), args.duration, args.rate, args.start_at,
                   args.reliability, trace=args.trace)
        return 0
    rows = args.rows.split(',')
    for row in rows:
        try:
            parse_row(row)
        except argparse.ArgumentTypeError as exc:
            parser.error(str(exc))
    from tire_shell_ros import paths
    params_file = args.params_file or str(paths.config_dir() / 'params.yaml')
    log_dir = pathlib.Path(tempfile.mkdtemp(prefix='bench_node_'))
    wheels = args.wheels.split(',')
    summaries = []
    for row in rows:
        print(f'running {row}: {len(wheels)} wheels x {args.rate:g} Hz for {args.duration:g} s '
              f'(load average {os.getloadavg()[0]:.1f}) ...', flush=True)
        summaries.append(run_row(row, params_file, args.duration, args.rate, log_dir,
                                 wheels=wheels, reliability=args.reliability,
                                 trace=args.trace))
    print_report(summaries, args, params_file)
    if args.json:
        pathlib.Path(args.json).write_text(json.dumps(summaries, indent=2))
    return 0


if __name__ == '__main__':
    sys.exit(main())
