"""
Compiled lookup loop (numba), the same arithmetic as ``GridPart.point`` for every point.

numba is optional: without it (``KERNEL is None``) lookups use the numpy path of ``grid.py``,
which gives the same numbers, about 10x slower in batches. ``cache=True`` keeps the compiled
code in ``__pycache__`` so only the first process after an install pays the compile (~2 s for
the serial loop, ~3 s more for the parallel one, compiled on the first large batch).

A large batch is split into chunks run on numba's thread pool (``PARALLEL_KERNEL``): each point
is independent and the loop waits on memory (4 cell corners of a 17 MB table per random point),
so two cores give about twice the points per second. Small batches and single points stay on
the serial loop: starting the pool costs more than they take.

The inverse, ``deflection_for_load``, has loops of its own (``inverse_kernel``) on the same
per-point arithmetic, sharing ``jitable`` and the pool's lock from here.
"""

import math
import os
import threading

try:  # pragma: no cover - exercised by whichever environment runs the tests
    if os.environ.get('TIRE_SHELL_NO_NUMBA'):
        raise ImportError('disabled by TIRE_SHELL_NO_NUMBA')
    import numba
    from numba.extending import register_jitable as jitable
    prange = numba.prange
except ImportError:  # pragma: no cover
    numba = None
    prange = range

    def jitable(fn):
        return fn

# Batches at least this long go to the thread pool (below it the serial loop is as fast).
PARALLEL_MIN_POINTS = 8192
# Points per chunk of a parallel batch: large enough that scheduling is negligible.
CHUNK_POINTS = 4096
# numba's default (workqueue) thread pool must not be entered from two threads at once: every
# parallel kernel (this lookup's, ``inverse_kernel``'s) runs under this one lock.
POOL_LOCK = threading.Lock()


@jitable
def _corner_rows(node, weight, t, seg, count, offset, rows, node_t0, node_scale):
    """
    One cell corner's share of a point: rows (b, b + 1, c) of ``values`` and their weights.

    Inside the node's column of rows: linear between rows b and b + 1 (c = b + 1, weight 0).
    Below its first row (a < 0): the quadratic through rows b, b + 1, b + 2 (see GridPart),
    f0 + a (f1 - f0) + q (f2 - 2 f1 + f0) with q = a (a - 1) / 2, regrouped by row.
    """
    u = (t - node_t0[node, seg]) * node_scale[node, seg] * (count - 1)
    m = int(math.floor(u))
    if m < 0:
        m = 0
    elif m > count - 2:
        m = count - 2
    a = u - m
    if a > 1.0:
        a = 1.0
    base = node * rows + offset + m
    if a < 0.0:
        q = 0.5 * a * (a - 1.0)
        return base, weight * (1.0 - a + q), weight * (a - 2.0 * q), weight * q, base + 2
    wa = weight * a
    return base, weight - wa, wa, 0.0, base + 1


