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
``topics``, ``discovery_period``, ``qos_depth``; see the README (Live monitoring).
"""

import functools
import sys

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
                name=SERVER_NAME, host=self.host, port=self.port, context=self._fox_context)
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
        """Stop the WebSocket server (idempotent); clients see the connection close."""
        server, self._server = getattr(self, '_server', None), None
        if server is not None:
            server.stop()
            counts = ', '.join(f'{t}: {n}' for t, n in sorted(self._topic_counts.items()))
            self.get_logger().info(f'server stopped; messages forwarded: {{{counts}}}')

    def destroy_node(self):
        """Stop the server, then destroy the node."""
        self.close()
        return super().destroy_node()


def main(args=None):
    """Run the monitor until SIGINT or SIGTERM; return the process exit code."""
    # The node's run loop: signals stop it between callbacks, then the server is closed.
    return run_nodes(lambda nodes: nodes.append(TireMonitor()), args,
                     label=f'{NODE_NAME}: error', executor='single_threaded',
                     startup_errors=(MonitorError,))


if __name__ == '__main__':
    sys.exit(main())
