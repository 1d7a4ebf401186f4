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
import functools
import sys
import time

import rclpy
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock

from tire_shell_ros.bag import BagError, BagWriter, metadata as md
from tire_shell_ros.node.runner import run, split_ros_args, StartupError
from tire_shell_ros.ros.message_types import message_class, MessageTypeError

NODE_NAME = 'tire_shell_record'
PROGRAM = NODE_NAME
_HIDDEN = ('/parameter_events', '/rosout')
CLOCK_TOPIC = '/clock'


def clock_ns(data, previous_ns):
    """Return the time [ns] of a rosgraph_msgs/Clock in CDR, or ``previous_ns`` if unreadable."""
    if len(data) >= 12 and data[0] == 0 and data[1] in (0, 1):
        order = 'little' if data[1] == 1 else 'big'
        sec = int.from_bytes(data[4:8], order, signed=True)
        nanosec = int.from_bytes(data[8:12], order)
        return sec * 1_000_000_000 + nanosec
    return previous_ns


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
    parser = argparse.ArgumentParser(prog=PROGRAM, description=__doc__.split('\n')[0])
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
        self.use_sim_time = node.get_parameter('use_sim_time').value
        # With use_sim_time the log time is the latest /clock taken here: no executor runs the
        # node's time source, so its clock would stay at 0. /clock is subscribed for that even
        # when it is not recorded (a rosbag2 recorder's time source does the same, so messages
        # taken before a step's /clock get the previous step's time in both).
        self.sim_now_ns = 0
        self.clock_sub = None
        if self.use_sim_time:
            self.clock_sub = node.create_subscription(
                Clock, '/clock', _unused_callback,
                QoSProfile(depth=100, history=HistoryPolicy.KEEP_LAST,
                           reliability=ReliabilityPolicy.BEST_EFFORT), raw=True)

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
            try:
                msg_class = message_class(type_name)
            except MessageTypeError:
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

    def spin(self, stop, *, period_s, duration_s=0.0):
        """
        Wait for messages and take every ready subscription's, until ``stop`` is set.

        A plain loop over an rcl wait set instead of an rclpy executor: each wake-up takes
        every queued message of every ready subscription (``take_message`` in a loop), so the
        per-message cost is one take and one :meth:`BagWriter.write`, which is what lets one
        Python process keep up with tens of thousands of messages per second. ``stop``
        (``runner.StopRequest``) is looked at between two takes, never inside a write, and its
        guard condition in the wait set ends a wait at once; what the subscriptions hold when
        it comes is still taken (at most a queue depth each), so a stop loses no message that
        arrived before it. Every ``period_s`` [s] the graph is looked at for new topics and a
        chunk older than the bag's limit is closed; after ``duration_s`` [s] (0: never) the
        loop ends by itself.
        """
        guard = self.node.create_guard_condition(_unused_callback)
        stop.add_waker(guard.trigger)
        try:
            if self._take_until(stop, guard, period_s, duration_s) and self.node.context.ok():
                for topic, sub in list(self.subscriptions.items()):
                    with sub.handle:
                        if not self._take(topic, sub, self.depth):
                            break
        finally:
            stop.remove_waker(guard.trigger)
            self.node.destroy_guard_condition(guard)

    def _take_until(self, stop, guard, period_s, duration_s):
        """Take messages until ``stop`` or ``duration_s``; False after a write error."""
        context = self.node.context
        started = time.monotonic()
        next_house_keeping = started
        timeout_ns = int(period_s * 1e9)
        while context.ok() and not stop.is_set():
            now = time.monotonic()
            if now >= next_house_keeping:
                self.discover()
                self.writer.flush_if_due()
                next_house_keeping = now + period_s
                if duration_s and now - started >= duration_s:
                    return True
            subs = list(self.subscriptions.items())
            if self.clock_sub is not None and CLOCK_TOPIC not in self.subscriptions:
                subs.insert(0, (None, self.clock_sub))     # time only, not recorded
            with contextlib.ExitStack() as stack:
                for _topic, sub in subs:
                    stack.enter_context(sub.handle)
                stack.enter_context(guard.handle)
                stack.enter_context(context.handle)
                wait_set = _rclpy.WaitSet(len(subs), 1, 0, 0, 0, 0, context.handle)
                wait_set.clear_entities()
                for _topic, sub in subs:
                    wait_set.add_subscription(sub.handle)
                wait_set.add_guard_condition(guard.handle)
                wait_set.wait(timeout_ns)
                ready = wait_set.get_ready_entities('subscription')
                for topic, sub in subs:
                    if sub.handle.pointer in ready and not self._take(topic, sub, 100_000, stop):
                        return self.error is None
        return True

    def _take(self, topic, sub, limit, stop=None):
        """
        Take and write up to ``limit`` queued messages of ``sub`` (the caller holds its handle).

        Returns False when ``stop`` is set (looked at before each take) or after a write error
        (``self.error``), True when the queue is empty or ``limit`` is reached.
        """
        take = sub.handle.take_message
        msg_type = sub.msg_type
        write = self.writer.write
        sim_time = self.use_sim_time
        is_clock = sim_time and (topic is None or topic == CLOCK_TOPIC)
        now_ns = time.time_ns
        for _ in range(limit):
            if stop is not None and stop.is_set():
                return False
            got = take(msg_type, True)
            if got is None:
                return True
            data, info = got
            if is_clock:
                self.sim_now_ns = clock_ns(data, self.sim_now_ns)
                if topic is None:
                    continue
            log_time = self.sim_now_ns if sim_time else now_ns()
            try:
                write(topic, data, log_time, info.get('source_timestamp') or log_time)
            except BagError as exc:
                self.error = exc
                print(f'{PROGRAM}: error: {exc}', file=sys.stderr, flush=True)
                return False
        return True


