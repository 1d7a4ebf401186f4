#!/usr/bin/env python3
"""
Recorder and writer throughput, each against a baseline measured in the same run.

1. Recorder: a publisher process sends std_msgs/Float64 at rising rates into
   ``tire_shell_record``; a rate counts as kept up with when the bag holds every message
   published. The baseline is a plain rclpy subscriber (SingleThreadedExecutor, callback that
   only counts) fed the same way. Goal: 20k msg/s.
2. Writer: ``BagWriter.write`` calls per second (raw CDR in, zstd chunks out) against
   ``mcap_ros2.writer.Writer.write_message`` (which serializes from a dict) and
   ``mcap.writer.Writer.add_message`` (raw, no rosbag2 metadata), same messages.
3. Kill durability: std_msgs/Float64 at 1 kHz (log times 1 ms apart) into ``BagWriter`` and
   into ``mcap.writer.Writer`` (both with their default chunking, zstd); after every second of
   log time the file as it is on disk is copied (what a SIGKILL at that moment leaves: the
   bytes handed to the operating system) and read back with ``BagReader``, which reads
   unfinished files as far as they go. Reported: the most seconds of messages a kill lost.

    ROS_DOMAIN_ID=13 ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST python bench/bench_recorder.py
"""

import argparse
import os
import pathlib
import signal
import subprocess
import sys
import tempfile
import textwrap
import time

import numpy as np

PUBLISHER = textwrap.dedent("""
    import sys, time
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64
    topic, rate, count = sys.argv[1], float(sys.argv[2]), int(sys.argv[3])
    rclpy.init()
    node = rclpy.create_node('bench_publisher')
    pub = node.create_publisher(Float64, topic, QoSProfile(
        depth=1000, reliability=ReliabilityPolicy.RELIABLE))
    deadline = time.monotonic() + 20
    while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
        time.sleep(0.01)
    time.sleep(0.5)
    data = [bytes(b'\\x00\\x01\\x00\\x00' + (i).to_bytes(8, 'little')) for i in range(1000)]
    start = time.monotonic()
    sent = 0
    while sent < count:  # bursts every millisecond, paced to the target rate
        due = min(count, int((time.monotonic() - start) * rate) + 1)
        while sent < due:
            pub.publish(data[sent % 1000])
            sent += 1
        time.sleep(0.0005)
    elapsed = time.monotonic() - start
    print(sent, sent / elapsed, flush=True)
    time.sleep(1.0)
""")

BASELINE = textwrap.dedent("""
    import signal, sys
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64
    rclpy.init()
    node = rclpy.create_node('bench_baseline')
    count = [0]
    def on_message(_msg):
        count[0] += 1
    node.create_subscription(Float64, sys.argv[1], on_message, QoSProfile(
        depth=1000, reliability=ReliabilityPolicy.RELIABLE), raw=True)
    try:
        rclpy.spin(node)
    except BaseException:
        pass
    print(count[0], flush=True)
""")


def _env():
    env = dict(os.environ)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env.setdefault('ROS_DOMAIN_ID', '13')
    return env


def _venv_bin():
    return pathlib.Path(sys.executable).parent


def trial(kind, rate, seconds, workdir):
    """Publish ``rate * seconds`` messages; return (published, received, achieved rate)."""
    topic = f'/bench/{kind}_{int(rate)}'
    count = int(rate * seconds)
    env = _env()
    if kind == 'recorder':
        bag = pathlib.Path(workdir) / f'rec_{int(rate)}'
        sink = subprocess.Popen([str(_venv_bin() / 'tire_shell_record'), '-o', str(bag), topic],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                env=env)
    else:
        sink = subprocess.Popen([sys.executable, '-c', BASELINE, topic], stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True, env=env)
    pub = subprocess.run([sys.executable, '-c', PUBLISHER, topic, str(rate), str(count)],
                         capture_output=True, text=True, env=env, timeout=120)
    sink.send_signal(signal.SIGINT)
    out, _err = sink.communicate(timeout=60)
    sent, achieved = pub.stdout.split()
    if kind == 'recorder':
        from tire_shell_ros.bag import BagReader
        with BagReader(bag) as reader:
            received = reader.message_count
    else:
        received = int(out.strip().splitlines()[-1])
    return int(sent), received, float(achieved)


