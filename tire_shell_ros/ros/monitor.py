"""
Serve the tire topics live to Foxglove over its WebSocket protocol (``foxglove.sdk.v1``).

``tire_shell_monitor`` is an rclpy node that subscribes to the tire topics in the ROS graph and
forwards every message, as the raw CDR bytes DDS delivered, to a ``foxglove-sdk`` WebSocket
server. Each Foxglove channel carries the ROS topic name, message encoding ``cdr`` and a
``ros2msg`` schema (the ``.msg`` text followed by its dependencies, as rosbag2 writes into MCAP),
so Foxglove decodes the messages itself and plots any field by name, exactly as it does for the
recorded bags: one layout works live and on a bag.

Why raw CDR rather than JSON: the monitor never deserializes (``raw=True`` subscriptions), so its
cost per message is one copy into the server's queue whatever the message type, and the bytes a
client receives are bit-identical to what the publisher sent (no float formatting, NaN survives).

Parameters (read-only, set at start-up with ``--ros-args -p name:=value``): ``port``, ``host``,
``topics``, ``discovery_period``, ``qos_depth``; see docs/monitor.md.

What a client can cost (issue 17): at most ``CLIENT_BACKLOG_MESSAGES`` queued messages (the
SDK's per-client queue), never a stop: a client that does not take the server's Close within
``STOP_GRACE_S`` has its connection reset (``drop_connections``).
"""

import functools
import os
import socket
import struct
import sys
import threading

import foxglove
from foxglove import Channel, Context, Schema
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from tire_shell_ros.bag import BagError, ros_schema_text
from tire_shell_ros.node.runner import run_nodes
from tire_shell_ros.ros.message_types import message_class, MessageTypeError

NODE_NAME = 'tire_shell_monitor'
SERVER_NAME = 'tire_shell_ros'

# Last name of every topic the tire node reads or writes (DESIGN.md, "ROS interface").
TIRE_TOPIC_BASENAMES = frozenset((
    'tire_wrench', 'patch_edges', 'tire_state', 'wheel_speed', 'deflection', 'inflation_pressure',
))
DIAGNOSTICS_TOPIC = '/diagnostics'

# Messages the SDK queues per client (its ``message_backlog_size``; 1024 is also its default,
# set here so the bound is ours). A full data queue drops that client's oldest message; a full
# control queue (advertisements, status replies) disconnects the client.
CLIENT_BACKLOG_MESSAGES = 1024
# How long the server's stop may wait for its clients to take the Close frame [s]. A healthy
# client takes it at once; one that stopped reading never does, and foxglove-sdk 0.30.3 waits
# for it without a timeout (the client task awaits the Close's send on a full socket, and
# ``WebSocketServer.stop`` awaits every client task): past this, such connections are reset.
STOP_GRACE_S = 0.25


class MonitorError(Exception):
    """A user error (bad parameter, port in use): printed as one line, no traceback."""


def is_tire_topic(topic):
    """
    Return True for the topics the monitor serves when ``topics`` is empty.

    Parameters
    ----------
    topic : str
        Fully qualified ROS topic name, e.g. ``/fl/tire_wrench``.

    """
    return topic == DIAGNOSTICS_TOPIC or topic.rsplit('/', 1)[-1] in TIRE_TOPIC_BASENAMES


