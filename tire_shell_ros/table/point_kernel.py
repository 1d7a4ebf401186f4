"""
One point of a table, compiled (numba): the scalar lookup for a node at 1 kHz.

``kernels.run`` takes 1-D arrays: for one point that is three one-element input arrays, a
(1, F) output and 25 arguments to unbox, about half of a scalar lookup's cost, and the dict of
numpy scalars ``lookup`` returns costs as much again. Here the same loop body
(``kernels._lookup_range`` over the one point, so the numbers are the batch's, bit for bit)
takes the point as three floats and a part's arrays packed once (``_pack``):

- ``point``: one clamped, valid point of one part, into a row (``TireTable._point``, under
  ``lookup``'s scalar path);
- ``lookup_values``: ``TireTable.lookup_values``, the node's entry point: the whole scalar
  lookup (validate, clamp, flag, interpolate; for a ``SidedTable`` both sides of the branch
  at H_k, or of each side's branch by the edges, combined) in one call, its numbers as a list
  of floats. A point at Ω = 0 where a rest part answers takes the same steps in Python
  (``lookup_values_stepwise``) around ``point``; ``test/test_table_point.py`` (and for the
  combined law's table ``test/test_loss_laws.py``) holds all three to the scalar ``lookup``.

Without numba ``POINT_KERNEL`` is None: ``point`` is not used, ``lookup_values`` is stepwise.
"""

import math
import threading
import weakref

import numpy as np

from tire_shell_ros.model.flags import Flag
from tire_shell_ros.table import kernels
from tire_shell_ros.table.kernels import jitable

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
# lookup_values' answer for "not here: the rest part answers this point" (flags are >= 0),
# and _clamp's other outcomes.
_AT_REST = -1
_VALID = 0
_INVALID_POINT = 1
# A SidedTable's packing (``_pack_table``): floats WA/Ω², PA/p0, KA, a0, then each side
# part's floats; ints: the flag NO_CONTACT, the counts of aft and summed fields, the branch
# rule (1: by the edges) and the columns of the forward and aft edges and of the maximum
# pressure, where each part's floats, then ints, start and end (2 × (_SIDES + 1)), each part's
# ints, the fields.
_S_WA, _S_PA, _S_KA, _S_A0 = range(4)
_S_FLOATS = 4
_S_NO_CONTACT, _S_AFT, _S_SUMMED, _S_EDGE_RULE, _S_FWD_EDGE, _S_AFT_EDGE, _S_PEAK = range(7)
_S_OFFSETS = 7
_SIDES = 4
SIDE_PARTS = ('fwd_inner', 'aft_inner', 'fwd_outer', 'aft_outer')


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


@jitable
def _clamp(omega, deflection, pressure, data, idata):
    """
    ``TireTable._clamp_scalar`` after ``_lookup_scalar``'s validation, test for test.

    Returns (status, Ω, H, p0, flags): status ``_VALID``, ``_INVALID_POINT`` (the inputs
    untouched) or ``_AT_REST`` (the rest part answers); the limits are ``data``'s part's.
    """
    if not (math.isfinite(omega) and math.isfinite(deflection) and math.isfinite(pressure)
            and deflection >= 0.0 and pressure >= 0.0):
        return _INVALID_POINT, omega, deflection, pressure, idata[_BIT_INVALID]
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
        return _AT_REST, omega, deflection, pressure, flags
    return _VALID, omega, deflection, pressure, flags


@jitable
def _start(omega, deflection, pressure, data, idata, n, out):
    """Validate and clamp; write the Ω, H, p0 used (NaN fields where invalid) after ``n``."""
    status, omega, deflection, pressure, flags = _clamp(omega, deflection, pressure, data,
                                                        idata)
    if status == _INVALID_POINT:
        out[:n] = math.nan
    if status != _AT_REST:
        out[n] = omega
        out[n + 1] = deflection
        out[n + 2] = pressure
    return status, omega, deflection, pressure, flags


