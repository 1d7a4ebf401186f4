"""
The output policy of ``tire_shell_node`` and ``tire-shell process``: one place decides it.

Both the live node and offline processing ask this module, and nothing else decides:

- what each condition of the README's bad-input table means: its level and whether the input
  still gives an output (``CONDITIONS``);
- which model flags of a published estimate make its status WARN (``WARN_FLAGS``);
- the inflation pressure used while no pressure topic is fresh: the parameter or option if it
  is set (> 0), else the tire file's own (``fallback_pressure_Pa``);
- the name of a wheel's status in ``/diagnostics`` (``status_name``);
- the texts a status carries.

Rule: **ERROR means the outputs stopped; WARN means outputs continue but carry a flag** (or
have not started: no message yet). A published estimate is therefore never ERROR, with one
exception: a table that was asked for and cannot be loaded, while the previous one serves.

The checks come twice, scalar for the node's per-message path and vectorized for ``process``'s
one-pass bags; both read their levels from ``CONDITIONS`` and ``test/test_output_parity.py``
feeds one input sequence through both and compares outputs, levels and status names.
"""

import dataclasses
import functools
import math
from typing import Any, Optional, Sequence

import numpy as np

from tire_shell_ros.model.flags import Flag, flag_names
from tire_shell_ros.model.tire import Tire

# Levels as ints, as in diagnostic_msgs/DiagnosticStatus.
OK = 0
WARN = 1
ERROR = 2
LEVEL_NAMES = {OK: 'OK', WARN: 'WARN', ERROR: 'ERROR'}

NODE_NAME = 'tire_shell_node'


@dataclasses.dataclass(frozen=True)
class Condition:
    """One row of the README's bad-input table."""

    name: str
    level: int
    published: bool   # whether the input still gives an output
    row: str          # the condition as the README's table words it


CONDITIONS = {c.name: c for c in (
    Condition('waiting', WARN, False, 'no message yet on `wheel_speed` / `deflection`'),
    Condition('not_finite', ERROR, False, 'NaN/Inf wheel speed, deflection or load'),
    Condition('negative_deflection', ERROR, False,
              'negative deflection (wheel off the ground or sign reversed)'),
    Condition('negative_load', ERROR, False, 'negative `wheel_load` (`vertical_input: load`)'),
    Condition('stale', ERROR, False, '`wheel_speed`/`deflection` older than `stale_timeout`'),
    Condition('joint_missing', ERROR, False, 'JointState without `wheel_joint`'),
    Condition('malformed_input', ERROR, False,
              'malformed message (truncated, wrong CDR header, lengths past its end)'),
    Condition('pressure_invalid', ERROR, False,
              '`inflation_pressure` message NaN/Inf or <= 0 Pa'),
    Condition('out_of_table', WARN, True,
              'speed, deflection, load or pressure outside the table'),
    Condition('pressure_stale', WARN, True, '`inflation_pressure` topic gone stale'),
    Condition('model_flags', WARN, True,
              'model flags (near/past critical speed, no contact, weak decay...)'),
    Condition('no_solution', ERROR, False, 'point without a finite load/drag/moment/edge'),
    Condition('recording_failed', WARN, True, 'recording failed (disk full, `BagError`)'),
    Condition('table_loading', WARN, True,
              'a new `tire`/`loss_law`/`table_path` is loading (the previous table serves)'),
    # The one ERROR with outputs: they come from a table other than the one asked for.
    Condition('table_reload_failed', ERROR, True,
              'the table asked for cannot be loaded (the previous table serves)'),
    Condition('internal', ERROR, False, 'an unexpected exception in any callback'),
)}

# Model flags that make a published estimate's status WARN. REVERSED_ROTATION (a wheel rolling
# backwards, solved as |Ω| with mirrored signs) and OVERDAMPED_WAVE (Eq. 39 gives no
# oscillation, b reported 0) describe the point; they do not ask for care.
# LOSS_LAW_FAILED (a plug-in loss law failed at a table node: NaN there) asks for care.
MODEL_WARN_FLAGS = (Flag.NO_CONTACT | Flag.PAST_CRITICAL_SPEED | Flag.NEAR_CRITICAL_SPEED
                    | Flag.WEAK_WAVE_DECAY | Flag.SHELL_UNSTABLE | Flag.EDGE_NOT_FOUND
                    | Flag.LOSS_LAW_FAILED)
# Every flag of a published estimate that makes its status WARN (each with its condition).
WARN_FLAGS = MODEL_WARN_FLAGS | Flag.OUT_OF_TABLE | Flag.STALE_INPUT


def level_of(name: str) -> int:
    """Return the level of condition ``name``."""
    return CONDITIONS[name].level


