"""
Fuzzing the table API and the node's message callbacks with any floats (issue 8).

Table: ``TireTable.lookup`` and ``TireTable.deflection_for_load`` never raise, never return an
Inf, return NaN only with a flag that explains it, and the scalar fast path agrees with the
vectorized one bit for bit.

Node: a real ``TireShellNode`` in this process (its own rclpy Context), its publishers swapped
for collectors that serialize each message as rclpy would (so what is checked is what would go
on the wire), and a fake clock (node time and the wall clock its diagnostics throttle uses), so
staleness and every status change are deterministic. Hypothesis drives sequences of inputs on
``on_wheel_speed_cdr``, ``on_deflection_cdr``, ``on_inflation_pressure_cdr`` and
``on_joint_state_cdr`` (the CDR bytes the subscriptions deliver) plus
clock steps and diagnostics timer ticks, and after every step checks: no exception reached the
node's guard (no ``internal`` condition), no NaN/Inf in a published wrench or patch, NaN in a
published state only with flags, every input that gave no output left an ERROR/WARN status
naming the input at fault, and published outputs never come with an ERROR status.
"""

import math
import types

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from hypothesis import event, given, HealthCheck, settings, strategies as st
import numpy as np
import pytest
import rclpy
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray

from tire_shell_ros.model.flags import Flag
from tire_shell_ros.node import tire_shell_node
from tire_shell_ros.output_policy import ERROR, OK
from tire_shell_ros.outputs import PATCH_FIELDS, REQUIRED_FINITE, STATE_FIELDS
from tire_shell_ros.table import default_table

STALE_TIMEOUT_S = 0.5
JOINT = 'fz_wheel_joint'
# Any float64 at all: NaN, ±Inf, ±0, subnormals, ±1.8e308.
any_float = st.floats(allow_nan=True, allow_infinity=True, width=64)
# Values a real sensor sends, so sequences also reach the publishing paths often.
plausible_speed = st.floats(-150.0, 150.0)
plausible_deflection = st.floats(0.0, 0.06)
plausible_pressure = st.floats(50_000.0, 400_000.0)
EXPLAINS_NAN = int(Flag.INPUT_INVALID | Flag.EDGE_NOT_FOUND | Flag.SHELL_UNSTABLE
                   | Flag.NO_CONTACT)

INPUT_ECHOES = ('omega_rad_s', 'deflection_m', 'pressure_Pa')


@pytest.fixture(scope='module')
def table():
    return default_table('bias_ply_7.50x14', 'viscous')


# ------------------------------------------------------------------------------------ table
def _as_point(value, kind):
    """Present one float as a Python float, a numpy float64 or a 0-d array (both code paths)."""
    if kind == 'np':
        return np.float64(value)
    if kind == 'array':
        return np.array(value)
    return float(value)


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(any_float, any_float, any_float, st.sampled_from(['py', 'np', 'array']))
def test_lookup_never_raises_and_flags_every_nan(table, omega, deflection, pressure, kind):
    # Overflow, 0/0 or x/0 inside the table is a finding (underflow to 0 is harmless).
    with np.errstate(over='raise', invalid='raise', divide='raise'):
        result = table.lookup(_as_point(omega, kind), _as_point(deflection, kind),
                              _as_point(pressure, kind))
    flags = int(result['flags'])
    finite_inputs = all(math.isfinite(v) for v in (omega, deflection, pressure))
    valid = finite_inputs and deflection >= 0.0 and pressure >= 0.0
    assert bool(flags & int(Flag.INPUT_INVALID)) == (not valid), (omega, deflection, pressure)
    for name, value in result.items():
        if name == 'flags' or (not valid and name in INPUT_ECHOES):
            continue  # an invalid point echoes its inputs as given (NaN, Inf), flagged
        value = float(value)
        assert not math.isinf(value), (name, omega, deflection, pressure)
        if math.isnan(value):
            assert flags & EXPLAINS_NAN, (name, omega, deflection, pressure, flags)
    if valid:
        # Clamped, never extrapolated: the point used is inside the table, flagged if moved.
        low_o, high_o = table.omega_range
        used = (float(result['omega_rad_s']), float(result['deflection_m']),
                float(result['pressure_Pa']))
        assert low_o <= used[0] <= high_o
        assert table.deflection_range[0] <= used[1] <= table.deflection_range[1]
        assert table.pressure_range[0] <= used[2] <= table.pressure_range[1]
        moved = used != (abs(omega), deflection, pressure)
        assert bool(flags & int(Flag.OUT_OF_TABLE)) == moved
        assert bool(flags & int(Flag.REVERSED_ROTATION)) == (omega < 0.0)
        missing = [n for n in REQUIRED_FINITE if not math.isfinite(float(result[n]))]
        assert not missing or flags & EXPLAINS_NAN


