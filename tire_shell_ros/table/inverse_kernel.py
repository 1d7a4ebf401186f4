"""
Compiled inverse of a table (numba): the deflection that carries a load, by safeguarded Newton.

``TireTable.deflection_for_load`` solves load(H) = L at each (Ω, p0) on the table's own
interpolant, the one ``kernels`` evaluates: per point the cell, its weights and the segment
boundaries are found once, then each iterate costs one segment search and the 12 rows of the
load column (``kernels``' per-point functions, the ones ``kernels._lookup_range`` calls, so the
load found here is the load ``lookup`` returns at the answer, bit for bit).

Why Newton in the segment coordinate t: above an onset the load grows like sqrt(H - onset)
(``grid``), so in H its slope is infinite at the onset and Newton in H crawls there; in t the
interpolant is piecewise linear (linear in each corner's rows), so a Newton step in t lands on
the root as soon as it lands in the root's piece. Safeguard: the bracket [a, b] with
load(a) < L <= load(b), from the contact onset to the table's largest deflection, exactly the
bisection's. A Newton step that leaves it gives way to the secant to the bracket's far end,
and that to a bisection step, as does any step once three iterates in a row have neither
halved the bracket nor shrunk their steps fourfold: a point whose load jumps across L (a kink,
a table's noise) still converges, to the jump, as the bisection does, in at most ~4 steps per
halving. On the shipped tables a point takes 3 to 8 load evaluations, 2 of them the bracket's
ends (``test/test_table_inverse.py``).

The structural law's table (``SidedTable``) adds its aft part to the forward one and switches
both from their inner to their outer parts below H_k (closed form, the same arithmetic as
``SidedTable.kink_deflection``). Each part's t is a Newton coordinate, the other part entering
by the chain rule; the t that changes fastest with H (the part nearest its own onset) is tried
first. A table read by its edges (the combined law's, ``branch_rule: edge``) takes each
side's part as ``SidedTable._outer_sides`` takes it, comparing the parts' loads, which are
their edges times p0·a·b_w (Eq. 53).

A table is packed once (``pack``) into a few flat arrays, so a call unboxes 6 of them, not 40.
Without numba ``SOLVE_ONE`` is None and the table keeps its numpy bisection.
"""

import math

import numpy as np

from tire_shell_ros.model.flags import Flag
from tire_shell_ros.table import kernels
from tire_shell_ros.table.kernels import jitable, prange

# Batches at least this long go to the thread pool: a point costs ~10 forward evaluations,
# so the pool pays off far sooner than for ``kernels.PARALLEL_MIN_POINTS``.
PARALLEL_MIN_POINTS = 2048
# Points per chunk of a parallel batch.
CHUNK_POINTS = 1024
# Largest ``iterations`` honoured: 2^-200 of the range is far below one ulp of H.
MAX_ITERATIONS = 200

# Columns of a part's integer header ``HI[q]``.
_N_O, _N_P, _K, _ROWS, _OFF_B, _OFF_S, _OFF_T0, _OFF_SC, _OFF_LOAD, _OFF_IP, _OFF_SEGN, \
    _OFF_ROWOFF, _OFF_ANCH, _SCALED = range(14)
_HI_COLUMNS = 14
# Columns of a part's float header ``HF[q]``.
_O_MIN, _O_INV, _P_MIN, _P_INV, _H_MIN, _H_MAX = range(6)
_HF_COLUMNS = 6
# ``roles``: parts (-1: none) then flag bits.
_FWD_INNER, _AFT_INNER, _FWD_OUTER, _AFT_OUTER, _REST, _BIT_REVERSED, _BIT_OUT, _BIT_INVALID, \
    _BIT_NO_CONTACT = range(9)
# ``consts``: the rolling part's clamp limits, then the kink's constants (``sided`` 1 or 0),
# then ``edge_rule`` (1: each side's branch from its inner part's edge against θ0).
_C_O_MIN, _C_O_MAX, _C_P_MIN, _C_P_MAX, _C_H_MAX, _C_WA, _C_PA, _C_KA, _C_A0, _C_SIDED, \
    _C_EDGE_RULE = range(11)
