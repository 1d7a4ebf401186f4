"""
``tire_shell_node``: wheel speed and deflection in, tire wrench, patch edges and state out.

One node per wheel, all names relative, so ``__ns:=/fl`` puts a wheel's topics under ``/fl``.
The heavy work (the shell model) is done once, in the lookup table; a callback is one table
lookup (a few microseconds) and three publishes. What each bad input gives is
decided by ``output_policy`` (the README's bad-input table), the same module offline
processing asks; in short: invalid, stale or missing inputs stop the outputs (ERROR), points
outside the table are clamped and flagged (WARN).
"""

import functools
import math
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import (
    InvalidParameterTypeException,
    InvalidParameterValueException,
    ParameterException,
)
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray

from tire_shell_ros import output_policy as policy
from tire_shell_ros.bag import cdr, cdr_scan
from tire_shell_ros.model.flags import Flag
from tire_shell_ros.node import diagnostics, inputs, parameters
from tire_shell_ros.node.messages import OutputMessages
from tire_shell_ros.node.recorder import Recorder, unique_bag_path
from tire_shell_ros.node.runner import run_nodes, StartupError
from tire_shell_ros.node.table_slot import TableLoadError, TableSlot

NODE_NAME = policy.NODE_NAME
_OUT_OF_TABLE = int(Flag.OUT_OF_TABLE)
_MODEL_WARN_FLAGS = int(policy.MODEL_WARN_FLAGS)
# The flags of an estimate that raise a condition (table_range or model).
_CONDITION_FLAGS = _OUT_OF_TABLE | _MODEL_WARN_FLAGS
# The fastest a change of state re-publishes /diagnostics [s]; the timer catches the rest.
_MIN_CHANGE_INTERVAL_S = 0.1
_FLOAT64_TYPE = 'std_msgs/msg/Float64'
_WRENCH_TYPE = 'geometry_msgs/msg/WrenchStamped'
_MULTIARRAY_TYPE = 'std_msgs/msg/Float64MultiArray'
_JOINT_STATE_TYPE = 'sensor_msgs/msg/JointState'


def guarded(role):
    """Wrap a callback so an unexpected exception becomes an ERROR diagnostic, not a crash."""
    def wrap(method):
        @functools.wraps(method)
        def callback(self, *args):
            try:
                return method(self, *args)
            except Exception as exc:  # a callback must never take the node down
                self.report_exception(role, exc)
                return None
        return callback
    return wrap


