"""
The parameters of ``tire_shell_node``: one table of specs, declared, read and validated here.

Each spec gives the name, the typed default, the description ``ros2 param describe`` shows, a
range (enforced by rclpy through the descriptor) or a set of choices (enforced by
:func:`validate`), and whether the value can change while the node runs. Read-only parameters
shape the ROS graph (QoS, input mode, executor) and are fixed at start-up.
"""

import dataclasses
import pathlib
from typing import Any, Iterable, Optional, Union

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.node import Node

from tire_shell_ros.model import LossLawError
from tire_shell_ros.model.loss_registry import law_class
from tire_shell_ros.quoting import quote, shorten
from tire_shell_ros.tire_file import resolve_tire_path, TireFileError


@dataclasses.dataclass(frozen=True)
class Spec:
    """One node parameter: name, typed default, description, range or choices."""

    name: str
    default: Union[str, float, int, bool]
    description: str
    low: Optional[float] = None
    high: Optional[float] = None
    choices: tuple[str, ...] = ()
    read_only: bool = False
    max_length: Optional[int] = None     # strings: at most this many characters

    def __post_init__(self) -> None:
        if isinstance(self.default, str) and not self.choices and self.max_length is None:
            raise ValueError(f'string parameter {self.name} needs a max_length')

    def descriptor(self) -> ParameterDescriptor:
        """Return the ``ParameterDescriptor`` rclpy enforces and ``ros2 param`` shows."""
        text = self.description
        if self.choices:
            text += ' One of: ' + ', '.join(self.choices) + '.'
        kwargs: dict[str, Any] = {'description': text, 'read_only': self.read_only}
        if self.max_length is not None:
            kwargs['additional_constraints'] = f'at most {self.max_length} characters'
        if self.low is not None and self.high is not None and isinstance(self.default, float):
            kwargs['floating_point_range'] = [
                FloatingPointRange(from_value=float(self.low), to_value=float(self.high))]
        elif self.low is not None and self.high is not None and isinstance(self.default, int):
            kwargs['integer_range'] = [
                IntegerRange(from_value=int(self.low), to_value=int(self.high), step=1)]
        return ParameterDescriptor(**kwargs)


# Longest accepted path and name parameters [characters]: Linux's PATH_MAX, and a name far
# longer than any frame, joint or topic name in use (a 1 MB frame_id went into every wrench).
PATH_MAX = 4096
NAME_MAX = 256

SPECS = (
    Spec('tire', 'bias_ply_7.50x14',
         'Tire: a shipped name (bias_ply_7.50x14, belted_7.50x14) or a tire YAML path.',
         max_length=PATH_MAX),
    Spec('table_path', '',
         'Lookup table file (.npz from tire-shell build-table); empty: build and cache the '
         "default table of `tire` and `loss_law`. A table file's own tire is used.",
         max_length=PATH_MAX),
    Spec('loss_law', '',
         "Damping law of the shell model: empty, the tire file's loss.law (viscous if it names "
         'none); else a registered law, viscous, structural, combined or an installed '
         "plug-in's name (docs/loss_laws.md). With table_path, the file's law must be it.",
         max_length=NAME_MAX),
    Spec('inflation_pressure', 0.0,
         'Inflation pressure p0 [Pa], used while no fresh inflation_pressure message is there; '
         "0: the tire file's own (output_policy.fallback_pressure_Pa).",
         low=0.0, high=2.0e6),
    Spec('frame_id', 'wheel',
         'frame_id of tire_wrench: the wheel frame at the axle (REP 103: x forward, z up).',
         max_length=NAME_MAX),
    Spec('publish_mode', 'on_input',
         'on_input: publish on every wheel-speed message; rate: publish at publish_rate.',
         choices=('on_input', 'rate')),
    Spec('publish_rate', 100.0, 'Output rate in publish_mode rate [Hz].', low=0.1, high=10000.0),
    Spec('stale_timeout', 0.5,
         'An input older than this [s] (node clock) is stale: no output until it is fresh.',
         low=0.001, high=3600.0),
    # 1000: a second of 1 kHz input survives a stall without a drop (stalls of ~100 ms from other
    # work happen on a shared 2-core machine); the queue only fills while the node is behind.
    Spec('qos_depth', 1000, 'History depth of every input and output topic.', low=1,
         high=10000, read_only=True),
    Spec('qos_reliability', 'reliable',
         'Reliability of the inputs and outputs; best_effort inputs accept every publisher.',
         choices=('reliable', 'best_effort'), read_only=True),
    Spec('record', False, 'Record inputs and outputs to an MCAP bag at record_path.'),
    Spec('record_path', '',
         'Bag folder; empty: tire_shell_<namespace>_<UTC time> in the working directory. An '
         'existing folder is never overwritten: a _<UTC time> suffix is added.',
         max_length=PATH_MAX),
    Spec('wheel_speed_source', 'topic',
         'topic: std_msgs/Float64 on wheel_speed; joint_state: the velocity of wheel_joint in '
         'sensor_msgs/JointState on joint_state_topic (its header stamp goes to the outputs).',
         choices=('topic', 'joint_state'), read_only=True),
    Spec('vertical_input', 'deflection',
         'deflection: the tire deflection H [m] on deflection (std_msgs/Float64); load: the '
         'vertical load [N] on wheel_load, and the deflection that carries it at (Ω, p0) is '
         "solved (the report's steady-state load conditions; tire_state.deflection_m is it).",
         choices=('deflection', 'load'), read_only=True),
    Spec('joint_state_topic', 'joint_states',
         'JointState topic in wheel_speed_source joint_state (relative, or /joint_states).',
         read_only=True, max_length=NAME_MAX),
    Spec('wheel_joint', '', "Name of this wheel's joint in the JointState messages.",
         max_length=NAME_MAX),
    Spec('executor', 'single_threaded',
         'Executor main() spins the node with: single_threaded (rclpy default) or events '
         '(rclpy.experimental.EventsExecutor).',
         choices=('single_threaded', 'events'), read_only=True),
    Spec('table_load_timeout', 120.0,
         'A table reload still running after this [s] is given up (ERROR): the previous table '
         'keeps serving. A cache miss builds the default table (0.3 s viscous, 2-3 s '
         'structural on 2 cores).', low=1.0, high=3600.0),
    Spec('diagnostics_period', 1.0, 'Period of the /diagnostics status [s] (steady clock).',
         low=0.05, high=60.0, read_only=True),
)