def node_fqn(namespace: str, node_name: str = NODE_NAME) -> str:
    """Return the fully qualified name of a node in ``namespace`` (``/fl/tire_shell_node``)."""
    namespace = '/' + namespace.strip('/') if namespace.strip('/') else ''
    return f'{namespace}/{node_name}'


def status_name(fqn: str) -> str:
    """Return the ``/diagnostics`` status name of the node ``fqn``, live and offline alike."""
    return f'{NODE_NAME}: {fqn}'


def fallback_pressure_Pa(setting_Pa: float, tire: Tire) -> float:
    """
    Return the inflation pressure used while no pressure message is fresh [Pa].

    Parameters
    ----------
    setting_Pa : float
        The node's ``inflation_pressure`` parameter or ``process --pressure``; 0 (or NaN) means
        "not set".
    tire : model.Tire
        The table's tire: its own ``inflation_pressure_Pa`` is the default.

    """
    if math.isfinite(setting_Pa) and setting_Pa > 0.0:
        return float(setting_Pa)
    return float(tire.inflation_pressure_Pa)


# ------------------------------------------------------------------------------ texts
def waiting_text(topic: str, kind: str) -> str:
    """Text of condition ``waiting``: no message on ``topic`` (of ROS type ``kind``) yet."""
    return f'no message on {topic} yet: publish {kind} there (or remap the topic)'


def not_finite_text(topic: str, value: float) -> str:
    """Text of condition ``not_finite`` for ``topic``'s ``value``."""
    return f'{topic} is {value}: no output until a finite value arrives; fix its publisher'


def stale_text(topic: str, stale_timeout_s: float) -> str:
    """Text of condition ``stale`` (no age in it: a changing text would re-publish)."""
    return (f'{topic} is stale (older than stale_timeout {stale_timeout_s:g} s): no output '
            'until it is fresh; check its publisher or raise stale_timeout')


def negative_deflection_text(topic: str, value: float) -> str:
    """Text of condition ``negative_deflection``."""
    return (f'{topic} is {value:.6g} m < 0 (wheel off the ground or sign reversed): no '
            'output; publish compression as H >= 0')


def negative_load_text(topic: str, value: float) -> str:
    """Text of condition ``negative_load``."""
    return (f'{topic} is {value:.6g} N < 0 (a tire only pushes): no output; publish the '
            'vertical load as N >= 0')


def pressure_invalid_text(topic: str, value: float) -> str:
    """Text of condition ``pressure_invalid`` (also a NaN/Inf pressure)."""
    return (f'{topic} is {value!r} Pa: no output until a finite pressure > 0 arrives; fix its '
            'publisher')


def pressure_stale_text(topic: str, fallback_Pa: float) -> str:
    """Text of condition ``pressure_stale``."""
    return (f'{topic} is stale (older than stale_timeout): using inflation pressure '
            f"{fallback_Pa:g} Pa (parameter, or the tire file's), outputs flagged stale_input")


def malformed_text(kind: str, topic: str, detail: str) -> str:
    """Text of condition ``malformed_input``: a ``kind`` message on ``topic`` that is not one."""
    return (f'malformed {kind} on {topic}: {detail}; no output until a well-formed message '
            'arrives (the sender is at fault)')


def joint_missing_text(joint: str, topic: str, names: Sequence[str]) -> str:
    """Text of condition ``joint_missing``: ``names`` are the joints the message has."""
    return (f'joint {joint!r} has no velocity in {topic} (joints: '
            f'{", ".join(names[:8]) or "none"}): set wheel_joint to one of them')


def no_solution_text(omega: float, deflection: float, pressure: float,
                     missing: Sequence[str], flags: int) -> str:
    """Text of condition ``no_solution``: ``missing`` names the non-finite required fields."""
    return (f'no finite solution at Ω {omega:g} rad/s, H {deflection:g} m, p0 {pressure:g} Pa '
            f'({", ".join(missing)} undefined; flags: {", ".join(flag_names(flags)) or "none"})'
            ': no output')


def out_of_table_text(table: Any) -> str:
    """Text of condition ``out_of_table``: the table's ranges."""
    low_o, high_o = table.omega_range
    low_h, high_h = table.deflection_range
    low_p, high_p = table.pressure_range
    return ('input outside the table, clamped (flag out_of_table): table '
            f'covers Ω {low_o:g}..{high_o:g} rad/s, H {low_h:g}..{high_h:g} m, '
            f'p0 {low_p:g}..{high_p:g} Pa; build a wider table '
            '(tire-shell build-table) if this is normal operation')


@functools.lru_cache(maxsize=64)
def model_flags_text(flags: int) -> str:
    """Text of condition ``model_flags`` for the WARN flags ``flags`` (built once each)."""
    return ('model flags: ' + ', '.join(flag_names(flags))
            + ' (estimate published; see the flags field of tire_state)')