@jitable
def _lookup_range(start, stop, om, hh, pp, o_min, o_inv, n_o, p_min, p_inv, n_p, h_min, h_max,
                  bounds, slopes, node_t0, node_scale, inv_power, anchored, seg_nodes, offsets,
                  rows, values, cell_flags, scaled, out, out_flags):
    """Interpolate points ``start:stop`` (clamped, valid) into ``out`` (N, F), ``out_flags``."""
    n_fields = values.shape[1]
    segments = seg_nodes.shape[0]
    for n in range(start, stop):
        omega, deflection, pressure = om[n], hh[n], pp[n]
        x = (omega - o_min) * o_inv
        i = min(int(x), max(n_o - 2, 0))
        fo = x - i
        y = (pressure - p_min) * p_inv
        j = min(int(y), max(n_p - 2, 0))
        fp = y - j
        i1 = min(i + 1, n_o - 1)
        j1 = min(j + 1, n_p - 1)
        fo2 = fo * fo
        fo3 = fo2 * fo
        h00 = 2.0 * fo3 - 3.0 * fo2 + 1.0
        h10 = fo3 - 2.0 * fo2 + fo
        h01 = 3.0 * fo2 - 2.0 * fo3
        h11 = fo3 - fo2
        k00 = i * n_p + j
        k01 = i * n_p + j1
        k10 = i1 * n_p + j
        k11 = i1 * n_p + j1
        seg = 0
        lo = h_min
        origin = h_min
        hi = h_max
        prev = h_min
        for k in range(1, segments):
            b_lo = h00 * bounds[k00, k] + h10 * slopes[k00, k] + h01 * bounds[k10, k] \
                + h11 * slopes[k10, k]
            b_hi = h00 * bounds[k01, k] + h10 * slopes[k01, k] + h01 * bounds[k11, k] \
                + h11 * slopes[k11, k]
            raw = b_lo + fp * (b_hi - b_lo)
            bk = raw
            if raw < prev:
                bk = prev
            elif raw > hi:
                bk = hi
            if deflection >= bk:
                seg = k
                lo = bk
                origin = raw if raw < bk else bk
            else:
                hi = bk
                break
            prev = bk
        if anchored[seg]:
            span = hi - origin
            r = (deflection - origin) / span if span > 0.0 else 0.0
            r = min(max(r, 0.0), 1.0)
            t = math.sqrt(r) if inv_power[seg] == 0.5 else r ** inv_power[seg]
        else:
            span = hi - lo
            r = (deflection - lo) / span if span > 0.0 else 0.0
            t = min(max(r, 0.0), 1.0)
        count = seg_nodes[seg]
        offset = offsets[seg]
        go = 1.0 - fo
        gp = 1.0 - fp
        b0, u0, v0, w0, c0 = _corner_rows(k00, go * gp, t, seg, count, offset, rows, node_t0,
                                          node_scale)
        b1, u1, v1, w1, c1 = _corner_rows(k01, go * fp, t, seg, count, offset, rows, node_t0,
                                          node_scale)
        b2, u2, v2, w2, c2 = _corner_rows(k10, fo * gp, t, seg, count, offset, rows, node_t0,
                                          node_scale)
        b3, u3, v3, w3, c3 = _corner_rows(k11, fo * fp, t, seg, count, offset, rows, node_t0,
                                          node_scale)
        # One pass over the fields, one store each: the 12 rows are independent loads.
        for f in range(n_fields):
            acc = (u0 * values[b0, f] + v0 * values[b0 + 1, f] + w0 * values[c0, f]
                   + u1 * values[b1, f] + v1 * values[b1 + 1, f] + w1 * values[c1, f]
                   + u2 * values[b2, f] + v2 * values[b2 + 1, f] + w2 * values[c2, f]
                   + u3 * values[b3, f] + v3 * values[b3 + 1, f] + w3 * values[c3, f])
            out[n, f] = acc * pressure if scaled[f] else acc
        out_flags[n] = cell_flags[b0] | cell_flags[b1] | cell_flags[b2] | cell_flags[b3]


def _lookup_loop(om, hh, pp, o_min, o_inv, n_o, p_min, p_inv, n_p, h_min, h_max, bounds,
                 slopes, node_t0, node_scale, inv_power, anchored, seg_nodes, offsets, rows,
                 values, cell_flags, scaled, out, out_flags):
    """Interpolate every point, in order, on this thread."""
    _lookup_range(0, om.shape[0], om, hh, pp, o_min, o_inv, n_o, p_min, p_inv, n_p, h_min,
                  h_max, bounds, slopes, node_t0, node_scale, inv_power, anchored, seg_nodes,
                  offsets, rows, values, cell_flags, scaled, out, out_flags)