def _values_loop(omega, deflection, pressure, data, idata, values, cell_flags, scaled, out):
    """
    ``lookup_values`` of a one-part table into ``out`` (F + 3); return the flags.

    ``TireTable._lookup_scalar``'s steps: validate, clamp, the rolling part's point;
    ``_AT_REST`` where the rest part answers instead (the stepwise path takes it).
    """
    status, omega, deflection, pressure, flags = _start(omega, deflection, pressure, data,
                                                        idata, values.shape[1], out)
    if status != _VALID:
        return _AT_REST if status == _AT_REST else flags
    return flags | _point_loop(omega, deflection, pressure, data, idata, values, cell_flags,
                               scaled, out)


def _sided_loop(omega, deflection, pressure, data, idata, values0, cells0, values1, cells1,
                values2, cells2, values3, cells3, scaled, out):
    """
    ``lookup_values`` of a ``SidedTable`` into ``out`` (F + 3); return the flags.

    ``SidedTable._scalar_row``'s steps: the inner parts (0 forward, 1 aft) at H >= H_k, the
    outer ones (2, 3) below, H_k as ``SidedTable.kink_deflection`` computes it, operation for
    operation; or, for the branch rule by the edges, all four and each side's part as
    ``SidedTable._outer_sides`` picks it, the forward maximum pressure as ``_outer_row``.
    Then the aft part's edge fields, the sum of the sides' load, drag and moment, and the
    sides' cell flags combined as there. ``_AT_REST`` where the rest part answers.
    """
    n = values0.shape[1]
    bounds = idata[_S_OFFSETS:_S_OFFSETS + 2 * _SIDES + 2]
    status, omega, deflection, pressure, flags = _start(
        omega, deflection, pressure, data[bounds[0]:bounds[1]],
        idata[bounds[_SIDES + 1]:bounds[_SIDES + 2]], n, out)
    if status != _VALID:
        return _AT_REST if status == _AT_REST else flags
    row = np.empty(n)
    if idata[_S_EDGE_RULE]:
        f_cell = _side_point(0, omega, deflection, pressure, data, idata, bounds, values0,
                             cells0, scaled, out)
        a_cell = _side_point(1, omega, deflection, pressure, data, idata, bounds, values1,
                             cells1, scaled, row)
        f_outer = np.empty(n)
        a_outer = np.empty(n)
        f_out_cell = _side_point(2, omega, deflection, pressure, data, idata, bounds, values2,
                                 cells2, scaled, f_outer)
        a_out_cell = _side_point(3, omega, deflection, pressure, data, idata, bounds, values3,
                                 cells3, scaled, a_outer)
        # SidedTable._outer_sides: forward the larger edge (where the inner part has contact),
        # aft the smaller; forward beyond θ0 the larger maximum pressure (np.maximum: NaN if
        # either is).
        fwd_edge, aft_edge, peak = idata[_S_FWD_EDGE], idata[_S_AFT_EDGE], idata[_S_PEAK]
        if f_outer[fwd_edge] > out[fwd_edge] and out[fwd_edge] > 0.0:
            inner = out[peak]
            out[:n] = f_outer
            if inner > out[peak] or inner != inner:
                out[peak] = inner
            f_cell = f_out_cell
        if a_outer[aft_edge] < row[aft_edge]:
            row[:] = a_outer
            a_cell = a_out_cell
    else:
        # SidedTable.kink_deflection: model.solve.structural_kink_cos_theta0 at WA, KA, PA.
        wa = data[_S_WA] * omega * omega
        pa = data[_S_PA] * pressure
        offset = wa * (1.0 + pa / (1.0 + data[_S_KA]))
        b = 2.0 * wa - 16.0
        root = (-b + math.sqrt(b * b + 96.0 * (1.0 + wa + offset))) / 48.0
        kink = data[_S_A0] * (1.0 - 1.0 / math.sqrt(root))
        forward, aft = (2, 3) if deflection < kink else (0, 1)
        f_cell = _side_point(forward, omega, deflection, pressure, data, idata, bounds,
                             values2 if forward == 2 else values0,
                             cells2 if forward == 2 else cells0, scaled, out)
        a_cell = _side_point(aft, omega, deflection, pressure, data, idata, bounds,
                             values3 if aft == 3 else values1, cells3 if aft == 3 else cells1,
                             scaled, row)
    at = _S_OFFSETS + 2 * _SIDES + 2
    for k in range(idata[_S_AFT]):
        out[idata[at + k]] = row[idata[at + k]]
    at += idata[_S_AFT]
    for k in range(idata[_S_SUMMED]):
        out[idata[at + k]] += row[idata[at + k]]
    no_contact = idata[_S_NO_CONTACT]
    cell = ((f_cell | a_cell) & ~no_contact) | (f_cell & a_cell & no_contact)
    return flags | cell