# Work slots (forward inner, aft inner, forward outer, aft outer); their float columns are
# 4 corner weights, then (lo, hi, origin) per segment (``_work``).
_SLOTS = 4
# Integer columns: 4 corner nodes, the part, its segment count.
_CI_COLUMNS = 6


class Packed:
    """
    A table's parts as the kernel reads them: headers, one float and one int array, roles.

    Attributes
    ----------
    hi, hf : ndarray
        Per-part integer (counts, offsets into ``data``/``idata``) and float (axes) headers.
    data : ndarray of float64
        Every part's boundaries, their Ω slopes, node t0 and scale, load column, 1/power.
    idata : ndarray of int64
        Every part's nodes per segment, row offsets, anchored (sqrt-type) segments.
    roles : ndarray of int64
        Part index of each role (-1: none) and the flag bits.
    consts : ndarray of float64
        Clamp limits and the structural kink's constants.

    """

    def __init__(self, parts, roles, consts):
        floats, ints = [], []
        f_size = i_size = 0
        hi = np.zeros((len(parts), _HI_COLUMNS), dtype=np.int64)
        hf = np.zeros((len(parts), _HF_COLUMNS))
        for q, (part, load_index, scaled) in enumerate(parts):
            f_arrays = (part.flat_bounds, part.flat_slopes, part.node_t0, part.node_scale,
                        part.flat_values[:, load_index], part.inv_power)
            f_offsets = []
            for array in f_arrays:
                f_offsets.append(f_size)
                flat = np.ascontiguousarray(array, dtype=float).ravel()
                floats.append(flat)
                f_size += flat.size
            i_offsets = []
            for array in (part.nodes_arr, part.offsets, part.sqrt_arr):
                i_offsets.append(i_size)
                flat = np.asarray(array).astype(np.int64).ravel()
                ints.append(flat)
                i_size += flat.size
            hi[q] = (part.n_o, part.n_p, part.segments, part.rows, *f_offsets, *i_offsets,
                     int(bool(scaled)))
            hf[q] = (part.o_min, part.o_inv, part.p_min, part.p_inv, part.h_min, part.h_max)
        self.hi, self.hf = hi, hf
        self.data = np.concatenate(floats)
        self.idata = np.concatenate(ints)
        self.roles = np.asarray(roles, dtype=np.int64)
        self.consts = np.asarray(consts, dtype=float)

    def arrays(self):
        """Return the kernel's table arguments, in order."""
        return self.roles, self.consts, self.hi, self.hf, self.data, self.idata


def pack(parts, roles, kink, clamp, a0, edge_rule=False):
    """
    Return a table's ``Packed`` inverse.

    Parameters
    ----------
    parts : list of (GridPart, int, bool)
        Each part, its load column and whether that column is stored divided by p0.
    roles : tuple of int
        Index in ``parts`` of the forward inner, aft inner, forward outer, aft outer and rest
        parts (-1: none; a ``TireTable``: 0, -1, 0, -1 and its rest part).
    kink : tuple of float
        ``SidedTable``'s WA/Ω², PA/p0 and KA (zeros for a ``TireTable``).
    clamp : GridPart
        The part whose axes Ω and p0 are clamped to (the rolling part) [rad/s, Pa, m].
    a0 : float
        Tire outer radius [m].
    edge_rule : bool
        A ``SidedTable`` whose header says ``branch_rule: edge``: each side's part chosen as
        ``SidedTable._outer_sides`` chooses it, not by H_k.

    """
    bits = (int(Flag.REVERSED_ROTATION), int(Flag.OUT_OF_TABLE), int(Flag.INPUT_INVALID),
            int(Flag.NO_CONTACT))
    sided = 1.0 if roles[_AFT_INNER] >= 0 else 0.0
    return Packed(parts, (*roles, *bits), (clamp.o_min, clamp.o_max, clamp.p_min, clamp.p_max,
                                           clamp.h_max, *kink, a0, sided, float(edge_rule)))