class TireMonitor(Node):
    """Forward tire topics, raw CDR, to a Foxglove WebSocket server this node owns."""

    def __init__(self, **node_kwargs):
        """Declare the parameters, start the server and the topic discovery timer."""
        super().__init__(NODE_NAME, **node_kwargs)
        self.port = self.declare_parameter('port', 8765, ParameterDescriptor(
            description='TCP port of the Foxglove WebSocket server; 0 picks a free port',
            integer_range=[IntegerRange(from_value=0, to_value=65535, step=1)],
            read_only=True)).value
        self.host = self.declare_parameter('host', '127.0.0.1', ParameterDescriptor(
            description='Address to bind; 127.0.0.1 (loopback) unless you mean to share it',
            read_only=True)).value
        topics = self.declare_parameter('topics', Parameter.Type.STRING_ARRAY, ParameterDescriptor(
            description='Topics to serve; empty: every tire topic (tire_wrench, patch_edges, '
                        'tire_state, wheel_speed, deflection, inflation_pressure, /diagnostics)',
            read_only=True)).value
        discovery_period_s = self.declare_parameter('discovery_period', 1.0, ParameterDescriptor(
            description='Seconds between looks at the graph for new topics',
            floating_point_range=[FloatingPointRange(from_value=0.05, to_value=60.0)],
            read_only=True)).value
        qos_depth = self.declare_parameter('qos_depth', 10, ParameterDescriptor(
            description='Queue depth of each (best effort) subscription',
            integer_range=[IntegerRange(from_value=1, to_value=10000, step=1)],
            read_only=True)).value

        self._wanted = None
        if topics:
            try:
                self._wanted = {self.resolve_topic_name(t) for t in topics if t}
            except Exception as err:  # noqa: BLE001 - rclpy raises several name errors
                raise MonitorError(f'parameter topics: {err}') from err
        # Best effort matches both reliable and best-effort publishers, and a slow viewer then
        # costs dropped samples instead of back pressure on the tire node.
        self._qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=qos_depth,
                               reliability=ReliabilityPolicy.BEST_EFFORT,
                               durability=DurabilityPolicy.VOLATILE)
        self._fox_context = Context()  # not _context: rclpy's Node owns that name
        self._topic_channels = {}      # topic -> foxglove Channel
        self._topic_subscriptions = {}  # topic -> rclpy Subscription
        self._topic_counts = {}        # topic -> messages forwarded
        self._skipped = set()    # topics reported once as unusable
        try:
            self._server = foxglove.start_server(
                name=SERVER_NAME, host=self.host, port=self.port, context=self._fox_context,
                message_backlog_size=CLIENT_BACKLOG_MESSAGES)
        except RuntimeError as err:
            raise MonitorError(
                f'cannot serve on host {self.host!r} port {self.port} (parameters host, port): '
                f'{err}') from err
        try:
            self.port = self._server.port
            self.get_logger().info(f'serving Foxglove WebSocket on ws://{self.host}:{self.port}')
            self.discover()
            self._timer = self.create_timer(discovery_period_s, self.discover)
        except BaseException:
            self.close()  # the caller never gets the node, so it cannot stop the server
            raise

    @property
    def served_topics(self):
        """Topics with a Foxglove channel, sorted."""
        return sorted(self._topic_channels)

    def message_counts(self):
        """Return a copy of the number of messages forwarded per topic."""
        return dict(self._topic_counts)

    def discover(self):
        """Subscribe to every wanted topic the graph shows and the monitor does not serve yet."""
        for topic, types in self.get_topic_names_and_types():
            if topic in self._topic_channels or topic in self._skipped:
                continue
            if not (topic in self._wanted if self._wanted is not None else is_tire_topic(topic)):
                continue
            if len(types) != 1:
                self._skip(topic, f'it has {len(types)} types {types}; one is needed')
                continue
            self._serve(topic, types[0])

    def _skip(self, topic, reason):
        self._skipped.add(topic)
        self.get_logger().warning(f'not serving {topic}: {reason}')

    def _serve(self, topic, type_name):
        try:
            msg_type = message_class(type_name)
            # The bag layer's text, so a live channel and a recorded one carry the same schema.
            schema = Schema(name=type_name, encoding='ros2msg',
                            data=ros_schema_text(type_name).encode('utf-8'))
        except (MessageTypeError, BagError) as err:
            self._skip(topic, f'type {type_name} is not installed here ({err})')
            return
        channel = Channel(topic, schema=schema, message_encoding='cdr', context=self._fox_context,
                          metadata={'ros_type': type_name})
        self._topic_channels[topic] = channel
        self._topic_counts[topic] = 0
        self._topic_subscriptions[topic] = self.create_subscription(
            msg_type, topic, functools.partial(self.on_message, topic, channel), self._qos,
            raw=True)
        self.get_logger().info(f'serving {topic} [{type_name}]')

    def on_message(self, topic, channel, data):
        """Forward one serialized message, stamped with its receive time [ns]."""
        channel.log(data, log_time=self.get_clock().now().nanoseconds)
        self._topic_counts[topic] += 1

    def close(self):
        """
        Stop the WebSocket server (idempotent), within about twice ``STOP_GRACE_S``.

        Clients see the connection close; one that does not take the Close in time (it stopped
        reading its socket, or never finished its handshake) sees it reset instead.
        """
        server, self._server = getattr(self, '_server', None), None
        if server is None:
            return
        stopped, dropped = stop_server(server, self.port, STOP_GRACE_S)
        if dropped:
            self.get_logger().warning(
                f'{dropped} client connection(s) did not take the close within {STOP_GRACE_S} s '
                '(not reading their socket, or no handshake): reset')
        if not stopped:
            self.get_logger().error(
                f'the server still waits for its clients {2 * STOP_GRACE_S} s after the stop; '
                'exiting without it')
        counts = ', '.join(f'{t}: {n}' for t, n in sorted(self._topic_counts.items()))
        self.get_logger().info(f'server stopped; messages forwarded: {{{counts}}}')

    def destroy_node(self):
        """Stop the server, then destroy the node."""
        self.close()
        return super().destroy_node()


