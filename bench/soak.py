"""
Soak test: four recording wheels fed at 1 kHz for minutes; counts, drops and memory over time.

The four ``tire_shell_node`` wheels start the way launch/tire_shell.launch.py starts them
(``node_harness.launch_wheels``: its ``wheel_node_settings``, the installed config/params.yaml)
with ``record: true`` (default bag names, in a temporary folder). One feeder process per wheel
publishes ``/<w>/deflection`` then ``/<w>/wheel_speed`` (std_msgs/Float64) on a fixed schedule.
Loopback DDS only. At the end the feeders stop, the nodes' last /diagnostics give their
counters, the nodes get SIGINT (their bags are finished by ``destroy_node``), and the bags are
read back.

Per wheel it reports: speed messages the feeder published, received by the node
(``wheel_speed_received``), outputs published (``outputs_published``), messages recorded per
topic, drops (published − received; and, from the numbered speeds in the bag, those after
the first second, i.e. not start-up), and the node's RSS at start, middle and end with the
slope of a least-squares line through the samples after the first 10 % [MiB/min].

    .venv/bin/python bench/soak.py                       # 180 s at 1 kHz
    .venv/bin/python bench/soak.py --duration 20 --rate 250
    .venv/bin/python bench/soak.py --duration 30 --rates 1000 500 250   # one run per rate
"""

import argparse
import json
import os
import pathlib
import signal
import subprocess
import sys
import tempfile
import time

HERE = pathlib.Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / 'test'))

WHEELS = ('fl', 'fr', 'rl', 'rr')


def speed_of(count):
    """Wheel speed [rad/s] of message ``count``: 10 rad/s + 1 mrad/s per message, mod 60 rad/s."""
    return 10.0 + (count % 60_000) * 0.001


def message_numbers(speeds):
    """Invert ``speed_of`` for a recorded series (in order): the feeder's message numbers."""
    import numpy as np
    base = np.round((np.asarray(speeds) - 10.0) / 0.001).astype(np.int64)
    wraps = np.concatenate(([0], np.cumsum(np.diff(base) < 0)))
    return base + 60_000 * wraps


def run_feeder(wheel, rate_hz, duration_s, start_at_ns):
    """Publish one wheel's deflection and speed on schedule; print one JSON line of counts."""
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64

    rclpy.init()
    node = rclpy.create_node(f'soak_feeder_{wheel}')
    qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    deflection_pub = node.create_publisher(Float64, f'/{wheel}/deflection', qos)
    speed_pub = node.create_publisher(Float64, f'/{wheel}/wheel_speed', qos)
    deadline = time.monotonic() + 60.0
    while (min(deflection_pub.get_subscription_count(), speed_pub.get_subscription_count()) == 0
           and time.monotonic() < deadline):
        time.sleep(0.05)
    time.sleep(max(0.0, (start_at_ns - time.time_ns()) * 1e-9))
    deflection, speed = Float64(), Float64()
    period_s = 1.0 / rate_hz
    count = 0
    late = 0
    start = time.monotonic()
    total = int(round(duration_s * rate_hz))
    while count < total:
        # A slowly varying drive, 15..25 mm and 10..70 rad/s; the speed also numbers the
        # message (1 mrad/s per message, wrapping every 60 000), so the bag shows which were lost.
        deflection.data = 0.015 + 0.01 * ((count % 20_000) / 20_000.0)
        speed.data = speed_of(count)
        deflection_pub.publish(deflection)
        speed_pub.publish(speed)
        count += 1
        delay = start + count * period_s - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        elif delay < -0.05:
            late += 1
    elapsed = time.monotonic() - start
    print(json.dumps({'wheel': wheel, 'published': count, 'seconds': elapsed,
                      'late_by_50ms': late}), flush=True)
    time.sleep(1.0)  # reliable samples still queued reach the node before the writers vanish
    node.destroy_node()
    rclpy.try_shutdown()


def _slope_mib_per_min(samples):
    """Least-squares RSS slope [MiB/min] over (t_s, rss_bytes) samples."""
    if len(samples) < 3:
        return float('nan')
    n = len(samples)
    mean_t = sum(t for t, _ in samples) / n
    mean_r = sum(r for _, r in samples) / n
    var = sum((t - mean_t) ** 2 for t, _ in samples)
    cov = sum((t - mean_t) * (r - mean_r) for t, r in samples)
    return cov / var * 60.0 / 2**20 if var else float('nan')


def _last_counters(statuses, wheel):
    """Key values of the last /diagnostics status of ``/<wheel>/tire_shell_node``."""
    name = f'/{wheel}/tire_shell_node'
    mine = [s for s in statuses if s.name.endswith(name)]
    return {kv.key: kv.value for kv in mine[-1].values} if mine else {}


