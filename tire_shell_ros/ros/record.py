"""
``tire_shell_record``: record topics into a rosbag2-layout MCAP bag, like ``ros2 bag record``.

Types are discovered from the graph (the recorder waits for each named topic to appear), the
offered QoS of every publisher is stored, and messages arrive as the serialized CDR bytes DDS
delivered (``raw=True``): no deserialize/serialize round trip. Log time is the receive time
(system clock, or ROS time with ``use_sim_time``), publish time the sender's source timestamp.
SIGINT/SIGTERM close the bag cleanly; a SIGKILL loses at most the open chunk (1 s by default),
and ``tire-shell bag repair`` finishes the file.

    tire_shell_record -o BAG_DIR TOPIC [TOPIC ...]
    tire_shell_record -o BAG_DIR --all
"""

import argparse
import contextlib
import importlib
import signal
import sys
import threading
import time

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from tire_shell_ros.bag import BagError, BagWriter, metadata as md

NODE_NAME = 'tire_shell_record'
_HIDDEN = ('/parameter_events', '/rosout')


def import_message_type(type_name):
    """Return the Python class of ``pkg/msg/Type``, or None if it cannot be imported."""
    parts = type_name.split('/')
    if len(parts) == 2:
        parts = [parts[0], 'msg', parts[1]]
    if len(parts) != 3:
        return None
    try:
        module = importlib.import_module(f'{parts[0]}.{parts[1]}')
        return getattr(module, parts[2])
    except (ImportError, AttributeError):
        return None


def strip_ros_args(argv):
    """
    Drop ``--ros-args ... [--]`` blocks from ``argv[1:]``, keeping ``OLD:=NEW`` tokens.

    rclpy's ``remove_ros_args`` also drops bare ``a:=b`` tokens (the deprecated remap syntax),
    which would swallow the value of ``tire_shell_play --remap OLD:=NEW``.
    """
    kept = []
    inside = False
    for token in list(argv)[1:]:
        if token == '--ros-args':
            inside = True
        elif inside and token == '--':
            inside = False
        elif not inside:
            kept.append(token)
    return kept


def only_ros_args(argv):
    """``argv[0]`` plus the ``--ros-args ... [--]`` blocks: what rclpy.init should see."""
    kept = list(argv)[:1]
    inside = False
    for token in list(argv)[1:]:
        if token == '--ros-args':
            inside = True
            kept.append(token)
        elif inside and token == '--':
            inside = False
            kept.append(token)
        elif inside:
            kept.append(token)
    return kept


