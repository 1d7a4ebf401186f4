"""
Parsing of the operating-point options shared by ``solve`` and ``lookup``.

Vector inputs are comma separated; scalars broadcast against them.
"""

import json
import math

import numpy as np

from tire_shell_ros.cli.errors import CliError
from tire_shell_ros.model.flags import flag_names
from tire_shell_ros.quoting import quote

# The contract keys of DESIGN.md, in print order, then our additions.
CONTRACT_KEYS = (
    'theta0', 'theta_fwd', 'theta_aft', 'x_fwd_m', 'x_aft_m', 'load_N', 'drag_N', 'moment_Nm',
    'max_pressure_Pa', 'decay_d', 'wavenumber_fwd', 'wavenumber_aft', 'critical_speed_mps',
    'Omega', 'WA', 'CWA', 'KA', 'PA', 'flags',
)


def number_list(text, option):
    """Parse '1.5' or '0,10,20' into a float array; a clear error names the option."""
    try:
        values = [float(part) for part in str(text).split(',') if part.strip()]
    except ValueError:
        raise CliError(f'{option} takes numbers (comma separated for several), got '
                       f'{quote(str(text))}') from None
    if not values:
        raise CliError(f'{option} needs at least one number')
    return np.array(values)


def add_point_arguments(parser, speed=True):
    """Add --omega/--speed, --deflection and --pressure."""
    group = parser.add_mutually_exclusive_group(required=True)
    group.add_argument('--omega', metavar='RAD_S', help='wheel angular speed [rad/s]')
    if speed:
        group.add_argument('--speed', metavar='M_S', help='forward speed V = Ω·a0 [m/s]')
    parser.add_argument('--deflection', metavar='M', required=True, help='tire deflection H [m]')
    parser.add_argument('--pressure', metavar='PA', help="inflation pressure [Pa] (default: the "
                        "tire's)")


def operating_points(args, tire):
    """Return broadcast (omega_rad_s, deflection_m, pressure_Pa, is_vector) from parsed args."""
    if getattr(args, 'speed', None) is not None:
        omega = number_list(args.speed, '--speed') / tire.outer_radius_m
    else:
        omega = number_list(args.omega, '--omega')
    deflection = number_list(args.deflection, '--deflection')
    pressure = (number_list(args.pressure, '--pressure') if args.pressure is not None
                else np.array([tire.inflation_pressure_Pa]))
    sizes = {a.size for a in (omega, deflection, pressure)} - {1}
    if len(sizes) > 1:
        raise CliError('comma-separated inputs must have the same length (or be single values)')
    vector = any(a.size > 1 for a in (omega, deflection, pressure)) or any(
        ',' in str(v) for v in (getattr(args, 'speed', None), args.omega, args.deflection,
                                args.pressure) if v is not None)
    omega, deflection, pressure = np.broadcast_arrays(omega, deflection, pressure)
    return omega, deflection, pressure, vector


def records(fields, extra_keys=()):
    """Turn {field: array} into one JSON-ready dict per point (flags as names, NaN as null)."""
    keys = CONTRACT_KEYS + tuple(extra_keys)
    # Flattened once per field: ravel() of a broadcast field copies it, and doing that per
    # point made a 43 000-point lookup take minutes.
    columns = {key: np.asarray(fields[key]).ravel() for key in keys}
    out = []
    for i in range(columns['load_N'].size):
        record = {}
        for key in keys:
            value = columns[key][i]
            if key == 'flags':
                record[key] = flag_names(int(value))
            else:
                value = float(value)
                record[key] = value if math.isfinite(value) else None
        out.append(record)
    return out


def print_records(items, as_json, vector):
    """Print one JSON object (or a list for vector input), or a readable table."""
    if as_json:
        print(json.dumps(items if vector else items[0], indent=None if vector else 2))
        return
    for i, item in enumerate(items):
        if vector:
            print(f'--- point {i}')
        for key, value in item.items():
            shown = ', '.join(value) or '-' if key == 'flags' else (
                'nan' if value is None else f'{value:.6g}')
            print(f'{key:>20}: {shown}')