@jitable
def _setup_slot(s, q, omega, pressure, hi, hf, data, cf, ci):
    """Store part ``q``'s cell, weights and segments (lo, hi, origin) at (Ω, p0) in slot s."""
    n_p, segments = hi[q, _N_P], hi[q, _K]
    h_min, h_max = hf[q, _H_MIN], hf[q, _H_MAX]
    (k00, k01, k10, k11), (w00, w01, w10, w11), h_weights, fp = kernels.cell(
        omega, pressure, hf[q, _O_MIN], hf[q, _O_INV], hi[q, _N_O], hf[q, _P_MIN],
        hf[q, _P_INV], n_p)
    cf[s, 0] = w00
    cf[s, 1] = w01
    cf[s, 2] = w10
    cf[s, 3] = w11
    ci[s, 0] = k00
    ci[s, 1] = k01
    ci[s, 2] = k10
    ci[s, 3] = k11
    ci[s, 4] = q
    ci[s, 5] = segments
    # Offsets in ``data`` of the boundaries (ob) and slopes (os_), of each corner node's row.
    stride = segments + 1
    ob, os_ = hi[q, _OFF_B], hi[q, _OFF_S]
    r00, r01, r10, r11 = k00 * stride, k01 * stride, k10 * stride, k11 * stride
    cf[s, 4] = h_min
    cf[s, 6] = h_min
    prev = h_min
    # Every segment's boundaries, ordered as kernels._lookup_range orders them (it stops at H's).
    for k in range(1, segments):
        raw = kernels.boundary(h_weights, fp, data[ob + r00 + k], data[os_ + r00 + k],
                               data[ob + r01 + k], data[os_ + r01 + k], data[ob + r10 + k],
                               data[os_ + r10 + k], data[ob + r11 + k], data[os_ + r11 + k])
        bk = raw
        if raw < prev:
            bk = prev
        elif raw > h_max:
            bk = h_max
        cf[s, 4 + 3 * k] = bk                          # lo of segment k
        cf[s, 4 + 3 * (k - 1) + 1] = bk                # hi of segment k - 1
        cf[s, 4 + 3 * k + 2] = raw if raw < bk else bk  # origin of segment k
        prev = bk
    cf[s, 4 + 3 * (segments - 1) + 1] = h_max


@jitable
def _corner(node, weight, t, count, offset, rows, t0, scale, load):
    """
    One cell corner's rows and weights (``kernels.corner_rows``) and the slope of its share.

    The slope is d(share)/dt: weight·(f1 - f0)·du/dt between rows, the quadratic's derivative
    below the first row, 0 past the last row (the value is held there).
    """
    base, u, v, w, c, a, held = kernels.corner_rows(node, weight, t, count, offset, rows, t0,
                                                    scale)
    du = scale * (count - 1)
    f0 = load[base]
    f1 = load[base + 1]
    if a < 0.0:
        slope = weight * ((f1 - f0) + (a - 0.5) * (load[base + 2] - 2.0 * f1 + f0)) * du
    elif held:
        slope = 0.0
    else:
        slope = weight * (f1 - f0) * du
    return base, u, v, w, c, slope