def _duration_dict(duration):
    ns = int(duration.nanoseconds)
    if ns <= 0:
        return {'sec': 0, 'nsec': 0}
    return {'sec': ns // 1_000_000_000, 'nsec': ns % 1_000_000_000}


def offered_qos(endpoint_infos):
    """Offered QoS profiles of publishers, as rosbag2 version 9 dicts."""
    profiles = []
    for info in endpoint_infos:
        q = info.qos_profile
        profiles.append(md.qos_profile(
            history=q.history.name.lower(), depth=q.depth,
            reliability=q.reliability.name.lower(), durability=q.durability.name.lower(),
            deadline=_duration_dict(q.deadline), lifespan=_duration_dict(q.lifespan),
            liveliness=q.liveliness.name.lower(),
            liveliness_lease_duration=_duration_dict(q.liveliness_lease_duration),
            avoid_ros_namespace_conventions=q.avoid_ros_namespace_conventions))
    return profiles


def request_qos(endpoint_infos, depth):
    """Subscription QoS compatible with every publisher (rosbag2's adaptation rule)."""
    infos = list(endpoint_infos)
    reliable = bool(infos) and all(
        i.qos_profile.reliability == ReliabilityPolicy.RELIABLE for i in infos)
    latched = bool(infos) and all(
        i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for i in infos)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


def build_parser():
    """Command-line interface."""
    parser = argparse.ArgumentParser(prog='tire_shell_record', description=__doc__.split('\n')[0])
    parser.add_argument('topics', nargs='*', metavar='TOPIC', help='topics to record')
    parser.add_argument('-o', '--output', required=True, metavar='BAG_DIR',
                        help='bag folder to create')
    parser.add_argument('-a', '--all', action='store_true',
                        help='record every topic in the graph (also ones that appear later)')
    parser.add_argument('--overwrite', action='store_true', help='replace an existing bag')
    parser.add_argument('--compression', choices=('zstd', 'lz4', 'none'), default='zstd')
    parser.add_argument('--max-chunk-duration', type=float, default=1.0, metavar='S',
                        help='close a chunk after this many seconds: the most a kill loses')
    parser.add_argument('--chunk-size', type=int, default=1024 * 1024, metavar='BYTES')
    parser.add_argument('--max-bag-size', type=int, default=0, metavar='BYTES',
                        help='split into a new file at this size (0: never)')
    parser.add_argument('--max-bag-duration', type=float, default=0.0, metavar='S',
                        help='split into a new file after this long (0: never)')
    parser.add_argument('--qos-depth', type=int, default=1000,
                        help='subscription queue depth (large: no loss in bursts)')
    parser.add_argument('--discovery-period', type=float, default=0.1, metavar='S')
    parser.add_argument('--duration', type=float, default=0.0, metavar='S',
                        help='stop after this long (0: until SIGINT/SIGTERM)')
    return parser


def _unused_callback(_msg):
    pass


class Recorder:
    """Subscriptions that write raw messages into a :class:`BagWriter`."""

    def __init__(self, node, writer, topics, record_all, depth):
        self.node = node
        self.writer = writer
        self.wanted = list(dict.fromkeys(topics))
        self.record_all = record_all
        self.depth = depth
        self.subscriptions = {}
        self.skipped = set()
        self.error = None
        self.clock = node.get_clock()
        self.use_sim_time = node.get_parameter('use_sim_time').value

    def discover(self):
        """Subscribe to wanted topics that have appeared in the graph."""
        graph = dict(self.node.get_topic_names_and_types())
        names = graph if self.record_all else self.wanted
        for topic in names:
            if topic in self.subscriptions or topic in self.skipped or topic not in graph:
                continue
            if self.record_all and topic in _HIDDEN:
                continue
            type_name = graph[topic][0]
            msg_class = import_message_type(type_name)
            if msg_class is None:
                self.skipped.add(topic)
                self.node.get_logger().warning(
                    f'skipping {topic}: type {type_name} is not installed')
                continue
            publishers = self.node.get_publishers_info_by_topic(topic)
            try:
                self.writer.add_topic(topic, type_name, qos=offered_qos(publishers) or None)
            except BagError as exc:
                self.skipped.add(topic)
                self.node.get_logger().warning(f'skipping {topic}: {exc}')
                continue
            # No executor runs the callback: spin() takes the messages itself.
            self.subscriptions[topic] = self.node.create_subscription(
                msg_class, topic, _unused_callback, request_qos(publishers, self.depth),
                raw=True)
            print(f'Subscribed to {topic} ({type_name})', flush=True)

    def missing(self):
        """Named topics not (yet) subscribed."""
        return [t for t in self.wanted if t not in self.subscriptions and t not in self.skipped]

    def spin(self, context, *, period_s, duration_s=0.0):
        """
        Wait for messages and drain every ready subscription, until interrupted.

        A plain loop over an rcl wait set instead of an rclpy executor: each wake-up takes
        every queued message of every ready subscription (``take_message`` in a loop), so the
        per-message cost is one take and one :meth:`BagWriter.write`, which is what lets one
        Python process keep up with tens of thousands of messages per second.
        """
        from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
        started = time.monotonic()
        next_house_keeping = started
        timeout_ns = int(min(period_s, STOP_CHECK_S) * 1e9)
        write = self.writer.write
        now_ns = time.time_ns
        use_sim_time = self.use_sim_time
        clock = self.clock
        while context.ok() and not STOP.is_set():
            now = time.monotonic()
            if now >= next_house_keeping:
                self.discover()
                self.writer.flush_if_due()
                next_house_keeping = now + period_s
                if duration_s and now - started >= duration_s:
                    return
            subs = list(self.subscriptions.items())
            if not subs:
                time.sleep(period_s)
                continue
            with contextlib.ExitStack() as stack:
                for _topic, sub in subs:
                    stack.enter_context(sub.handle)
                stack.enter_context(context.handle)
                wait_set = _rclpy.WaitSet(len(subs), 0, 0, 0, 0, 0, context.handle)
                wait_set.clear_entities()
                for _topic, sub in subs:
                    wait_set.add_subscription(sub.handle)
                wait_set.wait(timeout_ns)
                ready = wait_set.get_ready_entities('subscription')
                for topic, sub in subs:
                    if sub.handle.pointer not in ready:
                        continue
                    take = sub.handle.take_message
                    msg_type = sub.msg_type
                    for _ in range(100_000):
                        if STOP.is_set():
                            return
                        got = take(msg_type, True)
                        if got is None:
                            break
                        data, info = got
                        log_time = clock.now().nanoseconds if use_sim_time else now_ns()
                        try:
                            write(topic, data, log_time,
                                  info.get('source_timestamp') or log_time)
                        except BagError as exc:
                            self.error = exc
                            print(f'tire_shell_record: error: {exc}', file=sys.stderr, flush=True)
                            return


# Set by SIGINT/SIGTERM; the take loop stops at its next check. The handler never raises:
# an exception landing inside BagWriter.write would leave a half-updated writer to finish.
STOP = threading.Event()
# The longest the take loop waits before it looks at STOP again [s].
STOP_CHECK_S = 0.1


def _interrupt(_signum, _frame):
    """Ask the recorder to stop and finish its bag (SIGINT, SIGTERM)."""
    STOP.set()


def main(argv=None):
    """Entry point of ``tire_shell_record``."""
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    if argv is None:
        argv = sys.argv
    args = build_parser().parse_args(strip_ros_args(argv))
    if not args.topics and not args.all:
        print('tire_shell_record: error: name topics to record, or --all', file=sys.stderr)
        return 2
    # Python's own signal handling (not rclpy's): SIGINT and SIGTERM set STOP, the take loop
    # returns, and the finally below finishes the bag; also when they come during start-up.
    STOP.clear()
    rclpy.init(args=only_ros_args(argv), signal_handler_options=SignalHandlerOptions.NO)
    signal.signal(signal.SIGINT, _interrupt)
    signal.signal(signal.SIGTERM, _interrupt)
    code = 0
    writer = node = recorder = None
    started = time.monotonic()
    try:
        node = rclpy.create_node(NODE_NAME)
        try:
            writer = BagWriter(
                args.output, compression=args.compression, chunk_size=args.chunk_size,
                max_chunk_duration_ns=int(args.max_chunk_duration * 1e9),
                max_bagfile_size=args.max_bag_size,
                max_bagfile_duration_ns=int(args.max_bag_duration * 1e9),
                overwrite=args.overwrite)
        except BagError as exc:
            print(f'tire_shell_record: error: {exc}', file=sys.stderr)
            return 2
        recorder = Recorder(node, writer, args.topics, args.all, args.qos_depth)
        recorder.discover()
        if recorder.missing() and not STOP.is_set():
            print(f"Waiting for topics: {', '.join(recorder.missing())}", flush=True)
        recorder.spin(node.context, period_s=args.discovery_period, duration_s=args.duration)
    finally:
        if writer is not None:
            try:
                writer.finish()
            except BagError as exc:
                print(f'tire_shell_record: error: {exc}', file=sys.stderr)
                code = 1
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    if recorder.error is not None:
        code = 1
    counts = writer.counts()
    elapsed = time.monotonic() - started
    print(f'Recorded {sum(counts.values())} messages on {len(counts)} topics in {elapsed:.1f} s '
          f'to {writer.path}', flush=True)
    for topic, count in sorted(counts.items()):
        print(f'  {topic}: {count}', flush=True)
    for topic in recorder.missing():
        print(f'  {topic}: never appeared', flush=True)
    return code


if __name__ == '__main__':
    sys.exit(main())