def _bag_counts(bag, wheel, rate_hz):
    """Per-topic counts, messages read back, finished?, and speeds lost after the first second."""
    from tire_shell_ros.bag import BagReader
    from tire_shell_ros.bag.cdr import decode_float64
    with BagReader(bag) as reader:
        finished = not reader.unfinished
        counts = {name: info.message_count for name, info in reader.topics.items()}
        read_back = sum(1 for _ in reader.messages())
        _times, datas = reader.read_topic(f'/{wheel}/wheel_speed')
    numbers = message_numbers(decode_float64(datas))
    first = int(rate_hz)  # messages of the first second (start-up) left out
    kept = numbers[numbers >= first]
    lost_later = int(kept.max() - first + 1 - len(kept)) if len(kept) else 0
    return counts, read_back, finished, lost_later


def soak(rate_hz, duration_s, executor, log_dir, wheels=WHEELS, sample_period_s=1.0):
    """Run one soak; return the per-wheel rows (dicts)."""
    from diagnostic_msgs.msg import DiagnosticArray
    import psutil

    from node_harness import launch_file_path, launch_wheels, Peer

    params_file = launch_file_path().parent.parent / 'config' / 'params.yaml'
    run_dir = pathlib.Path(tempfile.mkdtemp(prefix=f'soak_{rate_hz:g}hz_', dir=log_dir))
    extra = {'record': True}
    if executor:
        extra['executor'] = executor
    cwd = os.getcwd()
    os.chdir(run_dir)  # the nodes' default bag names land here
    try:
        nodes = launch_wheels(params_file, run_dir, extra_params=extra, wheels=wheels)
    finally:
        os.chdir(cwd)
    peer = Peer('soak_monitor')
    statuses = []
    peer.node.create_subscription(DiagnosticArray, '/diagnostics',
                                  lambda m: statuses.extend(m.status), 100)
    processes = {w: psutil.Process(nodes[w].pid) for w in wheels}
    rss = {w: [] for w in wheels}
    feeders = {}
    try:
        # Wait for every node to be up (its periodic status), then start the feeders together.
        ready = peer.spin_until(lambda: all(_last_counters(statuses, w) for w in wheels), 90.0)
        if not ready:
            raise RuntimeError('nodes did not come up: ' + '; '.join(
                nodes[w].output()[-300:] for w in wheels))
        start_at_ns = time.time_ns() + 4_000_000_000
        for wheel in wheels:
            feeders[wheel] = subprocess.Popen(
                [sys.executable, __file__, '--feeder', wheel, '--rate', str(rate_hz),
                 '--duration', str(duration_s), '--start-at-ns', str(start_at_ns)],
                stdout=subprocess.PIPE, text=True)
        # RSS from the moment feeding starts (the start-up step is not memory growth).
        peer.spin_for(max(0.0, (start_at_ns - time.time_ns()) * 1e-9))
        start = time.monotonic()
        next_sample = start
        while any(f.poll() is None for f in feeders.values()):
            now = time.monotonic()
            if now >= next_sample:
                for wheel in wheels:
                    rss[wheel].append((now - start, processes[wheel].memory_info().rss))
                next_sample += sample_period_s
            peer.spin_for(0.1)
            if now - start > duration_s + 120:
                raise RuntimeError('feeders did not finish')
        reports = {}
        for wheel, feeder in feeders.items():
            out, _ = feeder.communicate(timeout=30)
            reports[wheel] = json.loads(out.strip().splitlines()[-1])
        # Drain, then the nodes' periodic status (1 s) carries the final counters.
        before = len(statuses)
        peer.spin_until(lambda: len(statuses) >= before + 2 * len(wheels), 5.0)
        peer.spin_for(1.2)
        counters = {w: _last_counters(statuses, w) for w in wheels}
    finally:
        peer.close()
        for wheel, feeder in feeders.items():
            if feeder.poll() is None:
                feeder.kill()
        codes = {w: nodes[w].stop(signal.SIGINT, timeout=60.0) for w in wheels}
    rows = []
    for wheel in wheels:
        bags = sorted(run_dir.glob(f'tire_shell_{wheel}_*'))
        counts, read_back, finished, lost_later = (
            _bag_counts(bags[0], wheel, rate_hz) if bags else ({}, 0, False, -1))
        samples = rss[wheel]
        settled = [s for s in samples if s[0] >= 0.1 * duration_s] or samples
        published = reports[wheel]['published']
        received = int(counters[wheel].get('wheel_speed_received', 0))
        rows.append({
            'wheel': wheel, 'rate_hz': rate_hz, 'seconds': reports[wheel]['seconds'],
            'feeder_published': published, 'late_by_50ms': reports[wheel]['late_by_50ms'],
            'node_received': received,
            'deflection_received': int(counters[wheel].get('deflection_received', 0)),
            'outputs_published': int(counters[wheel].get('outputs_published', 0)),
            'recorded_speed': counts.get(f'/{wheel}/wheel_speed', 0),
            'recorded_deflection': counts.get(f'/{wheel}/deflection', 0),
            'recorded_wrench': counts.get(f'/{wheel}/tire_wrench', 0),
            'recorded_total': sum(counts.values()), 'read_back': read_back,
            'bag_finished': finished, 'exit_code': codes[wheel],
            'drops': published - received, 'drops_after_1s': lost_later,
            'rss_start_mib': samples[0][1] / 2**20 if samples else float('nan'),
            'rss_mid_mib': samples[len(samples) // 2][1] / 2**20 if samples else float('nan'),
            'rss_end_mib': samples[-1][1] / 2**20 if samples else float('nan'),
            'rss_slope_mib_min': _slope_mib_per_min(settled),
            'bag': str(bags[0]) if bags else '',
        })
    return rows


def print_rows(rows):
    """Print the per-wheel table, then totals and ratios."""
    head = ('wheel', 'rate', 'fed', 'received', 'drops', 'after 1 s', 'outputs', 'rec speed',
            'rec wrench', 'rec total', 'read back', 'finished', 'RSS start', 'mid', 'end',
            'MiB/min')
    print(' | '.join(head))
    for r in rows:
        print(' | '.join(str(x) for x in (
            r['wheel'], f"{r['rate_hz']:g}", r['feeder_published'], r['node_received'],
            r['drops'], r['drops_after_1s'], r['outputs_published'], r['recorded_speed'],
            r['recorded_wrench'],
            r['recorded_total'], r['read_back'], 'yes' if r['bag_finished'] else 'NO',
            f"{r['rss_start_mib']:.1f}", f"{r['rss_mid_mib']:.1f}", f"{r['rss_end_mib']:.1f}",
            f"{r['rss_slope_mib_min']:+.2f}")))
    fed = sum(r['feeder_published'] for r in rows)
    received = sum(r['node_received'] for r in rows)
    outputs = sum(r['outputs_published'] for r in rows)
    recorded = sum(r['recorded_speed'] for r in rows)
    wrenches = sum(r['recorded_wrench'] for r in rows)
    seconds = max(r['seconds'] for r in rows)
    later = sum(r['drops_after_1s'] for r in rows)
    print(f'total: fed {fed} speeds ({fed / seconds:.0f}/s), received {received}, drops '
          f'{fed - received} ({later} after the first second), outputs {outputs}')
    print(f'ratios: received/fed {received / fed:.4f}, recorded speeds/received '
          f'{recorded / max(received, 1):.4f}, recorded wrenches/outputs '
          f'{wrenches / max(outputs, 1):.4f}, outputs/received {outputs / max(received, 1):.4f}')


def main(argv=None):
    """Run the soak (or, with --feeder, one wheel's feeder)."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    parser.add_argument('--duration', type=float, default=180.0, help='seconds of feeding')
    parser.add_argument('--rate', type=float, default=1000.0, help='Hz per input per wheel')
    parser.add_argument('--rates', type=float, nargs='+',
                        help='run once per rate (e.g. 1000 500 250), --duration each')
    parser.add_argument('--wheels', nargs='+', default=list(WHEELS), choices=WHEELS)
    parser.add_argument('--executor', choices=('single_threaded', 'events'), default=None,
                        help="node executor (default: config/params.yaml's)")
    parser.add_argument('--json', metavar='FILE', help='also write the rows as JSON')
    parser.add_argument('--feeder', help=argparse.SUPPRESS)
    parser.add_argument('--start-at-ns', type=int, default=0, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.feeder:
        run_feeder(args.feeder, args.rate, args.duration, args.start_at_ns)
        return 0
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    os.environ.setdefault('ROS_DOMAIN_ID', '15')
    log_dir = pathlib.Path(tempfile.mkdtemp(prefix='tire_shell_soak_'))
    print(f'soak: {len(args.wheels)} wheel(s), record on, {args.duration:g} s per run, '
          f'ROS_DOMAIN_ID {os.environ["ROS_DOMAIN_ID"]}, logs and bags in {log_dir}',
          flush=True)
    all_rows = []
    for rate in args.rates or [args.rate]:
        load_before = os.getloadavg()[0]
        rows = soak(rate, args.duration, args.executor, log_dir, wheels=args.wheels)
        print(f'\n{rate:g} Hz, load average {load_before:.1f} -> {os.getloadavg()[0]:.1f}:')
        print_rows(rows)
        all_rows += rows
    if args.json:
        pathlib.Path(args.json).write_text(json.dumps(all_rows, indent=2))
    return 0


if __name__ == '__main__':
    sys.exit(main())