SPEC_BY_NAME = {spec.name: spec for spec in SPECS}


@dataclasses.dataclass
class Config:
    """The node's parameter values, typed (one attribute per ``SPECS`` name)."""

    tire: str
    table_path: str
    loss_law: str
    inflation_pressure: float
    frame_id: str
    publish_mode: str
    publish_rate: float
    stale_timeout: float
    qos_depth: int
    qos_reliability: str
    record: bool
    record_path: str
    wheel_speed_source: str
    vertical_input: str
    joint_state_topic: str
    wheel_joint: str
    executor: str
    table_load_timeout: float
    diagnostics_period: float

    def replaced(self, changes: dict[str, Any]) -> 'Config':
        """Return a copy with ``changes`` (name -> value) applied."""
        return dataclasses.replace(self, **changes)


def declare(node: Node) -> Config:
    """
    Declare every parameter with its descriptor and return the typed ``Config``.

    The on-set callback must be registered before this, so values from a parameter file pass
    :func:`validate` too. Raises rclpy's ``InvalidParameterValueException`` or
    ``InvalidParameterTypeException`` for a bad start-up value (main reports it cleanly).
    """
    values = {spec.name: node.declare_parameter(spec.name, spec.default,
                                                spec.descriptor()).value
              for spec in SPECS}
    return Config(**values)


def _check_choice(spec: Spec, value: Any) -> Optional[str]:
    if spec.choices and value not in spec.choices:
        return f'{spec.name} must be one of {", ".join(spec.choices)}; got {quote(value)}'
    return None


def _check_value(name: str, value: Any) -> Optional[str]:
    """Return why ``value`` is not acceptable for parameter ``name``, or None."""
    spec = SPEC_BY_NAME[name]
    if spec.max_length is not None and len(value) > spec.max_length:
        return (f'{name} is {len(value)} characters long, the limit is {spec.max_length}: '
                f'{quote(value)}')
    reason = _check_choice(spec, value)
    if reason:
        return reason
    if name == 'tire':
        try:
            resolve_tire_path(value)
        except TireFileError as exc:
            return f'tire: {shorten(str(exc))}'
        except OSError as exc:
            return f'tire: cannot use {quote(value)}: {exc.strerror}'
    elif name == 'table_path' and value:
        try:
            found = pathlib.Path(value).expanduser().is_file()
        except OSError as exc:
            return f'table_path: cannot use {quote(value)}: {exc.strerror}'
        if not found:
            return f'table_path: no table file at {quote(value)} (empty builds the default table)'
    elif name == 'loss_law' and value:
        try:
            law_class(value)
        except LossLawError as exc:
            return f'loss_law: {shorten(str(exc))}'
    elif name == 'inflation_pressure' and not value >= 0.0:
        return f"inflation_pressure must be >= 0 Pa (0: the tire file's own); got {value!r}"
    elif name == 'frame_id' and not value.strip():
        return 'frame_id must not be empty'
    return None


def validate(parameters: Iterable[Any], current: Optional[Config] = None) -> SetParametersResult:
    """
    Judge a batch of parameter changes (only this node's own names).

    Parameters
    ----------
    parameters : list of rclpy.parameter.Parameter
        The proposed values.
    current : Config, optional
        The values in force; checks across parameters (joint_state mode needs a wheel_joint)
        use these for names not in the batch.

    Returns
    -------
    SetParametersResult
        ``successful=False`` with a reason naming the parameter; rclpy then keeps the old
        values.

    """
    proposed = {p.name: p.value for p in parameters if p.name in SPEC_BY_NAME}
    for name, value in proposed.items():
        reason = _check_value(name, value)
        if reason:
            return SetParametersResult(successful=False, reason=reason)
    merged = dataclasses.asdict(current) if current is not None else {}
    merged.update(proposed)
    if (merged.get('wheel_speed_source') == 'joint_state' and 'wheel_joint' in merged
            and not merged['wheel_joint']):
        return SetParametersResult(
            successful=False,
            reason='wheel_speed_source joint_state needs wheel_joint: the joint name to read')
    return SetParametersResult(successful=True)


def unknown_overrides(node: Node) -> list[str]:
    """Return parameter-file names for this node that no spec (nor rclpy) declares."""
    known = set(SPEC_BY_NAME) | {'use_sim_time', 'start_type_description_service'}
    return sorted(name for name in getattr(node, '_parameter_overrides', {})
                  if name not in known and not name.startswith('qos_overrides.'))