@jitable
def _slot_load(s, deflection, pressure, hi, data, idata, cf, ci):
    """
    Load [N] of one part at H, its slope in the part's own t, and the part's map at H.

    Returns (load, dload/dt, t, dt/dH, anchored, base, span, inv_power): H = base + span·t
    (linear) or base + span·t^(1/inv_power) (anchored, base the origin). dt/dH is 0 where t is
    held at an end of its segment.
    """
    q = ci[s, 4]
    segments = ci[s, 5]
    seg = 0
    for k in range(1, segments):
        if deflection >= cf[s, 4 + 3 * k]:
            seg = k
        else:
            break
    lo = cf[s, 4 + 3 * seg]
    top = cf[s, 4 + 3 * seg + 1]
    anchored = idata[hi[q, _OFF_ANCH] + seg] != 0
    inv_power = data[hi[q, _OFF_IP] + seg]
    # kernels._lookup_range's t, and dt/dH. Inline: as a function shared with it, the
    # structural table's inverse ran ~4 % slower.
    if anchored:
        base = cf[s, 4 + 3 * seg + 2]
        span = top - base
        r = (deflection - base) / span if span > 0.0 else 0.0
        r = min(max(r, 0.0), 1.0)
        t = math.sqrt(r) if inv_power == 0.5 else r ** inv_power
        dt_dh = inv_power * t / (r * span) if 0.0 < r < 1.0 else 0.0
    else:
        base = lo
        span = top - lo
        r = (deflection - lo) / span if span > 0.0 else 0.0
        t = min(max(r, 0.0), 1.0)
        dt_dh = 1.0 / span if 0.0 <= r < 1.0 and span > 0.0 else 0.0
    count = idata[hi[q, _OFF_SEGN] + seg]
    offset = idata[hi[q, _OFF_ROWOFF] + seg]
    rows = hi[q, _ROWS]
    ot0 = hi[q, _OFF_T0] + seg
    osc = hi[q, _OFF_SC] + seg
    load = data[hi[q, _OFF_LOAD]:]
    # The 4 corners written out: as a loop over them the inverse ran ~3 % slower.
    k00, k01, k10, k11 = ci[s, 0], ci[s, 1], ci[s, 2], ci[s, 3]
    b0, u0, v0, w0, c0, d0 = _corner(k00, cf[s, 0], t, count, offset, rows,
                                     data[ot0 + k00 * segments], data[osc + k00 * segments],
                                     load)
    b1, u1, v1, w1, c1, d1 = _corner(k01, cf[s, 1], t, count, offset, rows,
                                     data[ot0 + k01 * segments], data[osc + k01 * segments],
                                     load)
    b2, u2, v2, w2, c2, d2 = _corner(k10, cf[s, 2], t, count, offset, rows,
                                     data[ot0 + k10 * segments], data[osc + k10 * segments],
                                     load)
    b3, u3, v3, w3, c3, d3 = _corner(k11, cf[s, 3], t, count, offset, rows,
                                     data[ot0 + k11 * segments], data[osc + k11 * segments],
                                     load)
    # The forward kernel's sum, term for term and in its order.
    value = (u0 * load[b0] + v0 * load[b0 + 1] + w0 * load[c0]
             + u1 * load[b1] + v1 * load[b1 + 1] + w1 * load[c1]
             + u2 * load[b2] + v2 * load[b2 + 1] + w2 * load[c2]
             + u3 * load[b3] + v3 * load[b3 + 1] + w3 * load[c3])
    slope = d0 + d1 + d2 + d3
    if hi[q, _SCALED]:
        value = value * pressure
        slope = slope * pressure
    return value, slope, t, dt_dh, anchored, base, span, inv_power


@jitable
def _load(deflection, pressure, slots, kink, hi, data, idata, cf, ci):
    """
    Load [N] at H and two Newton coordinates there, the better one first.

    One slot (a ``TireTable`` or a rest part), or the forward and aft parts of a
    ``SidedTable`` (slots 0, 1 at H >= H_k, 2, 3 below, as ``SidedTable._rolling_values``;
    ``slots`` 3: by the edges, forward the outer part (2) where its load share, its edge times
    p0·a·b_w, is the larger and the inner one's positive, aft (3) where it is the smaller).
    A coordinate is (dload/dt, t, anchored, base, span, inv_power): a part's own t, the other
    part's slope entering by the chain rule, dL/dt_other · dt_other/dH · dH/dt (NaN where t
    is held at a segment end and the other part still moves). The better one is the t that
    changes fastest with H among parts in contact, the one nearest its own onset, where the
    load is least linear in the other's t. One part: the second coordinate has slope NaN.
    """
    if slots == 3:
        inner = _slot_load(0, deflection, pressure, hi, data, idata, cf, ci)
        outer = _slot_load(2, deflection, pressure, hi, data, idata, cf, ci)
        fwd = outer if outer[0] > inner[0] and inner[0] > 0.0 else inner
        inner = _slot_load(1, deflection, pressure, hi, data, idata, cf, ci)
        outer = _slot_load(3, deflection, pressure, hi, data, idata, cf, ci)
        aft = outer if outer[0] < inner[0] else inner
    else:
        first = 2 if slots == 2 and deflection < kink else 0
        fwd = _slot_load(first, deflection, pressure, hi, data, idata, cf, ci)
        aft = fwd
        if slots == 2:
            aft = _slot_load(first + 1, deflection, pressure, hi, data, idata, cf, ci)
    value, slope, t, dt_dh, anchored, base, span, inv_power = fwd
    if slots == 1:
        return (value, (slope, t, anchored, base, span, inv_power),
                (math.nan, t, anchored, base, span, inv_power))
    a_value, a_slope, a_t, a_dt_dh, a_anchored, a_base, a_span, a_inv_power = aft
    f_slope = slope
    if a_slope != 0.0 and a_dt_dh != 0.0:
        f_slope = slope + a_slope * a_dt_dh / dt_dh if dt_dh > 0.0 else math.nan
    if slope != 0.0 and dt_dh != 0.0:
        a_slope = a_slope + slope * dt_dh / a_dt_dh if a_dt_dh > 0.0 else math.nan
    forward = (f_slope, t, anchored, base, span, inv_power)
    aft = (a_slope, a_t, a_anchored, a_base, a_span, a_inv_power)
    if a_anchored and a_dt_dh > dt_dh:
        return value + a_value, aft, forward
    return value + a_value, forward, aft