class TireShellNode(Node):
    """
    The rolling-tire estimator node for one wheel.

    Parameters
    ----------
    **kwargs
        Passed to ``rclpy.node.Node`` (e.g. ``namespace``, ``parameter_overrides``).

    Raises
    ------
    StartupError
        For a bad parameter value or an unusable table (the node is destroyed first).

    """

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        try:
            self._setup()
        except BaseException:
            self.destroy_node()
            raise

    # ------------------------------------------------------------------ set-up
    def _setup(self):
        self._config = None
        self.health = diagnostics.Health()
        self.add_on_set_parameters_callback(self.on_set_parameters)
        try:
            self._config = parameters.declare(self)
        except InvalidParameterTypeException as exc:
            hint = (' (in YAML a double needs a decimal point: 165474.0, not 165474)'
                    if "'INTEGER', expecting type 'DOUBLE'" in str(exc) else '')
            raise StartupError(f'bad parameter type: {exc}{hint}') from None
        except (InvalidParameterValueException, ParameterException) as exc:
            raise StartupError(f'bad parameter: {exc}') from None
        config = self._config
        if config.wheel_speed_source == 'joint_state' and not config.wheel_joint:
            raise StartupError('parameter wheel_joint: wheel_speed_source is joint_state, so '
                               'wheel_joint must name the joint to read (e.g. fl_wheel_joint)')
        for name in parameters.unknown_overrides(self):
            self.get_logger().warning(
                f'parameter {name!r} is not a tire_shell_node parameter (typo?); ignored')
        try:
            self.tables = TableSlot(config, self._report_table, self.get_logger().info)
        except TableLoadError as exc:
            raise StartupError(str(exc)) from None
        self.add_post_set_parameters_callback(self.on_parameters_set)

        self.inputs = {name: inputs.InputSlot() for name in (
            'wheel_speed', 'wheel_load' if config.vertical_input == 'load' else 'deflection',
            'inflation_pressure')}
        # The same slots in evaluation order (wheel speed, vertical, pressure), for evaluate.
        self._slots = tuple(self.inputs.values())
        self.published = 0
        self.rejected = 0
        # (value_fields, values, flags) of the latest output (TireTable.lookup_values), or None.
        self.last_result = None
        self.outputs = OutputMessages(config.frame_id)
        # The node clock's reading without rclpy's Time object (``_now_ns``).
        self._clock_now = inputs.clock_reader(self.get_clock())

        qos = QoSProfile(
            history=HistoryPolicy.KEEP_LAST, depth=config.qos_depth,
            reliability=(ReliabilityPolicy.BEST_EFFORT if config.qos_reliability == 'best_effort'
                         else ReliabilityPolicy.RELIABLE))
        self.wrench_pub = self.create_publisher(WrenchStamped, 'tire_wrench', qos)
        self.patch_pub = self.create_publisher(Float64MultiArray, 'patch_edges', qos)
        self.state_pub = self.create_publisher(Float64MultiArray, 'tire_state', qos)
        self.diagnostics_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        # Inputs arrive as CDR bytes (raw): reading the values out of them costs a tenth of
        # what rclpy's conversion to message objects does (bag/cdr.py).
        self._joint_key = config.wheel_joint.encode()
        # The vertical input is subscribed first: when it and the wheel speed are ready in the
        # same wait, the single-threaded executor takes them in this order, so the speed that
        # triggers an evaluation finds the vertical value sent before it (a simulator's step).
        self.vertical = 'wheel_load' if config.vertical_input == 'load' else 'deflection'
        self.vertical_sub = self.create_subscription(
            Float64, self.vertical, self.on_deflection_cdr if self.vertical == 'deflection'
            else self.on_wheel_load_cdr, qos, raw=True)
        if config.wheel_speed_source == 'joint_state':
            self.speed_sub = self.create_subscription(
                JointState, config.joint_state_topic, self.on_joint_state_cdr, qos, raw=True)
        else:
            self.speed_sub = self.create_subscription(
                Float64, 'wheel_speed', self.on_wheel_speed_cdr, qos, raw=True)
        self.pressure_sub = self.create_subscription(
            Float64, 'inflation_pressure', self.on_inflation_pressure_cdr, qos, raw=True)

        # Resolved names, looked up once: rclpy's topic_name property calls into rcl each time.
        self.topics = {'wheel_speed': self.speed_sub.topic_name,
                       self.vertical: self.vertical_sub.topic_name,
                       'inflation_pressure': self.pressure_sub.topic_name,
                       'tire_wrench': self.wrench_pub.topic_name,
                       'patch_edges': self.patch_pub.topic_name,
                       'tire_state': self.state_pub.topic_name}
        self.status_name = policy.status_name(self.get_fully_qualified_name())
        self._last_status = None
        self._last_status_wall = 0.0
        self._checked_version = None
        self._range_text = (None, '')
        self._last_periodic_wall = 0.0
        # The steady clock keeps /diagnostics alive while a simulation is paused or before its
        # first /clock message.
        self.diagnostics_timer = self.create_timer(
            _MIN_CHANGE_INTERVAL_S, self.on_diagnostics_timer,
            clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._subscribed = (True, True, True)
        self.publish_timer = None
        self._apply_publish_mode(config)
        self.recorder = None
        if config.record:
            self._start_recording(config)
        for name in ('wheel_speed', self.vertical):
            self.health.set(name, policy.level_of('waiting'), self._waiting_text(name))
        self.get_logger().info(
            f'tire {self.table.tire.name}, {self.table.loss_law} loss, table '
            f'{self.table.path or "(built in memory)"}; publish_mode {config.publish_mode}, '
            f'speed from {self.speed_sub.topic_name}')

    @property
    def config(self):
        """The parameter values in force (``parameters.Config``)."""
        return self._config

    @property
    def executor_name(self):
        """The ``executor`` parameter: which executor main() spins with."""
        return self._config.executor

    def _apply_publish_mode(self, config):
        if self.publish_timer is not None:
            self.destroy_timer(self.publish_timer)
            self.publish_timer = None
        if config.publish_mode == 'rate':
            # Node clock: with use_sim_time the rate is in simulated time.
            self.publish_timer = self.create_timer(1.0 / config.publish_rate,
                                                   self.on_publish_timer)

    def _input_kind(self, name):
        return ('sensor_msgs/JointState' if name == 'wheel_speed'
                and self._config.wheel_speed_source == 'joint_state' else 'std_msgs/Float64')

    def _waiting_text(self, name):
        return policy.waiting_text(self.topics[name], self._input_kind(name))

    # ------------------------------------------------------------- parameters
    def on_set_parameters(self, params):
        """Validate proposed parameter values (only this node's names); no side effects."""
        try:
            return parameters.validate(params, self._config)
        except Exception as exc:  # refuse, with the reason, rather than crash
            return SetParametersResult(
                successful=False, reason=f'internal error validating parameters: {exc!r}')

    @guarded('parameters')
    def on_parameters_set(self, params):
        """Act on accepted parameter changes: reload the table, switch modes, recording."""
        changes = {p.name: p.value for p in params if p.name in parameters.SPEC_BY_NAME}
        if not changes:
            return
        old, new = self._config, self._config.replaced(changes)
        self._config = new
        if new.frame_id != old.frame_id:
            self.outputs.set_frame_id(new.frame_id)
        if new.wheel_joint != old.wheel_joint:
            self._joint_key = new.wheel_joint.encode()
        if new.inflation_pressure != old.inflation_pressure:
            self.tables.set_pressure_setting(new.inflation_pressure)
        if (new.publish_mode, new.publish_rate) != (old.publish_mode, old.publish_rate):
            self._apply_publish_mode(new)
        if (new.tire, new.loss_law, new.table_path) != (old.tire, old.loss_law,
                                                        old.table_path):
            self.tables.reload(new)
        if new.record != old.record or (new.record and new.record_path != old.record_path):
            self._stop_recording()
            if new.record:
                self._start_recording(new)
        self.publish_diagnostics(force=True)

    @property
    def table(self):
        """The lookup table in service (``TableSlot``: reloads swap it)."""
        return self.tables.table

    def _report_table(self, condition, text):
        if condition is None:
            self.health.clear('table')
        else:
            self.health.set('table', policy.level_of(condition), text)

    # -------------------------------------------------------------- recording
    def _start_recording(self, config):
        path = unique_bag_path(config.record_path, self.get_namespace())
        try:
            self.recorder = Recorder(path)
        except Exception as exc:  # BagError or OSError: report, keep running
            self.recorder = None
            self.health.set('recording', policy.level_of('recording_failed'),
                            f'cannot record to {path}: {exc}; outputs '
                            'continue: fix record_path, then set record false and true')
            return
        self.health.clear('recording')
        self.get_logger().info(f'recording to {path}')

    def _stop_recording(self):
        recorder, self.recorder = self.recorder, None
        if recorder is not None:
            error = recorder.close()
            if error:
                self.get_logger().error(f'recording {recorder.path}: {error}')
            else:
                self.get_logger().info(f'recorded {recorder.count} messages to {recorder.path}')

    def _record(self, topic, type_name, data, now_ns):
        """Record ``data`` (CDR bytes of a ``type_name`` message) on ``topic``."""
        recorder = self.recorder
        if recorder is None:
            return
        recorder.write_serialized(topic, type_name, data, now_ns)
        if recorder.error is not None and self.health.level_of('recording') == policy.OK:
            self.health.set('recording', policy.level_of('recording_failed'),
                            f'recording to {recorder.path} failed: {recorder.error}; outputs '
                            'continue unrecorded: free disk space, then set record false '
                            'and true to start a new bag')

    # ----------------------------------------------------------------- inputs
    def _now_ns(self):
        """Return the node clock's time [ns] (ROS time: simulated with use_sim_time)."""
        return self._clock_now().nanoseconds

    @guarded('wheel_speed')
    def on_wheel_speed_cdr(self, data):
        """Take a wheel speed Ω [rad/s] (std_msgs/Float64, CDR); publish in mode on_input."""
        now_ns = self._now_ns()
        if self.recorder is not None:
            self._record(self.topics['wheel_speed'], _FLOAT64_TYPE, data, now_ns)
        value = inputs.read_float64(data)
        if value is None:
            self._take_malformed('wheel_speed', 'Float64', now_ns, cdr.float64_problem(data))
            return
        self._take_speed(value, now_ns, None)

    @guarded('joint_state')
    def on_joint_state_cdr(self, data):
        """Take the wheel joint's velocity [rad/s] from a JointState (CDR), keeping its stamp."""
        now_ns = self._now_ns()
        if self.recorder is not None:
            self._record(self.topics['wheel_speed'], _JOINT_STATE_TYPE, data, now_ns)
        status, sec, nanosec, velocity, at = cdr_scan.scan_joint_state(data, self._joint_key)
        if status == cdr_scan.FOUND:
            self._take_speed(velocity, now_ns, (sec, nanosec) if sec or nanosec else None)
        elif status == cdr_scan.ABSENT:
            self._joint_missing(now_ns, cdr_scan.first_names(data))
        elif status == cdr_scan.MALFORMED:
            self._take_malformed('wheel_speed', 'JointState', now_ns,
                                 f'{len(data)} bytes, a length at byte {at} runs past the end')
        else:
            # Another encoding (big endian): the message object is the validating path.
            try:
                msg = deserialize_message(data, JointState)
            except Exception:  # rclpy raises RMWError and others: the sender's message is bad
                self._take_malformed('wheel_speed', 'JointState', now_ns,
                                     cdr.header_problem(data)
                                     or 'rclpy cannot deserialize it')
                return
            self._take_joint_state(msg, now_ns)

    def _take_joint_state(self, msg, now_ns):
        """Take a JointState message object (the validating path)."""
        try:
            index = msg.name.index(self._config.wheel_joint)
            velocity = msg.velocity[index]
        except (ValueError, IndexError):
            self._joint_missing(now_ns, msg.name[:8])
            return
        stamp = msg.header.stamp
        self._take_speed(velocity, now_ns, (stamp.sec, stamp.nanosec)
                         if stamp.sec or stamp.nanosec else None)

    def _joint_missing(self, now_ns, names):
        problem = ('joint_missing', policy.joint_missing_text(
            self._config.wheel_joint, self.topics['wheel_speed'], list(names)))
        if self._config.publish_mode == 'on_input':
            # Evaluated like any input, so the other inputs' conditions are current too.
            self._evaluate_and_publish(now_ns, None, speed_problem=problem)
        else:
            self._set_condition('wheel_speed', problem)

    def _take_malformed(self, name, kind, now_ns, detail):
        """Take a message that could not be read: its input gives no output until a good one."""
        self.inputs[name].mark_malformed(
            policy.malformed_text(kind, self.topics[name], detail), now_ns)
        if name == 'wheel_speed' and self._config.publish_mode == 'on_input':
            self._evaluate_and_publish(now_ns, None)

    def _take_speed(self, value, now_ns, stamp):
        self.inputs['wheel_speed'].update(float(value), now_ns, stamp)
        if self._config.publish_mode == 'on_input':
            self._evaluate_and_publish(now_ns, stamp)

    @guarded('deflection')
    def on_deflection_cdr(self, data):
        """Take a deflection H [m] (std_msgs/Float64, CDR, compression positive)."""
        self._take_vertical(data)

    @guarded('wheel_load')
    def on_wheel_load_cdr(self, data):
        """Take a vertical load [N] (std_msgs/Float64, CDR; ``vertical_input: load``)."""
        self._take_vertical(data)

    def _take_vertical(self, data):
        name = self.vertical
        now_ns = self._now_ns()
        if self.recorder is not None:
            self._record(self.topics[name], _FLOAT64_TYPE, data, now_ns)
        value = inputs.read_float64(data)
        if value is None:
            self._take_malformed(name, 'Float64', now_ns, cdr.float64_problem(data))
            return
        self.inputs[name].update(value, now_ns)

    @guarded('inflation_pressure')
    def on_inflation_pressure_cdr(self, data):
        """Take an inflation pressure p0 [Pa] (CDR); it replaces the parameter while fresh."""
        now_ns = self._now_ns()
        if self.recorder is not None:
            self._record(self.topics['inflation_pressure'], _FLOAT64_TYPE, data, now_ns)
        value = inputs.read_float64(data)
        if value is None:
            self._take_malformed('inflation_pressure', 'Float64', now_ns,
                                 cdr.float64_problem(data))
            return
        self.inputs['inflation_pressure'].update(value, now_ns)

    @guarded('publish_timer')
    def on_publish_timer(self):
        """Publish the latest inputs' outputs (publish_mode rate)."""
        speed = self.inputs['wheel_speed']
        self._evaluate_and_publish(self._now_ns(), speed.stamp)

    # ------------------------------------------------------------- evaluation
    def _set_condition(self, key, problem):
        """Set health ``key`` from ``problem`` (``(condition, text)``) or clear it; True if OK."""
        if problem is None:
            self.health.clear(key)
            return True
        condition, text = problem
        self.health.set(key, policy.level_of(condition), text)
        return False

    def _input_problem(self, name, now_ns):
        """Return ``(condition, text)`` for input ``name`` if it gives no output, else None."""
        entry = self.inputs[name]
        age_s = 0.0 if entry.received_ns is None else (now_ns - entry.received_ns) * 1e-9
        return policy.check_input(name, entry.value, age_s, self._config.stale_timeout,
                                  self.topics[name], self._input_kind(name), entry.malformed)

    def _check_input(self, name, now_ns):
        """Return the input's value, or None after setting its ERROR/WARN condition."""
        if self._set_condition(name, self._input_problem(name, now_ns)):
            return self.inputs[name].value
        return None

    def _pressure(self, now_ns):
        """Return (pressure [Pa] or None, extra flags): the topic's while fresh, else fallback."""
        entry = self.inputs['inflation_pressure']
        age_s = 0.0 if entry.received_ns is None else (now_ns - entry.received_ns) * 1e-9
        pressure, condition, text, extra = policy.check_pressure(
            entry.value, age_s, self._config.stale_timeout, self.topics['inflation_pressure'],
            self.tables.fallback_pressure_Pa, entry.malformed)
        self._set_condition('inflation_pressure', None if condition is None else (condition,
                                                                                  text))
        return pressure, extra

    def evaluate(self, now_ns, speed_problem=None):
        """
        Look the latest inputs up; return ``(values, flags, extra_flags)`` or None for no output.

        ``values`` and ``flags`` are the lookup's (``TireTable.lookup_values``: one float per
        name of the table's ``value_fields``); ``extra_flags`` are the inputs' own (a stale
        pressure, a load beyond the table). Every condition an input can raise is set or
        cleared here, at each evaluation, so the status after an input depends on that input
        alone, as ``tire-shell process`` computes it (``output_policy``). ``speed_problem`` is
        a wheel-speed condition found before the value could be read (a JointState without
        the wheel joint).
        """
        health = self.health
        conditions = health.conditions
        speed, vertical_slot, pressure_slot = self._slots
        omega, vertical, pressure = speed.value, vertical_slot.value, pressure_slot.value
        timeout_s = self._config.stale_timeout
        # The common case, decided in one expression: every input gives an output and none of
        # their conditions is set. output_policy's checks would then return no condition for
        # each (check_input: a value, not malformed, finite, not stale, not negative;
        # check_pressure: no message yet, or a fresh, finite one > 0, not malformed), so the
        # full path below would only clear conditions that are not set. A slot with a value
        # has its receipt time (InputSlot). Anything else takes the full path, which asks
        # output_policy.
        if (speed_problem is None and omega is not None and vertical is not None
                and speed.malformed is None and vertical_slot.malformed is None
                and pressure_slot.malformed is None
                and math.isfinite(omega) and math.isfinite(vertical) and vertical >= 0.0
                and (now_ns - speed.received_ns) * 1e-9 <= timeout_s
                and (now_ns - vertical_slot.received_ns) * 1e-9 <= timeout_s
                and (pressure is None or (
                    (now_ns - pressure_slot.received_ns) * 1e-9 <= timeout_s
                    and math.isfinite(pressure) and pressure > 0.0))
                and 'wheel_speed' not in conditions and self.vertical not in conditions
                and 'inflation_pressure' not in conditions):
            if pressure is None:
                pressure = self.tables.fallback_pressure_Pa
            extra = 0
        else:
            if speed_problem is None:
                omega = self._check_input('wheel_speed', now_ns)
            else:
                self._set_condition('wheel_speed', speed_problem)
                omega = None
            vertical = self._check_input(self.vertical, now_ns)
            pressure, extra = self._pressure(now_ns)
            if omega is None or vertical is None or pressure is None:
                # No estimate: the estimate's conditions describe none.
                health.clear('table_range')
                health.clear('model')
                return None
        table = self.tables.table
        if self.vertical == 'wheel_load':
            deflection, inverse_flags = policy.load_deflection(table, vertical, omega, pressure)
            deflection = float(deflection)
            extra |= int(inverse_flags)
        else:
            deflection = vertical
        values, lookup_flags = table.lookup_values(omega, deflection, pressure)
        flags = lookup_flags | extra
        outputs = self.outputs
        if outputs.fields is not table.value_fields:
            outputs.use_fields(table.value_fields)
        bad = outputs.missing_fields(values)
        if bad:
            health.clear('table_range')
            health.set('model', policy.level_of('no_solution'), policy.no_solution_text(
                omega, deflection, pressure, bad, flags))
            return None
        if (not flags & _CONDITION_FLAGS and 'table_range' not in conditions
                and 'model' not in conditions):
            # Nothing to set, nothing set: the two checks below would change nothing.
            return values, lookup_flags, extra
        if flags & _OUT_OF_TABLE:
            if self._range_text[0] is not table:
                self._range_text = (table, policy.out_of_table_text(table))
            health.set('table_range', policy.level_of('out_of_table'), self._range_text[1])
        else:
            health.clear('table_range')
        if flags & _MODEL_WARN_FLAGS:
            health.set('model', policy.level_of('model_flags'),
                       policy.model_flags_text(flags & _MODEL_WARN_FLAGS))
        else:
            health.clear('model')
        return values, lookup_flags, extra

    def _evaluate_and_publish(self, now_ns, stamp, speed_problem=None):
        """Evaluate; publish (and record) the outputs; ``stamp`` (sec, nanosec) or None."""
        evaluated = self.evaluate(now_ns, speed_problem)
        if evaluated is None:
            self.rejected += 1
            self.publish_diagnostics()
            return
        values, flags, extra = evaluated
        # The node clock's time at the input's arrival, as rclpy's Time.to_msg() splits it.
        sec, nanosec = stamp if stamp is not None else divmod(now_ns, 1_000_000_000)
        outputs = self.outputs
        outputs.fill_wrench(values, flags, sec, nanosec)
        wrench_cdr = outputs.wrench
        # An output nobody subscribes to is not filled (counts refresh at 10 Hz); each one is
        # serialized once, and the same bytes are published and recorded.
        wrench, patch, state = self._subscribed
        recorder = self.recorder
        if patch or state or recorder is not None:
            outputs.fill_arrays(values, flags | extra)
            patch_cdr, state_cdr = outputs.patch_edges, outputs.tire_state
        if wrench:
            self.wrench_pub.publish(wrench_cdr)
        if patch:
            self.patch_pub.publish(patch_cdr)
        if state:
            self.state_pub.publish(state_cdr)
        self.published += 1
        self.last_result = (outputs.fields, values, flags)
        if recorder is not None:
            topics = self.topics
            self._record(topics['tire_wrench'], _WRENCH_TYPE, wrench_cdr, now_ns)
            self._record(topics['patch_edges'], _MULTIARRAY_TYPE, patch_cdr, now_ns)
            self._record(topics['tire_state'], _MULTIARRAY_TYPE, state_cdr, now_ns)
        if self.health.version != self._checked_version:
            self.publish_diagnostics()  # (which returns at once when nothing changed)

    # ------------------------------------------------------------ diagnostics
    def report_exception(self, role, exc):
        """Turn an unexpected exception in callback ``role`` into an ERROR diagnostic."""
        self.health.set('internal', policy.level_of('internal'),
                        f'unexpected {type(exc).__name__} in {role}: {exc} '
                        '(a bug: please report it with the input that caused it)')
        self.get_logger().error(f'{role}: {type(exc).__name__}: {exc}',
                                throttle_duration_sec=5.0)
        try:
            self.publish_diagnostics()
        except Exception:  # never raise out of the error path
            pass

    def publish_diagnostics(self, force=False):
        """Publish /diagnostics if the status changed (at most every 0.1 s) or ``force``."""
        version = self.health.version
        if not force and version == self._checked_version:
            return  # no condition changed since the status was last looked at
        level, message = self.health.summary()
        now_wall = time.monotonic()
        changed = (level, message) != self._last_status
        if not force:
            if not changed:
                self._checked_version = version
                return
            if now_wall - self._last_status_wall < _MIN_CHANGE_INTERVAL_S:
                return  # too soon: looked at again on the next call or by the timer
        self._checked_version = version
        self._last_status = (level, message)
        self._last_status_wall = now_wall
        self.diagnostics_pub.publish(diagnostics.status_array(
            self.get_clock().now().to_msg(), self.status_name, self.table.tire.name, level,
            message, diagnostics.key_values(self._config, self.table, self.inputs, self.published,
                                            self.rejected, self.last_result, self.recorder)))

    @guarded('diagnostics')
    def on_diagnostics_timer(self):
        """Publish /diagnostics every diagnostics_period, and pending state changes sooner."""
        now_ns = self._now_ns()
        self._subscribed = tuple(pub.get_subscription_count() > 0 for pub in (
            self.wrench_pub, self.patch_pub, self.state_pub))
        # Staleness shows even when no wheel-speed message arrives to trigger an evaluation.
        for name in ('wheel_speed', self.vertical):
            entry = self.inputs[name]
            if (entry.value is not None
                    and entry.age_s(now_ns) > self._config.stale_timeout):
                self._check_input(name, now_ns)
        now_wall = time.monotonic()
        if now_wall - self._last_periodic_wall >= self._config.diagnostics_period:
            self._last_periodic_wall = now_wall
            self.publish_diagnostics(force=True)
        else:
            self.publish_diagnostics()

    # --------------------------------------------------------------- shutdown
    def destroy_node(self):
        """Finish the recording (if any), then destroy the node."""
        if getattr(self, 'recorder', None) is not None:
            self._stop_recording()
        return super().destroy_node()


def main(args=None):
    """Entry point of the ``tire_shell_node`` console script (``--ros-args`` welcome)."""
    return run_nodes(lambda nodes: nodes.append(TireShellNode()), args, label=NODE_NAME)


if __name__ == '__main__':
    sys.exit(main())