def bench_recorder(rates, seconds):
    """Highest rate each sink kept up with (no loss)."""
    best = {'recorder': 0.0, 'baseline': 0.0}
    with tempfile.TemporaryDirectory() as workdir:
        print(f'{"rate":>8} {"sink":>9} {"published":>10} {"received":>9} {"achieved/s":>11}')
        for rate in rates:
            for kind in ('baseline', 'recorder'):
                sent, received, achieved = trial(kind, rate, seconds, workdir)
                ok = received == sent
                print(f'{rate:8.0f} {kind:>9} {sent:10d} {received:9d} {achieved:11.0f}'
                      f' {"ok" if ok else "LOSS"}', flush=True)
                if ok:
                    best[kind] = max(best[kind], achieved)
    return best


def bench_writer(count):
    """Write calls per second: BagWriter vs mcap_ros2 and raw mcap writers."""
    from mcap.writer import CompressionType, Writer as McapWriter
    from mcap_ros2.writer import Writer as Ros2Writer

    from tire_shell_ros.bag import BagWriter, ros_schema_text
    from tire_shell_ros.bag.cdr import encode_float64
    datas = encode_float64(np.arange(count, dtype=float))
    times = (1_700_000_000_000_000_000 + np.arange(count) * 100_000).tolist()
    results = {}
    with tempfile.TemporaryDirectory() as workdir:
        start = time.perf_counter()
        with BagWriter(pathlib.Path(workdir) / 'ours') as writer:
            writer.add_topic('/w', 'std_msgs/msg/Float64')
            write = writer.write
            for data, t in zip(datas, times):
                write('/w', data, t)
        results['BagWriter.write'] = count / (time.perf_counter() - start)

        start = time.perf_counter()
        with BagWriter(pathlib.Path(workdir) / 'batch') as writer:
            writer.add_topic('/w', 'std_msgs/msg/Float64')
            writer.write_batch('/w', times, datas)
        results['BagWriter.write_batch'] = count / (time.perf_counter() - start)

        start = time.perf_counter()
        with open(pathlib.Path(workdir) / 'ros2.mcap', 'wb') as stream:
            writer = Ros2Writer(stream)
            schema = writer.register_msgdef('std_msgs/msg/Float64',
                                            ros_schema_text('std_msgs/msg/Float64'))
            for i, t in enumerate(times):
                writer.write_message('/w', schema, {'data': float(i)}, t, t)
            writer.finish()
        results['mcap_ros2 write_message'] = count / (time.perf_counter() - start)

        start = time.perf_counter()
        with open(pathlib.Path(workdir) / 'raw.mcap', 'wb') as stream:
            writer = McapWriter(stream, compression=CompressionType.ZSTD)
            writer.start('ros2', 'bench')
            schema_id = writer.register_schema('std_msgs/msg/Float64', 'ros2msg',
                                               ros_schema_text('std_msgs/msg/Float64').encode())
            channel = writer.register_channel('/w', 'cdr', schema_id)
            add = writer.add_message
            for data, t in zip(datas, times):
                add(channel, t, data, t)
            writer.finish()
        results['mcap add_message (raw)'] = count / (time.perf_counter() - start)
    return results


