"""
``tire_shell_play``: publish a bag's messages with their original timing, like ``ros2 bag play``.

Messages are published as the stored CDR bytes (no deserialization). The time between two
messages is their log-time difference divided by ``--rate``; the publish order is log-time
order. Topics whose type is not installed are skipped, with a message saying so. Opens
rosbag2-written bags (folders with metadata.yaml, split files, single .mcap files) and bags
written by rosbags or by this package.

    tire_shell_play BAG [--rate R] [--clock [HZ]] [--loop] [--topics T ...]
                        [--start-offset S] [--remap OLD:=NEW ...]
"""

import argparse
import functools
import sys
import time

import rclpy
from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from tire_shell_ros.bag import BagError, BagReader
from tire_shell_ros.chunk_limit_option import add_max_chunk_argument
from tire_shell_ros.node.runner import run, split_ros_args, StartupError
from tire_shell_ros.ros.message_types import message_class, MessageTypeError

NODE_NAME = 'tire_shell_play'
PROGRAM = NODE_NAME
# How long, at the end, reliable subscribers may take to acknowledge the last samples before
# the publishers (and their history) go away [s].
ACK_TIMEOUT_S = 1.0
# How often the graph is looked at while waiting for subscribers [s].
SUBSCRIBER_CHECK_S = 0.02


def build_parser():
    """Command-line interface."""
    parser = argparse.ArgumentParser(prog=PROGRAM, description=__doc__.split('\n')[0])
    parser.add_argument('bag', help='bag folder or .mcap file')
    parser.add_argument('-r', '--rate', type=float, default=1.0,
                        help='playback speed factor (2: twice as fast)')
    parser.add_argument('--clock', nargs='?', type=float, const=40.0, default=0.0, metavar='HZ',
                        help='publish /clock (rosgraph_msgs/Clock) at HZ (default 40) in bag time')
    parser.add_argument('-l', '--loop', action='store_true', help='play again and again')
    parser.add_argument('--topics', nargs='+', metavar='TOPIC', help='only these topics')
    parser.add_argument('--start-offset', type=float, default=0.0, metavar='S',
                        help='skip the first S seconds of the bag')
    parser.add_argument('--remap', action='append', default=[], metavar='OLD:=NEW',
                        help='publish topic OLD as NEW (repeatable)')
    parser.add_argument('--delay', type=float, default=0.0, metavar='S',
                        help='wait S seconds after creating the publishers')
    parser.add_argument('--wait-for-subscribers', type=float, default=0.0, metavar='S',
                        help='wait up to S seconds until every topic has a subscriber')
    parser.add_argument('--min-subscribers', type=int, default=1, metavar='N',
                        help='with --wait-for-subscribers: wait for N matched subscribers on '
                             'every topic (e.g. a node and a recorder: 2; default 1)')
    parser.add_argument('--qos-depth', type=int, default=1000, help='publisher queue depth')
    add_max_chunk_argument(parser)
    return parser


def parse_remaps(items):
    """``['a:=b']`` -> ``{'a': 'b'}``; raises ValueError on a malformed item."""
    remaps = {}
    for item in items:
        old, sep, new = item.partition(':=')
        if not sep or not old or not new:
            raise ValueError(f'--remap {item!r}: expected OLD:=NEW')
        remaps[old] = new
    return remaps


def publisher_qos(offered, depth):
    """QoS for replaying a topic: the recorded offer if all publishers agreed, else defaults."""
    reliability = ReliabilityPolicy.RELIABLE
    durability = DurabilityPolicy.VOLATILE
    if offered:
        rel = {p.get('reliability') for p in offered}
        dur = {p.get('durability') for p in offered}
        if rel == {'best_effort'}:
            reliability = ReliabilityPolicy.BEST_EFFORT
        if dur == {'transient_local'}:
            durability = DurabilityPolicy.TRANSIENT_LOCAL
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=reliability,
                      durability=durability)


