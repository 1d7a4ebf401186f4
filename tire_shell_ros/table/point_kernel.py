"""
One point of a table, compiled (numba): the scalar lookup for a node at 1 kHz.

``kernels.run`` takes 1-D arrays: for one point that is three one-element input arrays, a
(1, F) output and 25 arguments to unbox, about half of a scalar lookup's cost, and the dict of
numpy scalars ``lookup`` returns costs as much again. Here the same loop body
(``kernels._lookup_range`` over the one point, so the numbers are the batch's, bit for bit)
takes the point as three floats and a part's arrays packed once (``_pack``):

- ``point``: one clamped, valid point of one part, into a row (``TireTable._point``, under
  both ``lookup`` and ``lookup_values``);
- ``lookup_values``: ``TireTable.lookup_values``, the node's entry point, the whole scalar
  lookup of a one-part table (validate, clamp, flag, interpolate) in one call, its numbers
  as a list of floats; a point at Ω = 0 with a rest part, and ``SidedTable``, take the same
  steps in Python (``lookup_values_stepwise``) around ``point``.

Without numba ``POINT_KERNEL`` is None: ``point`` is not used, ``lookup_values`` is stepwise.
"""

import math
import threading
import weakref

import numpy as np

from tire_shell_ros.model.flags import Flag
from tire_shell_ros.table import kernels
from tire_shell_ros.table.kernels import jitable, numba

_INVALID = int(Flag.INPUT_INVALID)
# The packed floats of a part (``_pack``): these axes (the clamp limits last, as
# ``TireTable._clamp_scalar`` takes them from the rolling part), then its 1/power per segment,
# boundaries, their Ω slopes, node t0 and node scale, each flattened.
_O_MIN, _O_INV, _P_MIN, _P_INV, _H_MIN, _H_MAX, _O_MAX, _P_MAX = range(8)
_AXES = 8
# The packed ints: these counts and flag bits, then its anchored (sqrt) flag, nodes and first
# row per segment.
_N_O, _N_P, _ROWS, _SEGMENTS, _B_COLUMNS, _T_COLUMNS, _BIT_REVERSED, _BIT_OUT, _BIT_INVALID, \
    _HAS_REST = range(10)
_COUNTS = 10
# lookup_values' answer for "not here: the rest part answers this point" (flags are >= 0).
_AT_REST = -1


@jitable
def _point_loop(omega, deflection, pressure, data, idata, values, cell_flags, scaled, out):
    """Interpolate one clamped, valid point into ``out[:F]``; return its cell flags."""
    segments = idata[_SEGMENTS]
    nodes = idata[_N_O] * idata[_N_P]
    b_size = nodes * idata[_B_COLUMNS]
    t_size = nodes * idata[_T_COLUMNS]
    at = _AXES + segments
    bounds = data[at:at + b_size].reshape((nodes, idata[_B_COLUMNS]))
    slopes = data[at + b_size:at + 2 * b_size].reshape((nodes, idata[_B_COLUMNS]))
    at += 2 * b_size
    node_t0 = data[at:at + t_size].reshape((nodes, idata[_T_COLUMNS]))
    node_scale = data[at + t_size:at + 2 * t_size].reshape((nodes, idata[_T_COLUMNS]))
    om = np.empty(1)
    hh = np.empty(1)
    pp = np.empty(1)
    om[0] = omega
    hh[0] = deflection
    pp[0] = pressure
    flags = np.empty(1, dtype=np.int64)
    n_fields = values.shape[1]
    # Unpacked to the GridPart's own values and types (float64, int64; anchored is an int
    # here, a bool there: it is only tested).
    kernels._lookup_range(0, 1, om, hh, pp, data[_O_MIN], data[_O_INV], idata[_N_O],
                          data[_P_MIN], data[_P_INV], idata[_N_P], data[_H_MIN], data[_H_MAX],
                          bounds, slopes, node_t0, node_scale, data[_AXES:_AXES + segments],
                          idata[_COUNTS:_COUNTS + segments],
                          idata[_COUNTS + segments:_COUNTS + 2 * segments],
                          idata[_COUNTS + 2 * segments:_COUNTS + 3 * segments], idata[_ROWS],
                          values, cell_flags, scaled, out[:n_fields].reshape((1, n_fields)),
                          flags)
    return flags[0]


def _values_loop(omega, deflection, pressure, data, idata, values, cell_flags, scaled, out):
    """
    ``lookup_values`` of a one-part table into ``out`` (F + 3); return the flags.

    ``TireTable._lookup_scalar``'s steps, test for test: the same validation, the same clamps
    in the same order (``_clamp_scalar``), then the rolling part's point; ``_AT_REST`` where
    the rest part answers instead (nothing written).
    """
    n = values.shape[1]
    if not (math.isfinite(omega) and math.isfinite(deflection) and math.isfinite(pressure)
            and deflection >= 0.0 and pressure >= 0.0):
        out[:n] = math.nan
        out[n] = omega
        out[n + 1] = deflection
        out[n + 2] = pressure
        return idata[_BIT_INVALID]
    flags = 0
    if omega < 0.0:
        omega = -omega
        flags |= idata[_BIT_REVERSED]
    if omega > data[_O_MAX]:
        omega, flags = data[_O_MAX], flags | idata[_BIT_OUT]
    elif omega < data[_O_MIN]:
        omega, flags = data[_O_MIN], flags | idata[_BIT_OUT]
    if deflection > data[_H_MAX]:
        deflection, flags = data[_H_MAX], flags | idata[_BIT_OUT]
    elif deflection < data[_H_MIN]:
        deflection, flags = data[_H_MIN], flags | idata[_BIT_OUT]
    if pressure > data[_P_MAX]:
        pressure, flags = data[_P_MAX], flags | idata[_BIT_OUT]
    elif pressure < data[_P_MIN]:
        pressure, flags = data[_P_MIN], flags | idata[_BIT_OUT]
    if omega == 0.0 and idata[_HAS_REST]:
        return _AT_REST
    out[n] = omega
    out[n + 1] = deflection
    out[n + 2] = pressure
    return flags | _point_loop(omega, deflection, pressure, data, idata, values, cell_flags,
                               scaled, out)