def _lookup_chunks(om, hh, pp, o_min, o_inv, n_o, p_min, p_inv, n_p, h_min, h_max, bounds,
                   slopes, node_t0, node_scale, inv_power, anchored, seg_nodes, offsets, rows,
                   values, cell_flags, scaled, out, out_flags):
    """Interpolate every point, ``CHUNK_POINTS`` at a time spread over the thread pool."""
    n = om.shape[0]
    chunks = (n + CHUNK_POINTS - 1) // CHUNK_POINTS
    for c in prange(chunks):
        _lookup_range(c * CHUNK_POINTS, min(n, (c + 1) * CHUNK_POINTS), om, hh, pp, o_min,
                      o_inv, n_o, p_min, p_inv, n_p, h_min, h_max, bounds, slopes, node_t0,
                      node_scale, inv_power, anchored, seg_nodes, offsets, rows, values,
                      cell_flags, scaled, out, out_flags)


def _clamp_loop(om, hh, pp, o_min, o_max, h_min, h_max, p_min, p_max, reversed_flag, out_flag,
                invalid_flag, oc, hc, pc, flags, invalid):
    """
    Validate and clamp raw inputs in one pass: the numpy code of ``TireTable._clamp_arrays``.

    Invalid points (NaN/Inf, H < 0, p0 < 0) get the grid's lower corner and only
    ``invalid_flag``; Ω < 0 is looked up as |Ω| with ``reversed_flag``; anything clamped gets
    ``out_flag``.
    """
    for n in range(om.shape[0]):
        o, h, p = om[n], hh[n], pp[n]
        if not (math.isfinite(o) and math.isfinite(h) and math.isfinite(p)
                and h >= 0.0 and p >= 0.0):
            invalid[n] = True
            oc[n], hc[n], pc[n] = o_min, h_min, p_min
            flags[n] = invalid_flag
            continue
        invalid[n] = False
        f = reversed_flag if o < 0.0 else 0
        o = abs(o)
        if o > o_max or o < o_min or h > h_max or h < h_min or p > p_max or p < p_min:
            f |= out_flag
        oc[n] = min(max(o, o_min), o_max)
        hc[n] = min(max(h, h_min), h_max)
        pc[n] = min(max(p, p_min), p_max)
        flags[n] = f


KERNEL = None
PARALLEL_KERNEL = None
CLAMP_KERNEL = None
if numba is not None:  # pragma: no cover
    KERNEL = numba.njit(cache=True, nogil=True, error_model='numpy')(_lookup_loop)
    PARALLEL_KERNEL = numba.njit(cache=True, nogil=True, error_model='numpy',
                                 parallel=True)(_lookup_chunks)
    CLAMP_KERNEL = numba.njit(cache=True, nogil=True, error_model='numpy')(_clamp_loop)


def run(part, scaled, omega, deflection, pressure, out, out_flags, kernel=None):
    """Run the loop (compiled if available) for one ``GridPart`` over 1-D clamped inputs."""
    args = (omega, deflection, pressure, part.o_min, part.o_inv, part.n_o, part.p_min,
            part.p_inv, part.n_p, part.h_min, part.h_max, part.flat_bounds, part.flat_slopes,
            part.node_t0, part.node_scale, part.inv_power, part.sqrt_arr, part.nodes_arr,
            part.offsets, part.rows, part.flat_values, part.cell_flags, scaled, out, out_flags)
    if kernel is not None:
        kernel(*args)
    elif PARALLEL_KERNEL is not None and omega.shape[0] >= PARALLEL_MIN_POINTS:
        with POOL_LOCK:
            PARALLEL_KERNEL(*args)
    else:
        (KERNEL or _lookup_loop)(*args)


def threads():
    """Threads a parallel batch runs on (1 without numba)."""
    return numba.get_num_threads() if numba is not None else 1


def available():
    """Tell whether the compiled loop is in use."""
    return KERNEL is not None


__all__ = ['available', 'CHUNK_POINTS', 'CLAMP_KERNEL', 'jitable', 'KERNEL', 'PARALLEL_KERNEL',
           'PARALLEL_MIN_POINTS', 'POOL_LOCK', 'run', 'threads']