@settings(max_examples=150, deadline=None)
@given(st.lists(st.tuples(any_float, any_float, any_float), min_size=1, max_size=6))
def test_scalar_and_vector_lookups_agree(table, points):
    omega, deflection, pressure = (np.array(column) for column in zip(*points))
    vector = table.lookup(omega, deflection, pressure)
    for i, point in enumerate(points):
        scalar = table.lookup(*point)
        for name in vector:
            np.testing.assert_array_equal(scalar[name], vector[name][i], err_msg=f'{name} {point}')


@settings(max_examples=300, deadline=None)
@given(any_float, any_float, any_float)
def test_deflection_for_load_never_raises_and_flags_every_nan(table, load, omega, pressure):
    with np.errstate(over='raise', invalid='raise', divide='raise'):
        deflection, flags = table.deflection_for_load(load, omega, pressure, return_flags=True)
    flags = int(flags)
    invalid = not all(math.isfinite(v) for v in (load, omega, pressure)) or pressure < 0.0
    assert bool(flags & int(Flag.INPUT_INVALID)) == invalid, (load, omega, pressure)
    if invalid:
        assert math.isnan(float(deflection))
        return
    deflection = float(deflection)
    assert table.deflection_range[0] <= deflection <= table.deflection_range[1]
    if load <= 0.0:
        assert flags & int(Flag.NO_CONTACT)
    if not flags & int(Flag.OUT_OF_TABLE | Flag.NO_CONTACT):
        # The table's own inverse: looking the answer up gives the load back.
        back = table.lookup(omega, deflection, pressure)
        assert float(back['load_N']) == pytest.approx(load, rel=1e-6, abs=1e-6)


# ------------------------------------------------------------------------------------- node
class Collector:
    """Stands in for an rclpy publisher: keeps each message as what goes on the wire, decoded."""

    def __init__(self, msg_type):
        self.msg_type = msg_type
        self.messages = []

    def publish(self, msg):
        # The node publishes its outputs as CDR bytes, /diagnostics as a message object.
        data = msg if isinstance(msg, bytes) else serialize_message(msg)
        self.messages.append(deserialize_message(data, self.msg_type))

    def get_subscription_count(self):
        return 1


class FakeClock:
    """
    The node's time, and a wall clock for its diagnostics throttle.

    The wall clock moves a second per reading, so the 0.1 s throttle never holds a status
    change back and the last published status is always the node's current one.
    """

    def __init__(self):
        self.ns = 1_700_000_000_000_000_000
        self.wall_s = 0.0

    def now_ns(self):
        return self.ns

    def monotonic(self):
        self.wall_s += 1.0
        return self.wall_s


class Rig:
    """A TireShellNode with collecting publishers and a fake clock."""

    def __init__(self, context, clock, **params):
        overrides = [Parameter(k, value=v) for k, v in params.items()]
        self.node = tire_shell_node.TireShellNode(context=context, namespace='/fz',
                                                  parameter_overrides=overrides)
        self.node._now_ns = clock.now_ns
        self.wrench = self.node.wrench_pub = Collector(WrenchStamped)
        self.patch = self.node.patch_pub = Collector(Float64MultiArray)
        self.state = self.node.state_pub = Collector(Float64MultiArray)
        self.diagnostics = self.node.diagnostics_pub = Collector(DiagnosticArray)

    def last_status(self):
        status = self.diagnostics.messages[-1].status[0]
        return status.level[0], status.message


@pytest.fixture(scope='module')
def rigs():
    clock = FakeClock()
    # The node throttles /diagnostics on time.monotonic(): give it the fake clock too, so every
    # status change is published and the checks below see it.
    original_time = tire_shell_node.time
    tire_shell_node.time = types.SimpleNamespace(monotonic=clock.monotonic)
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        topic = Rig(context, clock, stale_timeout=STALE_TIMEOUT_S)
        joint = Rig(context, clock, stale_timeout=STALE_TIMEOUT_S,
                    wheel_speed_source='joint_state', wheel_joint=JOINT)
        yield {'topic': topic, 'joint': joint, 'clock': clock}
    finally:
        tire_shell_node.time = original_time
        for name in ('topic', 'joint'):
            if name in locals():
                locals()[name].node.destroy_node()
        rclpy.try_shutdown(context=context)


def _value(plausible):
    return st.one_of(any_float, plausible)


joint_states = st.builds(
    lambda names, velocities, stamp: (names, velocities, stamp),
    st.lists(st.sampled_from([JOINT, 'other_joint', '', 'fz']), max_size=4),
    st.lists(_value(plausible_speed), max_size=4),
    st.tuples(st.integers(0, 2**31 - 1), st.integers(0, 999_999_999)))