@jitable
def _side_point(k, omega, deflection, pressure, data, idata, bounds, values, cells, scaled, out):
    """Side part ``k`` (``SIDE_PARTS``) at one clamped point into ``out``; its cell flags."""
    return _point_loop(omega, deflection, pressure, data[bounds[k]:bounds[k + 1]],
                       idata[bounds[_SIDES + 1 + k]:bounds[_SIDES + 2 + k]], values, cells,
                       scaled, out)


POINT_KERNEL = kernels.compiled(_point_loop)
VALUES_KERNEL = kernels.compiled(_values_loop)
SIDED_KERNEL = kernels.compiled(_sided_loop)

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
    same steps (validate, clamp, the parts' rows, cell flags), so the same numbers bit for
    bit.

    Parameters
    ----------
    table : lookup.TireTable
        The table, a ``SidedTable`` too (its parts are packed on the first call).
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
    packed = table.__dict__.get('_point_arguments')
    if packed is None:
        if VALUES_KERNEL is None:
            return lookup_values_stepwise(table, omega_rad_s, deflection_m, pressure_Pa)
        # Two threads may both pack; either result serves.
        packed = table._point_arguments = _pack_table(table)
    kernel, arguments = packed
    # A fresh buffer each call: a table may be shared by threads (a node's reload).
    out = np.empty(len(table.value_fields))
    flags = kernel(omega_rad_s, deflection_m, pressure_Pa, *arguments, out)
    if flags == _AT_REST:
        return lookup_values_stepwise(table, omega_rad_s, deflection_m, pressure_Pa)
    return out.tolist(), int(flags)


def _pack_table(table):
    """Return (kernel, its arguments after the point but ``out``) for ``table``."""
    has_rest = table.rest is not None
    parts = getattr(table, 'parts', {})
    if not all(name in parts for name in SIDE_PARTS):
        return VALUES_KERNEL, (*_pack(table.rolling, has_rest), table._scaled)
    # A SidedTable: its four side parts, each packed as one part, in one float and one int
    # array (the values and cell flags stay each part's own).
    packs = [_pack(parts[name], has_rest) for name in SIDE_PARTS]
    floats = [np.array([table._wa_per_omega2, table._pa_per_pa, table._ka, table.a0])]
    floats += [pack[0] for pack in packs]
    ints = [pack[1] for pack in packs]
    f_ends = np.cumsum([len(a) for a in floats])
    head = 2 * _SIDES + 2
    fields = [*table._aft, *table._summed]
    i_ends = _S_OFFSETS + head + len(fields) + np.cumsum([0] + [len(a) for a in ints])
    header = np.array([int(Flag.NO_CONTACT), len(table._aft), len(table._summed),
                       int(table.edge_rule), *table._edges, table._peak,
                       *f_ends, *i_ends, *fields], dtype=np.int64)
    assert len(header) == i_ends[0]
    arrays = [array for pack in packs for array in pack[2:]]
    return SIDED_KERNEL, (np.concatenate(floats), np.concatenate([header, *ints]), *arrays,
                          table._scaled)


def lookup_values_stepwise(table, omega_rad_s, deflection_m, pressure_Pa):
    """``lookup_values`` by the scalar lookup's own steps (any table; without numba)."""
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