def load_deflection(table: Any, load_N: Any, omega_rad_s: Any, pressure_Pa: Any,
                    ) -> tuple[np.ndarray, np.ndarray]:
    """
    Return the deflection [m] that carries ``load_N`` [N], and the flags to add to the output.

    ``vertical_input: load``, the report's steady-state load conditions, by the table's inverse
    (``TireTable.deflection_for_load``); scalars or arrays. Zero load is no contact: H = 0, a
    zero wrench. A load beyond what the table's largest deflection carries, or below the
    smallest a patch carries (the viscous law's jump at the contact onset), is clamped to that
    deflection and flagged OUT_OF_TABLE. Negative and non-finite loads never get here
    (``check_input``).
    """
    deflection, flags = table.deflection_for_load(load_N, omega_rad_s, pressure_Pa,
                                                  return_flags=True)
    zero = np.asarray(load_N) == 0.0
    return (np.where(zero, 0.0, deflection),
            np.where(zero, 0, np.asarray(flags) & int(Flag.OUT_OF_TABLE)))


# ------------------------------------------------------------------- scalar checks (node)
def check_input(name: str, value: Optional[float], age_s: float, stale_timeout_s: float,
                topic: str, kind: str = 'std_msgs/Float64',
                malformed: Optional[str] = None) -> Optional[tuple[str, str]]:
    """
    Return ``(condition, text)`` for a wheel speed or deflection that gives no output, or None.

    Parameters
    ----------
    name : str
        ``wheel_speed`` [rad/s], ``deflection`` [m] or ``wheel_load`` [N] (the last two must
        be >= 0).
    value : float or None
        The latest message's value; None before the first one.
    age_s, stale_timeout_s : float
        Its age on the node clock and the ``stale_timeout`` parameter [s].
    topic, kind : str
        The resolved topic and its ROS type, for the texts.
    malformed : str, optional
        The ``malformed_input`` text when the latest message could not be read (``value`` is
        then the last good one, not used).

    """
    if value is None and malformed is None:
        return 'waiting', waiting_text(topic, kind)
    if malformed is not None:
        return 'malformed_input', malformed
    assert value is not None
    if not math.isfinite(value):
        return 'not_finite', not_finite_text(topic, value)
    if age_s > stale_timeout_s:
        return 'stale', stale_text(topic, stale_timeout_s)
    if name == 'deflection' and value < 0.0:
        return 'negative_deflection', negative_deflection_text(topic, value)
    if name == 'wheel_load' and value < 0.0:
        return 'negative_load', negative_load_text(topic, value)
    return None


def check_pressure(value: Optional[float], age_s: float, stale_timeout_s: float, topic: str,
                   fallback_Pa: float, malformed: Optional[str] = None,
                   ) -> tuple[Optional[float], Optional[str], str, int]:
    """
    Return ``(pressure [Pa] or None, condition or None, text, extra flags)``.

    No message yet: the fallback, no condition. A stale message: the fallback, flagged
    STALE_INPUT (WARN). A fresh message that is not finite and > 0, or (``malformed``, its
    text) could not be read: no output (ERROR).
    """
    if value is None and malformed is None:
        return fallback_Pa, None, '', 0
    if age_s > stale_timeout_s:
        return (fallback_Pa, 'pressure_stale', pressure_stale_text(topic, fallback_Pa),
                int(Flag.STALE_INPUT))
    if malformed is not None:
        return None, 'malformed_input', malformed, 0
    assert value is not None
    if not (math.isfinite(value) and value > 0.0):
        return None, 'pressure_invalid', pressure_invalid_text(topic, value), 0
    return value, None, '', 0