@jitable
def _kink(omega, pressure, consts):
    """H_k [m] of ``SidedTable.kink_deflection`` (``model.solve.structural_kink_cos_theta0``)."""
    wa = consts[_C_WA] * omega * omega
    pa = consts[_C_PA] * pressure
    offset = wa * (1.0 + pa / (1.0 + consts[_C_KA]))
    b = 2.0 * wa - 16.0
    s = (-b + math.sqrt(b * b + 96.0 * (1.0 + wa + offset))) / 48.0
    return consts[_C_A0] * (1.0 - 1.0 / math.sqrt(s))


@jitable
def _solve_point(target, omega, pressure, iterations, roles, consts, hi, hf, data, idata,
                 cf, ci):
    """
    One point of ``TireTable.deflection_for_load``: validate, clamp, bracket, solve, flag.

    Returns (H [m], flags). The bracket and every flag are the bisection's
    (``TireTable._deflection_for_load_bisection``); the answer is the root to
    range·2^-iterations, or where the load jumps across the target, the jump.
    """
    if not (math.isfinite(target) and math.isfinite(omega) and math.isfinite(pressure)
            and pressure >= 0.0):
        return math.nan, roles[_BIT_INVALID]
    flags = roles[_BIT_REVERSED] if omega < 0.0 else 0
    oa = abs(omega)
    oc = min(max(oa, consts[_C_O_MIN]), consts[_C_O_MAX])
    pc = min(max(pressure, consts[_C_P_MIN]), consts[_C_P_MAX])
    if oc != oa or pc != pressure:
        flags |= roles[_BIT_OUT]
    if target <= 0.0:
        flags |= roles[_BIT_NO_CONTACT]
    h_max = consts[_C_H_MAX]
    kink = -math.inf
    if oc == 0.0 and roles[_REST] >= 0:
        _setup_slot(0, roles[_REST], oc, pc, hi, hf, data, cf, ci)
        slots = 1
    else:
        _setup_slot(0, roles[_FWD_INNER], oc, pc, hi, hf, data, cf, ci)
        slots = 1
        if consts[_C_SIDED] != 0.0:
            slots = 2
            _setup_slot(1, roles[_AFT_INNER], oc, pc, hi, hf, data, cf, ci)
            _setup_slot(2, roles[_FWD_OUTER], oc, pc, hi, hf, data, cf, ci)
            _setup_slot(3, roles[_AFT_OUTER], oc, pc, hi, hf, data, cf, ci)
            if consts[_C_EDGE_RULE] != 0.0:
                slots = 3
            else:
                kink = _kink(oc, pc, consts)
    # The bracket: the onset (boundary 1 of the first part, clamped as ``_onset``) and H_max.
    a = min(cf[0, 4 + 3], h_max) if ci[0, 5] > 1 else h_max
    b = h_max
    f_b, c1, c2 = _load(b, pc, slots, kink, hi, data, idata, cf, ci)
    if target > f_b:
        return b, flags | roles[_BIT_OUT]
    f_a = _load(a, pc, slots, kink, hi, data, idata, cf, ci)[0]
    if target <= f_a:
        if target > 0.0:
            flags |= roles[_BIT_OUT]
        return a, flags
    n = min(max(iterations, 0), MAX_ITERATIONS)
    tol = math.ldexp(b - a, -n)
    # First iterate: the secant through both ends in b's coordinates (the load is near linear
    # in t, so it often lands in the root's piece), else Newton from b, else the midpoint.
    x = _secant(target, f_b, c1, f_a, a)
    if not a < x < b:
        x = _secant(target, f_b, c2, f_a, a)
    if not a < x < b:
        x = _newton(target, f_b, c1)
    if not a < x < b:
        x = 0.5 * (a + b)
    # Safeguard: every iterate stays inside the bracket, and where three in a row have not
    # halved it and the steps are not shrinking fourfold either (converging), a bisection step.
    width = b - a
    stalled = 0
    step = width
    for _ in range(4 * n + 8):
        f, c1, c2 = _load(x, pc, slots, kink, hi, data, idata, cf, ci)
        if f < target:
            a, f_a = x, f
        elif f == target:
            return x, flags
        else:
            b, f_b = x, f
        if b - a <= tol:
            return b, flags
        if b - a <= 0.5 * width:
            width = b - a
            stalled = 0
        else:
            stalled += 1
        far, f_far = (b, f_b) if f < target else (a, f_a)
        candidate, done = _propose(target, x, f, c1, far, f_far, a, b, tol)
        if not done and not a < candidate < b:
            candidate, done = _propose(target, x, f, c2, far, f_far, a, b, tol)
        if done:
            return candidate, flags
        if not a < candidate < b or (stalled >= 3
                                     and abs(candidate - x) > 0.25 * abs(step)):
            stalled = 0
            candidate = 0.5 * (a + b)
            if candidate <= a or candidate >= b:
                return b, flags
        step = candidate - x
        x = candidate
    return b, flags


