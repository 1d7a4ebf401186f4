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
SDK's per-client queue); never a stop: a client that does not take the server's Close within
``STOP_GRACE_S`` has its connection reset (``drop_connections``); at most ``LOG_BURST`` log
lines of a kind from a client host per ``LOG_WINDOW_S``, then one line with the count
(``LogRateLimit``).
"""

import functools
import logging
import os
import re
import socket
import struct
import sys
import threading
import time

import foxglove
from foxglove import Channel, Context, Schema
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from tire_shell_ros.bag import BagError, ros_schema_text
from tire_shell_ros.node.runner import run_nodes
from tire_shell_ros.quoting import quote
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

# The SDK logs one line per event a client causes (an unknown channel id, an invalid message, a
# failed handshake), so a client can write the log as fast as it sends. Of each kind of line
# (the text with its numbers and addresses blanked) from each client host, LOG_BURST are
# logged per LOG_WINDOW_S; the rest are counted, and one line per window says how many.
LOG_BURST = 5
LOG_WINDOW_S = 10.0
# Kinds x hosts tracked at once; past that, new ones share one budget, LOG_OVERFLOW_KEY's
# (memory stays bounded).
LOG_KEYS_MAX = 256
# The SDK's logger, whose records (Python logging, from its Rust threads) the monitor takes.
SDK_LOGGER = 'foxglove'
# An SDK line longer than this [characters], or not printable, is quoted (quoting.quote).
SDK_LINE_LIMIT = 300
# A client's address in the SDK's lines: 127.0.0.1:5555 or [::1]:5555 (host, port).
_CLIENT_ADDRESS = re.compile(r'\b(\d{1,3}(?:\.\d{1,3}){3}):\d+\b|\[([0-9A-Fa-f:.%\w]*)\]:\d+')
_NUMBER = re.compile(r'\d+')
LOG_OVERFLOW_KEY = (None, '(other kinds)')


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


class LogRateLimit:
    """
    Which log lines to keep: ``burst`` per key per ``window_s``, the rest counted.

    A key's window opens with its first line and lasts ``window_s``; the lines past the first
    ``burst`` in it are suppressed and counted, and ``summaries`` hands out each count once its
    window has closed. Thread-safe: the SDK logs from its own threads.
    """

    def __init__(self, burst=LOG_BURST, window_s=LOG_WINDOW_S, max_keys=LOG_KEYS_MAX):
        self.burst = burst
        self.window_s = window_s
        self._max_keys = max_keys
        self._lock = threading.Lock()
        # key -> [window start [s], lines in the window, suppressed, level]
        self._windows = {}
        self._closed = []  # (key, suppressed, level) of windows closed by a later line

    def admit(self, key, level, now_s):
        """Count one line of ``key`` at ``level``; return True if it is to be logged."""
        with self._lock:
            window = self._windows.get(key)
            if window is None and len(self._windows) >= self._max_keys:
                key = LOG_OVERFLOW_KEY
                window = self._windows.get(key)
            if window is None:
                window = self._windows[key] = [now_s, 0, 0, level]
            elif now_s - window[0] >= self.window_s:
                if window[2]:
                    self._closed.append((key, window[2], window[3]))
                window[:] = [now_s, 0, 0, level]
            window[1] += 1
            window[3] = max(window[3], level)
            if window[1] <= self.burst:
                return True
            window[2] += 1
            return False

    def summaries(self, now_s=None):
        """
        Return ``(key, suppressed, level)`` of each window closed by ``now_s`` [s], once.

        Windows that have closed are forgotten (their keys start afresh); ``now_s`` None closes
        every window (at the end).
        """
        with self._lock:
            done, self._closed = self._closed, []
            for key, window in list(self._windows.items()):
                if now_s is None or now_s - window[0] >= self.window_s:
                    del self._windows[key]
                    if window[2]:
                        done.append((key, window[2], window[3]))
            return done


def log_key(text):
    """
    Return ``(client host or None, kind)`` of an SDK log line, the rate limit's key.

    The kind is the text with the client's address and every number blanked, cut to 80
    characters, so lines that differ only in an id or a port count as one.
    """
    match = _CLIENT_ADDRESS.search(text)
    host = (match.group(1) or match.group(2)) if match else None
    kind = _NUMBER.sub('#', _CLIENT_ADDRESS.sub('<client>', text))
    return host, kind[:80]


class SdkLogHandler(logging.Handler):
    """Log the SDK's records on a ROS logger, rate-limited per client host and kind."""

    _SEVERITIES = ((logging.ERROR, 'error'), (logging.WARNING, 'warning'),
                   (logging.INFO, 'info'), (logging.NOTSET, 'debug'))

    def __init__(self, ros_logger, limit=None):
        super().__init__()
        self._ros_logger = ros_logger
        self.limit = limit or LogRateLimit()

    def _log(self, level, text):
        name = next(name for floor, name in self._SEVERITIES if level >= floor)
        getattr(self._ros_logger, name)(text)

    def emit(self, record):
        """Log ``record`` unless its client used up this kind's lines for the window."""
        try:
            text = record.getMessage()
            if self.limit.admit(log_key(text), record.levelno, time.monotonic()):
                if len(text) > SDK_LINE_LIMIT or not text.isprintable():
                    text = quote(text, SDK_LINE_LIMIT)
                self._log(record.levelno, text)
        except Exception:  # logging's contract: a handler never raises
            self.handleError(record)

    def log_summaries(self, final=False):
        """Log one line per closed window that suppressed lines (every window if ``final``)."""
        for (host, kind), count, level in self.limit.summaries(
                None if final else time.monotonic()):
            source = f'client {host}' if host else 'the server'
            self._log(level, f'{count} more line(s) like {quote(kind)} from {source} not logged '
                             f'(at most {self.limit.burst} of a kind per client every '
                             f'{self.limit.window_s:g} s)')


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
            except Exception as err:  # rclpy raises several name errors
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
        # The SDK's log lines go to this node's log (logger tire_shell_monitor.foxglove), each
        # client's rate-limited; the summaries of suppressed lines come from a timer.
        self._sdk_log = SdkLogHandler(self.get_logger().get_child('foxglove'))
        sdk_logger = logging.getLogger(SDK_LOGGER)
        sdk_logger.addHandler(self._sdk_log)
        self._sdk_propagate, sdk_logger.propagate = sdk_logger.propagate, False
        self._server = None
        try:
            self._server = foxglove.start_server(
                name=SERVER_NAME, host=self.host, port=self.port, context=self._fox_context,
                message_backlog_size=CLIENT_BACKLOG_MESSAGES)
        except RuntimeError as err:
            self.close()
            raise MonitorError(
                f'cannot serve on host {self.host!r} port {self.port} (parameters host, port): '
                f'{err}') from err
        try:
            self.port = self._server.port
            self.get_logger().info(f'serving Foxglove WebSocket on ws://{self.host}:{self.port}')
            self.discover()
            self._timer = self.create_timer(discovery_period_s, self.discover)
            self._log_timer = self.create_timer(LOG_WINDOW_S, self._sdk_log.log_summaries)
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
        reading its socket, or never finished its handshake) sees it reset instead. The SDK's
        lines go back to Python's logging after the stop, and the suppressed ones are counted.
        """
        server, self._server = getattr(self, '_server', None), None
        sdk_log, self._sdk_log = getattr(self, '_sdk_log', None), None
        stopped, dropped = (stop_server(server, self.port, STOP_GRACE_S) if server is not None
                            else (True, 0))
        if sdk_log is not None:
            sdk_logger = logging.getLogger(SDK_LOGGER)
            sdk_logger.removeHandler(sdk_log)
            sdk_logger.propagate = self._sdk_propagate
            sdk_log.log_summaries(final=True)
        if dropped:
            self.get_logger().warning(
                f'{dropped} client connection(s) did not take the close within {STOP_GRACE_S} s '
                '(not reading their socket, or no handshake): reset')
        if not stopped:
            self.get_logger().error(
                f'the server still waits for its clients {2 * STOP_GRACE_S} s after the stop; '
                'exiting without it')
        if server is not None:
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