class Player:
    """
    Publishers for a bag's topics and the timed publish loop.

    ``stop`` (``runner.StopRequest``) ends every wait and the publish loop between two
    messages.
    """

    def __init__(self, node, reader, stop, *, topics=None, remaps=None, depth=1000,
                 clock_hz=0.0):
        self.node = node
        self.reader = reader
        self.stop = stop
        self.publishers = {}
        self.skipped = {}
        self.counts = {}
        remaps = remaps or {}
        wanted = reader.topics if topics is None else {
            t: reader.topics[t] for t in topics if t in reader.topics}
        for topic in (topics or []):
            if topic not in reader.topics:
                self.skipped[topic] = 'not in the bag'
        for topic, info in wanted.items():
            try:
                msg_class = message_class(info.msg_type)
            except MessageTypeError:
                self.skipped[topic] = f'type {info.msg_type or "?"} is not installed'
                continue
            if info.serialization_format not in ('cdr', ''):
                self.skipped[topic] = f'serialization {info.serialization_format} is not cdr'
                continue
            self.publishers[topic] = node.create_publisher(
                msg_class, remaps.get(topic, topic),
                publisher_qos(info.offered_qos_profiles, depth))
            self.counts[topic] = 0
        self.clock_publisher = None
        self.clock_period_s = 1.0 / clock_hz if clock_hz > 0 else 0.0
        if clock_hz > 0:
            from rosgraph_msgs.msg import Clock
            self.clock_publisher = node.create_publisher(Clock, '/clock', 10)
            self._clock_msg = Clock()

    def wait_for_subscribers(self, timeout_s, count=1):
        """Wait until every publisher has ``count`` matched subscribers (or the timeout)."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if all(p.get_subscription_count() >= count for p in self.publishers.values()):
                return True
            if self.stop.wait(SUBSCRIBER_CHECK_S):
                return False
        return False

    def wait_for_acknowledgements(self, timeout_s=ACK_TIMEOUT_S):
        """Wait until reliable subscribers have every sample published (or the timeout)."""
        deadline = time.monotonic() + timeout_s
        for publisher in self.publishers.values():
            left_s = max(deadline - time.monotonic(), 0.0)
            publisher.wait_for_all_acked(Duration(nanoseconds=int(left_s * 1e9)))

    def _publish_clock(self, bag_time_ns):
        msg = self._clock_msg
        msg.clock.sec = bag_time_ns // 1_000_000_000
        msg.clock.nanosec = bag_time_ns % 1_000_000_000
        self.clock_publisher.publish(msg)

    def play_once(self, *, rate=1.0, start_offset_s=0.0):
        """Publish the bag once with its timing scaled by ``1 / rate``; returns messages sent."""
        if not self.publishers:
            return 0
        start_ns = self.reader.start_time_ns + int(start_offset_s * 1e9)
        sent = 0
        wall_start = None
        bag_start = None
        next_clock = 0.0
        publishers = self.publishers
        stop = self.stop
        for msg in self.reader.messages(topics=list(publishers), start_time_ns=start_ns):
            if wall_start is None:
                wall_start = time.monotonic()
                bag_start = msg.log_time_ns
            target = wall_start + (msg.log_time_ns - bag_start) / 1e9 / rate
            while True:
                now = time.monotonic()
                if self.clock_publisher is not None and now >= next_clock:
                    self._publish_clock(bag_start + int((now - wall_start) * rate * 1e9))
                    next_clock = now + self.clock_period_s
                delay = target - now
                if delay <= 0:
                    break
                if self.clock_publisher is not None:
                    delay = min(delay, max(next_clock - now, 0.0))
                if stop.wait(delay):
                    return sent
            if stop.is_set():
                return sent
            publishers[msg.topic].publish(msg.data)
            self.counts[msg.topic] += 1
            sent += 1
        return sent

    def report(self):
        """Print how many messages were published, in all and per topic."""
        print(f'Published {sum(self.counts.values())} messages', flush=True)
        for topic, count in sorted(self.counts.items()):
            print(f'  {topic}: {count}', flush=True)


def play(args, reader, remaps, stop):
    """
    Play ``reader``'s bag as ``args`` asks until it ends (or ``stop``); return the exit code.

    The body ``main`` gives ``runner.run``: rclpy is up, SIGINT and SIGTERM set ``stop``.
    Nothing to play is a start-up error (exit code 2), a bag that fails while playing exit
    code 1.
    """
    node = rclpy.create_node(NODE_NAME)
    player = None
    try:
        player = Player(node, reader, stop, topics=args.topics, remaps=remaps,
                        depth=args.qos_depth, clock_hz=args.clock)
        for topic, reason in sorted(player.skipped.items()):
            print(f'Skipping {topic}: {reason}', file=sys.stderr, flush=True)
        if not player.publishers:
            raise StartupError(f'nothing to play in {args.bag}')
        if args.wait_for_subscribers > 0 and not player.wait_for_subscribers(
                args.wait_for_subscribers, max(args.min_subscribers, 1)) and not stop.is_set():
            print(f'{PROGRAM}: note: not every topic has a subscriber; playing anyway',
                  file=sys.stderr)
        if args.delay > 0:
            stop.wait(args.delay)
        print(f'Playing {reader.path} ({len(player.publishers)} topics, rate {args.rate})',
              flush=True)
        while not stop.is_set():
            player.play_once(rate=args.rate, start_offset_s=args.start_offset)
            if not args.loop:
                break
    except BagError as exc:
        print(f'{PROGRAM}: error: {exc}', file=sys.stderr)
        return 1
    finally:
        if player is not None:
            player.report()
            player.wait_for_acknowledgements()
        node.destroy_node()
    return 0


def main(argv=None):
    """Entry point of ``tire_shell_play``."""
    own_args, ros_args = split_ros_args(sys.argv if argv is None else argv)
    args = build_parser().parse_args(own_args)
    if args.rate <= 0:
        print(f'{PROGRAM}: error: --rate must be > 0', file=sys.stderr)
        return 2
    try:
        remaps = parse_remaps(args.remap)
        reader = BagReader(args.bag, max_chunk_bytes=args.max_chunk_bytes)
    except (ValueError, BagError) as exc:
        print(f'{PROGRAM}: error: {exc}', file=sys.stderr)
        return 2
    try:
        for path, problem in reader.problems().items():
            print(f'{PROGRAM}: note: {path} is unfinished ({problem}); playing what it holds',
                  file=sys.stderr)
        return run(functools.partial(play, args, reader, remaps), ros_args,
                   label=f'{PROGRAM}: error')
    finally:
        reader.close()


if __name__ == '__main__':
    sys.exit(main())