@jitable
def _propose(target, x, f, coordinate, far, f_far, a, b, tol):
    """
    Return the next iterate from (x, f) in one coordinate: (H [m], converged).

    Newton; where it leaves [a, b], the secant to the bracket's far end. Converged where the
    step is at most ``tol`` (it may be below one ulp of H); the iterate is then clamped to
    [a, b].
    """
    candidate = _newton(target, f, coordinate)
    if abs(candidate - x) <= tol:
        return min(max(candidate, a), b), True
    candidate = _inside(candidate, a, b, tol)
    if a < candidate < b:
        return candidate, False
    candidate = _secant(target, f, coordinate, f_far, far)
    if abs(candidate - x) <= tol:
        return min(max(candidate, a), b), True
    return _inside(candidate, a, b, tol), False


@jitable
def _inside(candidate, a, b, tol):
    """
    Move an iterate that is on or within ``tol`` outside an end of [a, b] to ``tol`` inside.

    A root within one ulp of the onset (a load of 1e-8 N where the load grows like sqrt(H))
    maps onto the onset itself; one step ``tol`` inside then closes the bracket.
    """
    if a - tol <= candidate <= a:
        return a + tol
    if b <= candidate <= b + tol:
        return b - tol
    return candidate


@jitable
def _coordinate_of(deflection, anchored, base, span, inv_power):
    """Return t of H [m] on a segment map, extended past its ends (NaN below the origin)."""
    if span <= 0.0:
        return math.nan
    r = (deflection - base) / span
    if anchored:
        if r < 0.0:
            return math.nan
        return math.sqrt(r) if inv_power == 0.5 else r ** inv_power
    return r