# -------------------------------------------------------------- vectorized checks (process)
def series_conditions(omega: np.ndarray, deflection: np.ndarray, has_deflection: np.ndarray,
                      deflection_stale: np.ndarray, pressure_fresh: np.ndarray,
                      pressure_stale: np.ndarray, pressure_topic_Pa: np.ndarray,
                      solved: np.ndarray, flags: np.ndarray,
                      has_joint: Optional[np.ndarray] = None,
                      speed_malformed: Optional[np.ndarray] = None,
                      deflection_malformed: Optional[np.ndarray] = None,
                      pressure_malformed: Optional[np.ndarray] = None,
                      vertical: str = 'deflection') -> dict[str, np.ndarray]:
    """
    Check every wheel-speed message of a recorded wheel at once, as the node checks one.

    Parameters
    ----------
    omega, deflection : float arrays
        Wheel speed [rad/s] and the vertical input in effect (any value where there is none):
        the deflection [m], or with ``vertical='wheel_load'`` the load [N].
    has_deflection, deflection_stale : bool arrays
        A vertical-input message exists before the input; it is older than ``stale_timeout``.
    pressure_fresh, pressure_stale : bool arrays
        A pressure message is in effect and fresh / in effect and stale.
    pressure_topic_Pa : float array
        The pressure message in effect [Pa] (any value where there is none).
    solved : bool array
        Every ``outputs.REQUIRED_FINITE`` field of the lookup is finite.
    flags : int64 array
        The lookup's flags, STALE_INPUT already added where the pressure is stale.
    has_joint : bool array, optional
        The JointState had a velocity for the wheel joint (all True for Float64 speeds).
    speed_malformed, deflection_malformed, pressure_malformed : bool arrays, optional
        The wheel-speed message, or the deflection / pressure message in effect, could not be
        read (its value is then any, e.g. NaN). Default: none.
    vertical : str
        ``deflection`` or ``wheel_load`` (``vertical_input: load``): which condition a
        negative value raises.

    Returns
    -------
    dict
        ``{condition name: bool array}`` for each condition of ``CONDITIONS`` that applies
        offline (as the node checks them: a waiting, stale or invalid deflection is one
        condition, the first of those, and the estimate's conditions only where all inputs
        pass).

    """
    none = np.zeros(omega.shape, dtype=bool)
    s_bad = none if speed_malformed is None else speed_malformed
    h_bad = none if deflection_malformed is None else deflection_malformed
    p_bad = none if pressure_malformed is None else pressure_malformed
    has_joint = ~none if has_joint is None else has_joint | s_bad
    finite_h = np.isfinite(deflection)
    waiting = ~has_deflection
    h_malformed = has_deflection & h_bad
    h_read = has_deflection & ~h_bad
    h_not_finite = h_read & ~finite_h
    stale = h_read & finite_h & deflection_stale
    negative = h_read & finite_h & ~deflection_stale & (deflection < 0.0)
    negative_name = 'negative_load' if vertical == 'wheel_load' else 'negative_deflection'

    speed_not_finite = has_joint & ~s_bad & ~np.isfinite(omega)
    p_malformed = pressure_fresh & p_bad
    p_not_valid = pressure_fresh & ~p_bad & ~(np.isfinite(pressure_topic_Pa)
                                              & (pressure_topic_Pa > 0.0))
    malformed = s_bad | h_malformed | p_malformed
    inputs_ok = has_joint & ~speed_not_finite & ~waiting & ~h_not_finite & ~stale & ~negative \
        & ~p_not_valid & ~malformed
    estimate = inputs_ok & solved
    return {
        'joint_missing': ~has_joint,
        'malformed_input': malformed,
        'waiting': waiting,
        'not_finite': speed_not_finite | h_not_finite,
        'stale': stale,
        negative_name: negative,
        'pressure_invalid': p_not_valid,
        'pressure_stale': pressure_stale,
        'no_solution': inputs_ok & ~solved,
        'out_of_table': estimate & ((flags & int(Flag.OUT_OF_TABLE)) != 0),
        'model_flags': estimate & ((flags & int(MODEL_WARN_FLAGS)) != 0),
    }


def published_mask(conditions: dict[str, np.ndarray]) -> np.ndarray:
    """Return where an input gives an output: no condition that stops outputs."""
    masks = list(conditions.values())
    stopped = np.zeros(masks[0].shape, dtype=bool)
    for name, mask in conditions.items():
        if not CONDITIONS[name].published:
            stopped |= mask
    return ~stopped


def levels(conditions: dict[str, np.ndarray]) -> np.ndarray:
    """Return each input's status level: the worst of its conditions (OK where none)."""
    masks = list(conditions.values())
    level = np.zeros(masks[0].shape, dtype=np.int64)
    for name, mask in conditions.items():
        level = np.where(mask, np.maximum(level, CONDITIONS[name].level), level)
    return level


def summary_text(counts: dict[str, int], flags_seen: int) -> tuple[int, str]:
    """
    Return ``(level, message)`` for a stretch of inputs (``process``'s status per second).

    Parameters
    ----------
    counts : dict
        ``{condition name: number of inputs}`` (zero counts are ignored).
    flags_seen : int
        OR of the flags of the estimates published in the stretch.

    """
    seen = {name: n for name, n in counts.items() if n}
    if not seen:
        return OK, 'publishing'
    level = max(CONDITIONS[name].level for name in seen)
    order = sorted(seen, key=lambda name: (-CONDITIONS[name].level, name))
    parts = []
    for name in order:
        outcome = 'published, flagged' if CONDITIONS[name].published else 'no output'
        parts.append(f'{name}: {seen[name]} input(s), {outcome}')
    text = '; '.join(parts)
    flagged = int(flags_seen) & int(WARN_FLAGS)
    if flagged:
        text += ' (flags: ' + ', '.join(flag_names(flagged)) + ')'
    return level, text
