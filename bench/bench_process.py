"""
Offline processing speed (``tire-shell process``) against a per-message baseline.

A 4-wheel drive at 1 kHz (wheel speed and deflection per wheel, 60 s by default) is processed
by ``bag.process.process_bag``: messages read + computed + written per second, and the
multiple of real time. The baseline, in the same run, is the plain loop a user would write:
read each message, deserialize it with rclpy, look the table up for one point, build and
serialize the three output messages with rclpy, write them one by one (run on the first
``--baseline-seconds`` of the same bag and scaled per message).

Reading alone is measured too: ``BagReader.read_topics`` (what ``process`` reads with) against
the ``mcap`` library's ``iter_messages`` on the same bag, every message.

Goals (issue 6): >= 1e6 messages/s read+computed+written, i.e. >= 50x real time.

    python bench/bench_process.py [--seconds 60] [--baseline-seconds 5]
"""

import argparse
import pathlib
import shutil
import tempfile
import time


def baseline(in_bag, out_bag, table, seconds):
    """Per-message deserialize -> lookup -> serialize -> write; return (messages, wall s)."""
    from geometry_msgs.msg import WrenchStamped
    from rclpy.serialization import deserialize_message, serialize_message
    from std_msgs.msg import Float64, Float64MultiArray, MultiArrayDimension

    from tire_shell_ros.bag import BagReader, BagWriter
    from tire_shell_ros.outputs import PATCH_FIELDS, STATE_FIELDS

    start = time.perf_counter()
    count = 0
    latest = {}
    with BagReader(in_bag) as reader, BagWriter(out_bag) as writer:
        first = reader.start_time_ns
        for topic, info in reader.topics.items():
            writer.add_topic(topic, info.msg_type)
        for ns in sorted({t.rpartition('/')[0] for t in reader.topics}):
            writer.add_topic(f'{ns}/tire_wrench', 'geometry_msgs/msg/WrenchStamped')
            writer.add_topic(f'{ns}/patch_edges', 'std_msgs/msg/Float64MultiArray')
            writer.add_topic(f'{ns}/tire_state', 'std_msgs/msg/Float64MultiArray')
        for message in reader.messages(end_time_ns=first + int(seconds * 1e9)):
            count += 1
            writer.write(message.topic, message.data, message.log_time_ns)
            ns, _, leaf = message.topic.rpartition('/')
            value = deserialize_message(message.data, Float64).data
            if leaf == 'deflection':
                latest[ns] = value
                continue
            if ns not in latest:
                continue
            result = table.lookup(value, latest[ns], table.tire.inflation_pressure_Pa)
            wrench = WrenchStamped()
            sec, nsec = divmod(message.log_time_ns, 1_000_000_000)
            wrench.header.stamp.sec, wrench.header.stamp.nanosec = sec, nsec
            wrench.header.frame_id = ns.strip('/') + '_wheel'
            wrench.wrench.force.z = float(result['load_N'])
            wrench.wrench.force.x = -float(result['drag_N'])
            wrench.wrench.torque.y = -float(result['moment_Nm'])
            outputs = [('tire_wrench', wrench)]
            for leaf_out, fields in (('patch_edges', PATCH_FIELDS), ('tire_state', STATE_FIELDS)):
                array = Float64MultiArray()
                array.layout.dim = [MultiArrayDimension(label=f, size=1, stride=1)
                                    for f in fields]
                array.data = [float(result[f]) for f in fields]
                outputs.append((leaf_out, array))
            for leaf_out, msg in outputs:
                writer.write(f'{ns}/{leaf_out}', serialize_message(msg), message.log_time_ns)
                count += 1
    return count, time.perf_counter() - start


def bench_readers(bag):
    """Messages/s reading ``bag``: BagReader.read_topics (best of 3), .messages, mcap's reader."""
    from mcap.reader import make_reader

    from tire_shell_ros.bag import BagReader
    from tire_shell_ros.bag.reader import mcap_files

    ours = []
    for _attempt in range(3):
        start = time.perf_counter()
        with BagReader(bag) as reader:
            count = sum(len(times) for times, _datas in reader.read_topics().values())
        ours.append(count / (time.perf_counter() - start))
    start = time.perf_counter()
    with BagReader(bag) as reader:
        one_by_one = sum(1 for _message in reader.messages())
    one_by_one /= time.perf_counter() - start
    start = time.perf_counter()
    theirs = 0
    for path in mcap_files(bag):
        with open(path, 'rb') as stream:
            for _message in make_reader(stream).iter_messages():
                theirs += 1
    if theirs != count:
        raise RuntimeError(f'the readers disagree: {count} and {theirs} messages')
    return max(ours), one_by_one, theirs / (time.perf_counter() - start)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--seconds', type=float, default=60.0, help='drive length [s]')
    parser.add_argument('--rate', type=float, default=1000.0, help='input rate per topic [Hz]')
    parser.add_argument('--baseline-seconds', type=float, default=5.0)
    args = parser.parse_args()

    from tire_shell_ros.bag.process import process_bag
    from tire_shell_ros.bag.sample_drive import write_sample_drive
    from tire_shell_ros.table import default_table

    table = default_table('bias_ply_7.50x14')
    work = pathlib.Path(tempfile.mkdtemp(prefix='bench_process_'))
    try:
        drive = work / 'drive'
        write_sample_drive(drive, duration_s=args.seconds, rate_hz=args.rate)
        runs = []
        for attempt in range(3):
            out = work / f'out_{attempt}'
            summary = process_bag(drive, out, table)
            runs.append(summary)
            shutil.rmtree(out)
        best = min(runs, key=lambda s: s['seconds'])
        total = best['messages_in'] + best['messages_out']
        fast_rate = total / best['seconds']
        count, wall = baseline(drive, work / 'baseline', table, args.baseline_seconds)
        slow_rate = count / wall
        print(f'offline processing, 4 wheels x 2 inputs at {args.rate:g} Hz for '
              f'{args.seconds:g} s ({best["messages_in"]} in, {best["messages_out"]} out)')
        print(f'{"":<34}{"messages/s":>14}{"x real time":>14}')
        print(f'{"tire-shell process (best of 3)":<34}{fast_rate:>14.3g}'
              f'{args.seconds / best["seconds"]:>14.1f}')
        scale = best['messages_in'] / args.seconds   # input messages per bag second
        print(f'{"per-message rclpy loop (baseline)":<34}{slow_rate:>14.3g}'
              f'{slow_rate / (total / args.seconds):>14.2f}')
        print(f'ratio: {fast_rate / slow_rate:.1f}x the baseline; goal >= 1e6 messages/s, '
              f'>= 50x real time ({scale:g} input msgs per bag second)')
        ours, one_by_one, theirs = bench_readers(drive)
        print(f'reading the input bag, every message ({best["messages_in"]}):')
        print(f'{"BagReader.read_topics (best of 3)":<34}{ours:>14.3g}')
        print(f'{"BagReader.messages (log order)":<34}{one_by_one:>14.3g}')
        print(f'{"mcap make_reader().iter_messages":<34}{theirs:>14.3g}')
        print(f'ratio: {ours / theirs:.1f}x the mcap reader (messages: '
              f'{one_by_one / theirs:.1f}x)')
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == '__main__':
    main()
