"""
The settings of a simulator run: one table of specs, for ``tire-shell sim`` and ``tire_shell_sim``.

The CLI's options and the ROS node's parameters are the same names with the same defaults,
ranges and choices (``SPECS``, the node layer's ``Spec``); ``check`` is the one judge of a set
of values, so the two front ends refuse the same things with the same words.
"""

import dataclasses
import math
from typing import Any

from tire_shell_ros.node.parameters import NAME_MAX, PATH_MAX, Spec
from tire_shell_ros.quoting import quote
from tire_shell_ros.sim.scenarios import SCENARIOS

COUPLINGS = ('force', 'estimate')
LOSS_LAWS = ('viscous', 'structural')

SPECS = (
    Spec('scenario', 'settle', 'What to simulate.', choices=SCENARIOS, read_only=True),
    Spec('duration', 5.0, 'Simulated time to run [s].', low=0.001, high=86400.0,
         read_only=True),
    Spec('coupling', 'force',
         'force: the tire nodes carry the car (deflection in, load and drag out); estimate: '
         "MuJoCo's contact carries it, its normal force goes to the nodes as wheel_load, their "
         'drag acts.', choices=COUPLINGS, read_only=True),
    Spec('vehicle', 'sedan_7.50x14', 'Vehicle: a shipped name or a vehicle YAML path.',
         max_length=PATH_MAX, read_only=True),
    Spec('step_rate', 1000.0, 'Simulation steps per simulated second [Hz].', low=10.0,
         high=10000.0, read_only=True),
    Spec('speed_kmh', -1.0,
         "Start speed [km/h]; -1: the scenario's (settle 0, coastdown 120, drive 80).",
         low=-1.0, high=500.0, read_only=True),
    Spec('wrench_timeout', 0.5,
         'Wall time a step waits for every wheel [s]; a wheel later than that is missed '
         '(WARN, its last wrench held).', low=0.001, high=60.0, read_only=True),
    Spec('startup_timeout', 60.0, 'Wall time to wait for the wheels and recorder to start [s].',
         low=1.0, high=3600.0, read_only=True),
    Spec('record', '', 'Bag folder to record every topic into (empty: no recording).',
         max_length=PATH_MAX, read_only=True),
    Spec('loss_law', 'viscous', "Damping law of the wheels' shell model.", choices=LOSS_LAWS,
         read_only=True),
    Spec('params_file', '',
         "The wheels' parameters file (empty: the installed config/params.yaml).",
         max_length=PATH_MAX, read_only=True),
    Spec('start_wheels', True,
         'Start the wheels (tire_shell_wheels, as the launch file does); false: use wheels '
         'already running with use_sim_time and the joint_state wheel speed.', read_only=True),
    Spec('respawn', True, 'Start the wheels process again if it exits during the run.',
         read_only=True),
    Spec('audit_inputs', False,
         "Check every wrench against the lookup table at the step's own inputs, counting the "
         'answers computed from an earlier step (lagged_inputs).', read_only=True),
    Spec('trace', '', 'CSV file of every step (time, speed, per wheel H, Omega, force).',
         max_length=PATH_MAX, read_only=True),
    Spec('summary_path', '', 'JSON file the summary is written to (empty: none).',
         max_length=PATH_MAX, read_only=True),
    Spec('node_name', 'tire_shell_sim', "The simulator's node name.", max_length=NAME_MAX,
         read_only=True),
)

SPEC_BY_NAME = {spec.name: spec for spec in SPECS}


@dataclasses.dataclass(frozen=True)
class SimOptions:
    """The values of one run (one attribute per ``SPECS`` name)."""

    scenario: str = 'settle'
    duration: float = 5.0
    coupling: str = 'force'
    vehicle: str = 'sedan_7.50x14'
    step_rate: float = 1000.0
    speed_kmh: float = -1.0
    wrench_timeout: float = 0.5
    startup_timeout: float = 60.0
    record: str = ''
    loss_law: str = 'viscous'
    params_file: str = ''
    start_wheels: bool = True
    respawn: bool = True
    audit_inputs: bool = False
    trace: str = ''
    summary_path: str = ''
    node_name: str = 'tire_shell_sim'

    @property
    def start_speed_kmh(self):
        """The start speed asked for [km/h], or None for the scenario's default."""
        return None if self.speed_kmh < 0.0 else self.speed_kmh


def check_value(name: str, value: Any) -> str:
    """Return why ``value`` is not acceptable for setting ``name`` ('' if it is)."""
    spec = SPEC_BY_NAME[name]
    if isinstance(spec.default, bool):
        return '' if isinstance(value, bool) else f'{name} must be true or false'
    if isinstance(spec.default, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return f'{name} must be a number; got {quote(value)}'
        if not math.isfinite(value) or not spec.low <= value <= spec.high:
            return f'{name} must be between {spec.low:g} and {spec.high:g}; got {value!r}'
        if name == 'speed_kmh' and -1.0 < value < 0.0:
            return "speed_kmh must be >= 0, or -1 for the scenario's"
        return ''
    if not isinstance(value, str):
        return f'{name} must be a text; got {quote(value)}'
    if spec.choices and value not in spec.choices:
        return f'{name} must be one of {", ".join(spec.choices)}; got {quote(value)}'
    if spec.max_length is not None and len(value) > spec.max_length:
        return f'{name} is {len(value)} characters long, the limit is {spec.max_length}'
    if name in ('vehicle', 'node_name') and not value.strip():
        return f'{name} must not be empty'
    return ''


def check(options: SimOptions) -> SimOptions:
    """
    Return ``options`` if every value is acceptable; ValueError with the first reason if not.

    Also refuses what no single value shows: a run of fewer than one step.
    """
    for field in dataclasses.fields(options):
        reason = check_value(field.name, getattr(options, field.name))
        if reason:
            raise ValueError(reason)
    if options.duration * options.step_rate < 1.0:
        raise ValueError(f'duration {options.duration:g} s is shorter than one step at '
                         f'{options.step_rate:g} Hz')
    return options