def bench_kill_loss(seconds, rate_hz=1000.0):
    """Most seconds of messages lost by a kill at a whole second: (BagWriter, mcap Writer)."""
    from mcap.writer import CompressionType, Writer as McapWriter

    from tire_shell_ros.bag import BagFormatError, BagReader, BagWriter, ros_schema_text
    from tire_shell_ros.bag.cdr import encode_float64
    count = int(seconds * rate_hz)
    per_second = int(rate_hz)
    datas = encode_float64(np.arange(count, dtype=float))
    times = (1_700_000_000_000_000_000 + np.arange(count) * int(1e9 / rate_hz)).tolist()
    with tempfile.TemporaryDirectory() as workdir:
        work = pathlib.Path(workdir)

        def lost(path, snapshots):
            worst = 0
            for i, (written, data) in enumerate(snapshots):
                copy = work / f'kill_{i}.mcap'
                copy.write_bytes(data)
                try:
                    with BagReader(copy) as reader:
                        kept = reader.message_count
                except BagFormatError:      # not even the header reached the disk
                    kept = 0
                worst = max(worst, written - kept)
                copy.unlink()
            return worst / rate_hz

        ours_file = work / 'ours' / 'ours_0.mcap'
        snapshots = []
        writer = BagWriter(work / 'ours')
        writer.add_topic('/w', 'std_msgs/msg/Float64')
        for i, (data, t) in enumerate(zip(datas, times)):
            writer.write('/w', data, t)
            if (i + 1) % per_second == 0:
                snapshots.append((i + 1, ours_file.read_bytes()))
        writer.finish()
        ours = lost(ours_file, snapshots)

        theirs_file = work / 'theirs.mcap'
        snapshots = []
        with open(theirs_file, 'wb') as stream:
            writer = McapWriter(stream, compression=CompressionType.ZSTD)
            writer.start('ros2', 'bench')
            schema_id = writer.register_schema('std_msgs/msg/Float64', 'ros2msg',
                                               ros_schema_text('std_msgs/msg/Float64').encode())
            channel = writer.register_channel('/w', 'cdr', schema_id)
            for i, (data, t) in enumerate(zip(datas, times)):
                writer.add_message(channel, t, data, t)
                if (i + 1) % per_second == 0:
                    snapshots.append((i + 1, theirs_file.read_bytes()))
            writer.finish()
        theirs = lost(theirs_file, snapshots)
    return ours, theirs


def main(argv=None):
    """Run both benchmarks and print the figures with their ratios."""
    parser = argparse.ArgumentParser(description='recorder and writer throughput')
    parser.add_argument('--rates', type=float, nargs='+',
                        default=[2000, 5000, 10000, 20000, 30000])
    parser.add_argument('--seconds', type=float, default=2.0, help='length of each trial')
    parser.add_argument('--writer-messages', type=int, default=200_000)
    parser.add_argument('--kill-seconds', type=float, default=40.0,
                        help='length of the kill-durability recording (log time) [s]')
    parser.add_argument('--skip-recorder', action='store_true')
    args = parser.parse_args(argv)

    results = bench_writer(args.writer_messages)
    print(f'Writer, {args.writer_messages} std_msgs/Float64 messages:')
    ours = results['BagWriter.write']
    for name, rate in results.items():
        print(f'  {name:<26} {rate:12.0f} msg/s   (BagWriter.write / this = {ours / rate:.2f})')
    ours_lost, theirs_lost = bench_kill_loss(args.kill_seconds)
    print(f'Killed at any whole second of a {args.kill_seconds:g} s, 1 kHz std_msgs/Float64 '
          f'recording, at most lost: BagWriter {ours_lost:.3f} s, mcap Writer '
          f'{theirs_lost:.3f} s of messages')
    if args.skip_recorder:
        return 0
    best = bench_recorder(args.rates, args.seconds)
    print(f"Recorder kept up with {best['recorder']:.0f} msg/s without loss; plain rclpy "
          f"subscriber baseline {best['baseline']:.0f} msg/s; ratio "
          f"{best['recorder'] / best['baseline'] if best['baseline'] else float('nan'):.2f}"
          f" (goal 20000 msg/s)")
    return 0


if __name__ == '__main__':
    sys.exit(main())