def stop_server(server, port, grace_s):
    """
    Stop a foxglove-sdk WebSocket server without waiting on a client that does not drain.

    ``server.stop()`` runs in a thread of its own; if it has not returned after ``grace_s``,
    the connections still open on ``port`` are reset (``drop_connections``), which ends the
    SDK's client tasks, and it gets ``grace_s`` more.

    Parameters
    ----------
    server : foxglove.WebSocketServer
        A running server; nothing else may use it from here on.
    port : int
        Its TCP port.
    grace_s : float
        Each of the two waits [s].

    Returns
    -------
    stopped : bool
        Whether ``stop()`` returned (False: its thread, a daemon, is left behind).
    dropped : int
        Connections reset.

    """
    stopper = threading.Thread(target=server.stop, name='foxglove-stop', daemon=True)
    stopper.start()
    stopper.join(grace_s)
    if not stopper.is_alive():
        return True, 0
    dropped = drop_connections(port)
    stopper.join(grace_s)
    return not stopper.is_alive(), dropped


def drop_connections(port):
    """
    Reset every TCP connection of this process whose local port is ``port``; return how many.

    foxglove-sdk has no call that drops a client, so the sockets are found among the process's
    file descriptors (Linux ``/proc/self/fd``): a connected stream socket with local port
    ``port`` is one the server accepted (the listener has no peer and is left alone). Each is
    shut down, which fails the SDK's pending send at once, with ``SO_LINGER`` 0 so that its
    close sends a reset and discards what the client never read. Elsewhere than Linux
    nothing is found (0).
    """
    try:
        names = os.listdir('/proc/self/fd')
    except OSError:
        return 0
    dropped = 0
    for name in names:
        try:
            if not os.readlink(f'/proc/self/fd/{name}').startswith('socket:'):
                continue
            sock = socket.socket(fileno=os.dup(int(name)))
        except (OSError, ValueError):
            continue  # closed meanwhile, or not a descriptor
        with sock:  # closes the duplicate only; the SDK's descriptor stays its own
            try:
                if (sock.family not in (socket.AF_INET, socket.AF_INET6)
                        or sock.type != socket.SOCK_STREAM
                        or sock.getsockname()[1] != port):
                    continue
                sock.getpeername()  # the listener has none: OSError
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack('ii', 1, 0))
                sock.shutdown(socket.SHUT_RDWR)
            except OSError:
                continue
            dropped += 1
    return dropped


def main(args=None):
    """Run the monitor until SIGINT or SIGTERM; return the process exit code."""
    # The node's run loop: signals stop it between callbacks, then the server is closed.
    return run_nodes(lambda nodes: nodes.append(TireMonitor()), args,
                     label=f'{NODE_NAME}: error', executor='single_threaded',
                     startup_errors=(MonitorError,))


if __name__ == '__main__':
    sys.exit(main())