def open_bag(args):
    """Create the bag ``args`` (the parsed command line) asks for; StartupError if it cannot."""
    try:
        return BagWriter(
            args.output, compression=args.compression, chunk_size=args.chunk_size,
            max_chunk_duration_ns=int(args.max_chunk_duration * 1e9),
            max_bagfile_size=args.max_bag_size,
            max_bagfile_duration_ns=int(args.max_bag_duration * 1e9),
            overwrite=args.overwrite)
    except BagError as exc:
        raise StartupError(str(exc)) from None


def finish_bag(writer):
    """Finish ``writer``'s bag; return False (after saying why) if that failed."""
    try:
        writer.finish()
    except BagError as exc:
        print(f'{PROGRAM}: error: {exc}', file=sys.stderr)
        return False
    return True


def record(args, stop):
    """
    Record what ``args`` asks for until ``stop`` (or ``--duration``), finish the bag, report.

    The body ``main`` gives ``runner.run``: rclpy is up, SIGINT and SIGTERM set ``stop``, also
    during start-up (the bag is then created and finished empty). Returns the exit code: 0, or
    1 after a write or finish error.
    """
    started = time.monotonic()
    node = rclpy.create_node(NODE_NAME)
    try:
        writer = open_bag(args)
        recorder = Recorder(node, writer, args.topics, args.all, args.qos_depth)
        try:
            recorder.discover()
            if recorder.missing() and not stop.is_set():
                print(f"Waiting for topics: {', '.join(recorder.missing())}", flush=True)
            recorder.spin(stop, period_s=args.discovery_period, duration_s=args.duration)
        finally:
            finished = finish_bag(writer)
    finally:
        node.destroy_node()
    counts = writer.counts()
    elapsed = time.monotonic() - started
    print(f'Recorded {sum(counts.values())} messages on {len(counts)} topics in {elapsed:.1f} s '
          f'to {writer.path}', flush=True)
    for topic, count in sorted(counts.items()):
        print(f'  {topic}: {count}', flush=True)
    for topic in recorder.missing():
        print(f'  {topic}: never appeared', flush=True)
    return 0 if finished and recorder.error is None else 1


def main(argv=None):
    """Entry point of ``tire_shell_record``."""
    own_args, ros_args = split_ros_args(sys.argv if argv is None else argv)
    args = build_parser().parse_args(own_args)
    if not args.topics and not args.all:
        print(f'{PROGRAM}: error: name topics to record, or --all', file=sys.stderr)
        return 2
    return run(functools.partial(record, args), ros_args, label=f'{PROGRAM}: error')


if __name__ == '__main__':
    sys.exit(main())