events = st.lists(st.one_of(
    st.tuples(st.just('wheel_speed'), _value(plausible_speed)),
    st.tuples(st.just('deflection'), _value(plausible_deflection)),
    st.tuples(st.just('inflation_pressure'), _value(plausible_pressure)),
    st.tuples(st.just('joint_state'), joint_states),
    st.tuples(st.just('advance_s'), st.sampled_from([0.001, 0.01, 0.2, 0.6, 5.0])),
    st.tuples(st.just('diagnostics_timer'), st.none()),
), min_size=1, max_size=25)


def _check_outputs(rig, start):
    """Every output published since ``start`` (counts) is finite or flagged."""
    wrenches = rig.wrench.messages[start[0]:]
    patches = rig.patch.messages[start[1]:]
    states = rig.state.messages[start[2]:]
    assert len(wrenches) == len(patches) == len(states)
    for wrench, patch, state in zip(wrenches, patches, states):
        w = wrench.wrench
        values = [w.force.x, w.force.y, w.force.z, w.torque.x, w.torque.y, w.torque.z]
        assert all(math.isfinite(v) for v in values), values
        assert [d.label for d in patch.layout.dim] == list(PATCH_FIELDS)
        assert all(math.isfinite(v) for v in patch.data), list(patch.data)
        fields = dict(zip(STATE_FIELDS, state.data))
        assert [d.label for d in state.layout.dim] == list(STATE_FIELDS)
        flags = int(fields['flags'])
        for name, value in fields.items():
            assert not math.isinf(value), (name, fields)
            if math.isnan(value):
                assert flags, f'unflagged NaN in tire_state.{name}: {fields}'
        for name in ('load_N', 'drag_N', 'moment_Nm', 'theta_fwd', 'theta_aft'):
            assert math.isfinite(fields[name]), (name, fields)
    return len(wrenches)


def _culprits(rig, kind):
    """Return what a rejection after a ``kind`` message may name: an input's topic, the model."""
    topics = rig.node.topics
    others = (topics['deflection'], topics['inflation_pressure'], 'no finite solution')
    if kind == 'joint_state':
        # topics['wheel_speed'] is the JointState topic in this mode.
        return (topics['wheel_speed'], f'joint {JOINT!r}', *others)
    return (topics['wheel_speed'], *others)


def _send(rig, kind, value):
    """Deliver one message as the subscriptions do: its CDR bytes to the raw callback."""
    node = rig.node
    if kind == 'wheel_speed':
        node.on_wheel_speed_cdr(serialize_message(Float64(data=value)))
    elif kind == 'deflection':
        node.on_deflection_cdr(serialize_message(Float64(data=value)))
    elif kind == 'inflation_pressure':
        node.on_inflation_pressure_cdr(serialize_message(Float64(data=value)))
    elif kind == 'joint_state':
        names, velocities, (sec, nanosec) = value
        msg = JointState(name=names, velocity=velocities)
        msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
        node.on_joint_state_cdr(serialize_message(msg))
    elif kind == 'diagnostics_timer':
        node.on_diagnostics_timer()


@settings(max_examples=600, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(st.sampled_from(['topic', 'joint']), events)
def test_callbacks_never_raise_never_publish_unflagged_nan(rigs, which, sequence):
    rig, clock = rigs[which], rigs['clock']
    node = rig.node
    # A fresh start for each example: no inputs yet, a clean health.
    for entry in node.inputs.values():
        entry.value, entry.received_ns, entry.stamp = None, None, None
    node.health = tire_shell_node.diagnostics.Health()
    speed_kind = 'joint_state' if which == 'joint' else 'wheel_speed'
    for kind, value in sequence:
        if kind in ('wheel_speed', 'joint_state') and kind != speed_kind:
            continue  # that subscription does not exist in this mode
        if kind == 'advance_s':
            clock.ns += int(value * 1e9)
            continue
        clock.ns += 1_000_000  # 1 ms between messages: the node's rate
        counts = (len(rig.wrench.messages), len(rig.patch.messages), len(rig.state.messages))
        published, rejected = node.published, node.rejected
        _send(rig, kind, value)
        assert node.health.level_of('internal') == OK, node.health.summary()
        out = _check_outputs(rig, counts)
        if kind != speed_kind:
            # Only the wheel-speed message triggers an evaluation (publish_mode on_input).
            assert out == 0
            continue
        assert (node.published - published, node.rejected - rejected) in ((1, 0), (0, 1))
        assert out == node.published - published
        level, message = rig.last_status()
        # Shown by --hypothesis-show-statistics: how often each path was reached.
        event('published' if out else f'rejected at level {level}')
        if out:
            # ERROR means the outputs stopped: never together with an output.
            assert level != ERROR, message
            assert node.health.summary()[0] != ERROR, node.health.summary()
        else:
            # The rejection is published, at WARN or ERROR, naming what is wrong.
            assert level in (1, 2), message
            assert any(c in message for c in _culprits(rig, kind)), message
            assert level == node.health.summary()[0]
