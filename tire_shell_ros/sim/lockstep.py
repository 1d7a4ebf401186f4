"""
The simulator's ROS side: one step's messages out, the wheels' wrenches for that step back.

The lockstep protocol, per step k at simulated time t_k:

1. publish ``/clock`` = t_k;
2. publish each wheel's vertical input (``/<w>/deflection`` or ``/<w>/wheel_load``), then one
   ``/joint_states`` (header stamp t_k, the wheel joints' angles and velocities) and
   ``/odom``; the vertical inputs go first because the nodes evaluate on the JointState;
3. wait until every wheel that is asked has answered with a ``/<w>/tire_wrench`` stamped t_k
   (the node stamps each output with its JointState's stamp), or until the step's deadline
   (``timeout_s`` of wall time after the publishes). A wheel that has not answered by then is
   missed: its last wrench is held, the simulator goes on. A wrench with an older stamp (a
   late answer) is dropped. Nothing here sleeps: the wait is one rcl wait set, woken by the
   first message (or the stop guard condition).

Everything is published as CDR bytes (``cdr_messages``) and the wrenches are taken raw from a
wait set, as ``tire_shell_record`` takes its messages: no executor, no message objects.
"""

import contextlib
import time

from geometry_msgs.msg import WrenchStamped
from nav_msgs.msg import Odometry
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from tire_shell_ros.sim import cdr_messages as cdr

# The vertical input topic (leaf) of each coupling.
VERTICAL_TOPICS = {'force': 'deflection', 'estimate': 'wheel_load'}


def _unused(_msg):
    """Subscription callback no executor calls: the lockstep takes messages itself."""


class WheelReply:
    """The latest wrench of one wheel: its stamp [ns] and wheel-frame force x, z [N]."""

    __slots__ = ('stamp_ns', 'force_x', 'force_z', 'torque_y', 'count')

    def __init__(self):
        self.stamp_ns = -1
        self.force_x = 0.0
        self.force_z = 0.0
        self.torque_y = 0.0
        self.count = 0