POINT_KERNEL = None
VALUES_KERNEL = None
if numba is not None:  # pragma: no cover
    POINT_KERNEL = numba.njit(cache=True, nogil=True, error_model='numpy')(_point_loop)
    VALUES_KERNEL = numba.njit(cache=True, nogil=True, error_model='numpy')(_values_loop)

# Each part's packed arguments, made on its first point; they go with the part.
_ARGUMENTS = weakref.WeakKeyDictionary()
_PACK_LOCK = threading.Lock()


def _pack(part, has_rest=False):
    """
    Return ``part``'s kernel arguments after the point: (floats, ints, values, cell flags).

    The small arrays are copied into one float and one int array (~0.1 MB), so a call unboxes
    4 arrays, not 12 (~75 ns each); the values and cell flags are the part's own.
    """
    floats = [np.array([part.o_min, part.o_inv, part.p_min, part.p_inv, part.h_min,
                        part.h_max, part.o_max, part.p_max], dtype=np.float64)]
    floats += [np.ascontiguousarray(a, dtype=np.float64).ravel() for a in (
        part.inv_power, part.flat_bounds, part.flat_slopes, part.node_t0, part.node_scale)]
    ints = [np.array([part.n_o, part.n_p, part.rows, part.inv_power.shape[0],
                      part.flat_bounds.shape[1], part.node_t0.shape[1],
                      int(Flag.REVERSED_ROTATION), int(Flag.OUT_OF_TABLE), _INVALID,
                      int(has_rest)], dtype=np.int64)]
    ints += [np.asarray(a).astype(np.int64).ravel() for a in (
        part.sqrt_arr, part.nodes_arr, part.offsets)]
    return (np.concatenate(floats), np.concatenate(ints), part.flat_values, part.cell_flags)


def point(part, scaled, omega, deflection, pressure, out):
    """
    Interpolate ``part`` at one clamped, valid point into ``out``; return the cell flags.

    Parameters
    ----------
    part : grid.GridPart
        The part that answers at this point.
    scaled : ndarray of bool
        Which fields are stored divided by p0 (multiplied back here).
    omega, deflection, pressure : float
        The clamped point: Ω [rad/s], H [m], p0 [Pa].
    out : ndarray of float64, shape (F,)
        Receives the F stored fields, in the table's order.

    """
    arguments = _ARGUMENTS.get(part)
    if arguments is None:
        with _PACK_LOCK:
            arguments = _ARGUMENTS.setdefault(part, _pack(part))
    return POINT_KERNEL(omega, deflection, pressure, *arguments, scaled, out)


def lookup_values(table, omega_rad_s, deflection_m, pressure_Pa):
    """
    One point as a node needs it: ``(values, flags)``, ``TireTable.lookup``'s numbers as floats.

    ``TireTable.lookup_values``: the scalar ``lookup`` without its dict of numpy scalars, the
    same steps (validate, clamp, the part's row, cell flags), so the same numbers bit for bit.

    Parameters
    ----------
    table : lookup.TireTable
        The table (its rolling part is packed on the first call).
    omega_rad_s, deflection_m, pressure_Pa : float
        Plain floats: Ω [rad/s], H [m], p0 [Pa].

    Returns
    -------
    values : list of float
        One per ``table.value_fields``: the stored ``fields``, then the Ω, H and p0 used (NaN
        fields and the inputs as given for an invalid point).
    flags : int
        As ``lookup``'s ``flags``.

    """
    arguments = table.__dict__.get('_point_arguments')
    if arguments is None:
        if VALUES_KERNEL is None:
            return lookup_values_stepwise(table, omega_rad_s, deflection_m, pressure_Pa)
        # Two threads may both pack; either result serves.
        arguments = table._point_arguments = (*_pack(table.rolling, table.rest is not None),
                                              table._scaled)
    # A fresh buffer each call: a table may be shared by threads (a node's reload).
    out = np.empty(len(table.value_fields))
    flags = VALUES_KERNEL(omega_rad_s, deflection_m, pressure_Pa, *arguments, out)
    if flags == _AT_REST:
        return lookup_values_stepwise(table, omega_rad_s, deflection_m, pressure_Pa)
    return out.tolist(), int(flags)


def lookup_values_stepwise(table, omega_rad_s, deflection_m, pressure_Pa):
    """``lookup_values`` by the scalar lookup's own steps (any table; ``SidedTable``'s)."""
    if not (math.isfinite(omega_rad_s) and math.isfinite(deflection_m)
            and math.isfinite(pressure_Pa) and deflection_m >= 0.0 and pressure_Pa >= 0.0):
        values = [math.nan] * len(table.fields)
        values += (omega_rad_s, deflection_m, pressure_Pa)
        return values, _INVALID
    part, omega, deflection, pressure, flags = table._clamp_scalar(
        omega_rad_s, deflection_m, pressure_Pa)
    row, cell_flags = table._scalar_row(part, omega, deflection, pressure)
    values = row.tolist()
    values += (omega, deflection, pressure)
    return values, flags | cell_flags


def available():
    """Tell whether the compiled point loops are in use."""
    return POINT_KERNEL is not None