@jitable
def _secant(target, f, coordinate, f_other, other):
    """Return the secant iterate through (t, f) and (other, f_other) in a coordinate, H [m]."""
    _slope, t, anchored, base, span, inv_power = coordinate
    t_other = _coordinate_of(other, anchored, base, span, inv_power)
    if f_other == f or not math.isfinite(t_other):
        return math.nan
    return _coordinate_map(t + (target - f) * (t - t_other) / (f - f_other), anchored, base,
                           span, inv_power)


@jitable
def _coordinate_map(t, anchored, base, span, inv_power):
    """H [m] at coordinate t of a segment map (NaN for t < 0 on an anchored one)."""
    if anchored:
        if t < 0.0:
            return math.nan
        return base + span * (t * t if inv_power == 0.5 else t ** (1.0 / inv_power))
    return base + span * t


@jitable
def _newton(target, f, coordinate):
    """Return the Newton iterate in a coordinate, as H [m] (NaN: no usable slope)."""
    slope, t, anchored, base, span, inv_power = coordinate
    if slope > 0.0 and math.isfinite(slope):
        return _coordinate_map(t + (target - f) / slope, anchored, base, span, inv_power)
    return math.nan


@jitable
def _work(hi):
    """Return per-slot work arrays (float, int) for the table's largest segment count."""
    segments = 1
    for q in range(hi.shape[0]):
        segments = max(segments, hi[q, _K])
    return (np.empty((_SLOTS, 4 + 3 * segments)),
            np.empty((_SLOTS, _CI_COLUMNS), dtype=np.int64))


def _solve_loop(targets, omegas, pressures, iterations, roles, consts, hi, hf, data, idata,
                out, out_flags):
    """Solve every point, in order, on this thread."""
    cf, ci = _work(hi)
    for n in range(targets.shape[0]):
        out[n], out_flags[n] = _solve_point(targets[n], omegas[n], pressures[n], iterations,
                                            roles, consts, hi, hf, data, idata, cf, ci)


def _solve_chunks(targets, omegas, pressures, iterations, roles, consts, hi, hf, data, idata,
                  out, out_flags):
    """Solve every point, ``CHUNK_POINTS`` at a time spread over the thread pool."""
    n = targets.shape[0]
    chunks = (n + CHUNK_POINTS - 1) // CHUNK_POINTS
    for c in prange(chunks):
        cf, ci = _work(hi)
        for k in range(c * CHUNK_POINTS, min(n, (c + 1) * CHUNK_POINTS)):
            out[k], out_flags[k] = _solve_point(targets[k], omegas[k], pressures[k],
                                                iterations, roles, consts, hi, hf, data, idata,
                                                cf, ci)


def _solve_one(target, omega, pressure, iterations, roles, consts, hi, hf, data, idata):
    """One point: (H [m], flags)."""
    cf, ci = _work(hi)
    return _solve_point(target, omega, pressure, iterations, roles, consts, hi, hf, data,
                        idata, cf, ci)


SOLVE_ONE = kernels.compiled(_solve_one)
SOLVE_LOOP = kernels.compiled(_solve_loop)
SOLVE_CHUNKS = kernels.compiled(_solve_chunks, parallel=True)


def steps(iterations):
    """Return ``iterations`` as the kernel takes it: an int in 0..MAX_ITERATIONS."""
    return min(max(int(iterations), 0), MAX_ITERATIONS)


def solve_one(packed, target, omega, pressure, iterations):
    """One point (Python floats): (H [m], flags int)."""
    return SOLVE_ONE(target, omega, pressure, steps(iterations), *packed.arrays())


def solve(packed, targets, omegas, pressures, iterations):
    """1-D float64 arrays of one length: (H [m], flags int64), the pool for a large batch."""
    n = targets.shape[0]
    out = np.empty(n)
    out_flags = np.empty(n, dtype=np.int64)
    args = (targets, omegas, pressures, steps(iterations), *packed.arrays(), out, out_flags)
    if n >= PARALLEL_MIN_POINTS:
        with kernels.POOL_LOCK:
            SOLVE_CHUNKS(*args)
    else:
        SOLVE_LOOP(*args)
    return out, out_flags


def available():
    """Tell whether the compiled inverse is in use."""
    return SOLVE_ONE is not None