class Lockstep:
    """
    Publishers and wrench subscriptions of the simulator's node, and the per-step exchange.

    Parameters
    ----------
    node : rclpy.node.Node
        The simulator's node (its clock is not used: time is the simulation's).
    wheels : sequence of str
        Wheel namespaces (``fl`` ...).
    joints : sequence of str
        The JointState name of each wheel's joint, same order.
    coupling : str
        ``force`` (deflection inputs) or ``estimate`` (wheel_load inputs).
    qos_depth : int
        History depth of every publisher and subscription (reliable, keep last).

    """

    def __init__(self, node, wheels, joints, coupling, qos_depth=100):
        self.node = node
        self.wheels = tuple(wheels)
        self.vertical_leaf = VERTICAL_TOPICS[coupling]
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=qos_depth,
                         reliability=ReliabilityPolicy.RELIABLE)
        self.clock_pub = node.create_publisher(Clock, '/clock', qos)
        self.vertical_pubs = [node.create_publisher(Float64, f'/{w}/{self.vertical_leaf}', qos)
                              for w in self.wheels]
        self.joint_pub = node.create_publisher(JointState, '/joint_states', qos)
        self.odom_pub = node.create_publisher(Odometry, '/odom', qos)
        self.wrench_subs = [node.create_subscription(WrenchStamped, f'/{w}/tire_wrench', _unused,
                                                     qos, raw=True) for w in self.wheels]
        self.replies = [WheelReply() for _ in self.wheels]
        self.late_wrenches = 0
        self._clock_msg = cdr.clock_message()
        self._joint_msg = cdr.joint_state_message(list(joints))
        self._odom_msg = cdr.odometry_message()
        self._guard = node.create_guard_condition(_unused)
        self._stack = contextlib.ExitStack()
        self._wait_set = None

    # --------------------------------------------------------------- set-up
    def __enter__(self):
        """Hold the rcl handles for the run and build the wait set once."""
        stack = self._stack
        for sub in self.wrench_subs:
            stack.enter_context(sub.handle)
        stack.enter_context(self._guard.handle)
        context = self.node.context
        stack.enter_context(context.handle)
        self._wait_set = _rclpy.WaitSet(len(self.wrench_subs), 1, 0, 0, 0, 0, context.handle)
        return self

    def __exit__(self, *exc):
        self._wait_set = None
        self._stack.close()
        return False

    def wake(self):
        """End a wait at once (from a signal watcher or another thread)."""
        self._guard.trigger()

    def destroy(self):
        """Destroy the guard condition (the node destroys the rest)."""
        self.node.destroy_guard_condition(self._guard)

    def subscriber_counts(self):
        """{topic: subscriptions matched} of every publisher, and each wrench's publishers."""
        counts = {'/clock': self.clock_pub.get_subscription_count(),
                  '/joint_states': self.joint_pub.get_subscription_count(),
                  '/odom': self.odom_pub.get_subscription_count()}
        for wheel, pub in zip(self.wheels, self.vertical_pubs):
            counts[f'/{wheel}/{self.vertical_leaf}'] = pub.get_subscription_count()
        return counts

    def wrench_publisher_counts(self):
        """Return the publishers matched on each ``/<w>/tire_wrench``, wheel order."""
        return [sub.get_publisher_count() for sub in self.wrench_subs]

    # ----------------------------------------------------------------- step
    def publish_step(self, t_ns, vertical, angles_rad, omegas_rad_s, pose, twist):
        """
        Publish step k's messages, vertical inputs before the JointState.

        Parameters
        ----------
        t_ns : int
            t_k [ns]: /clock, and the stamp of /joint_states and /odom.
        vertical : sequence of float
            Per wheel: deflection H [m] (coupling force) or load [N] (estimate).
        angles_rad, omegas_rad_s : sequence of float
            Per wheel: joint angle [rad] and velocity Ω [rad/s].
        pose : sequence of 7 float
            Chassis x, y, z [m] and quaternion x, y, z, w, in the odom (world) frame.
        twist : sequence of 6 float
            Chassis linear x, y, z [m/s] and angular x, y, z [rad/s] in base_link.

        """
        clock = self._clock_msg
        clock.set_stamp(t_ns)
        self.clock_pub.publish(clock.bytes())
        for pub, value in zip(self.vertical_pubs, vertical):
            pub.publish(cdr.float64_bytes(float(value)))
        joint = self._joint_msg
        joint.set_stamp(t_ns)
        joint.pack('position', *angles_rad)
        joint.pack('velocity', *omegas_rad_s)
        self.joint_pub.publish(joint.bytes())
        odom = self._odom_msg
        odom.set_stamp(t_ns)
        odom.pack('pose', *pose)
        odom.pack('twist', *twist)
        self.odom_pub.publish(odom.bytes())

    def wait_for_wrenches(self, t_ns, asked, deadline, stop=None):
        """
        Take wrenches until every wheel in ``asked`` has one stamped ``t_ns``, or ``deadline``.

        Parameters
        ----------
        t_ns : int
            The step's time [ns]: the stamp the answers carry.
        asked : list of bool
            Per wheel, whether its answer is waited for.
        deadline : float
            ``time.monotonic()`` value after which the wait ends.
        stop : runner.StopRequest, optional
            A stop ends the wait too.

        Returns
        -------
        list of bool
            Per wheel, whether it answered this step (its ``replies`` entry is updated).

        """
        replies = self.replies
        answered = [False] * len(replies)
        pending = sum(asked)
        wait_set = self._wait_set
        subs = self.wrench_subs
        while True:
            for k, sub in enumerate(subs):
                pending -= self._take(k, sub, t_ns, asked, answered)
            if pending <= 0 or (stop is not None and stop.is_set()):
                return answered
            remaining = deadline - time.monotonic()
            if remaining <= 0.0:
                return answered
            wait_set.clear_entities()
            for sub in subs:
                wait_set.add_subscription(sub.handle)
            wait_set.add_guard_condition(self._guard.handle)
            wait_set.wait(int(remaining * 1e9))

    def _take(self, k, sub, t_ns, asked, answered):
        """Take every queued wrench of wheel ``k``; return 1 if it answered step ``t_ns`` now."""
        take = sub.handle.take_message
        reply = self.replies[k]
        newly = 0
        while True:
            got = take(WrenchStamped, True)
            if got is None:
                return newly
            wrench = cdr.read_wrench(got[0])
            if wrench is None or wrench[0] != t_ns:
                # An answer to a step already given up on (or to none: unreadable, or a stamp
                # this run never sent): not this step's.
                self.late_wrenches += 1
                continue
            reply.stamp_ns = wrench[0]
            reply.force_x, reply.force_z, reply.torque_y = wrench[1], wrench[3], wrench[5]
            if not answered[k]:
                reply.count += 1
                answered[k] = True
                newly += 1 if asked[k] else 0
