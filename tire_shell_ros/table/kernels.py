"""
Compiled lookup loop (numba), and the per-point arithmetic it shares with ``GridPart.point``.

numba is optional: without it (``KERNEL is None``) lookups use the numpy path of ``grid.py``,
which gives the same numbers, about 10x slower in batches. ``cache=True`` keeps the compiled
code in ``__pycache__`` so only the first process after an install pays the compile (~2 s for
the serial loop, ~3 s more for the parallel one, compiled on the first large batch).

A large batch is split into chunks run on numba's thread pool (``PARALLEL_KERNEL``): each point
is independent and the loop waits on memory (4 cell corners of a 17 MB table per random point),
so two cores give about twice the points per second. Small batches and single points stay on
the serial loop: starting the pool costs more than they take.

The inverse, ``deflection_for_load``, has loops of its own (``inverse_kernel``) on the same
per-point functions (``cell``, ``boundary``, ``corner_rows``), sharing ``jitable`` and the
pool's lock from here.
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


# ---------------------------------------------------------------- one point's arithmetic
# One copy of the per-point arithmetic for the three places that evaluate a table one point at
# a time: ``GridPart.point`` (``jitable`` functions are plain Python when Python calls them),
# the lookup loop below and the inverse's loops (``inverse_kernel``), into which numba compiles
# them. numba's cache keys a compiled loop on its own file only: after editing one of these,
# clear ``__pycache__`` before running ``inverse_kernel`` from a source tree (an install writes
# fresh files, which recompiles every loop).


@jitable
def hermite(fo):
    """
    Cubic Hermite weights at the fraction ``fo`` along Ω of a cell (scalars or numpy arrays).

    In order, the weights of B(Ω_i), ΔΩ·dB/dΩ(Ω_i), B(Ω_i+1), ΔΩ·dB/dΩ(Ω_i+1): exact for the
    Ω² dependence of the onset, where linear interpolation in Ω is not.
    """
    fo2 = fo * fo
    fo3 = fo2 * fo
    return 2.0 * fo3 - 3.0 * fo2 + 1.0, fo3 - 2.0 * fo2 + fo, 3.0 * fo2 - 2.0 * fo3, fo3 - fo2


@jitable
def cell(omega, pressure, o_min, o_inv, n_o, p_min, p_inv, n_p):
    """
    Locate a clamped point in a part's uniform (Ω, p0) axes: its cell's corners and weights.

    Returns ``(nodes, weights, h_weights, fp)``: the flat node indices i·n_p + j of the
    corners (i, j), (i, j + 1), (i + 1, j), (i + 1, j + 1) (a one-node axis repeats its node),
    their bilinear weights, ``hermite`` at the fraction along Ω and the fraction fp along p0
    (both for ``boundary``).
    """
    x = (omega - o_min) * o_inv
    i = min(int(x), max(n_o - 2, 0))
    fo = x - i
    y = (pressure - p_min) * p_inv
    j = min(int(y), max(n_p - 2, 0))
    fp = y - j
    i1 = min(i + 1, n_o - 1)
    j1 = min(j + 1, n_p - 1)
    go = 1.0 - fo
    gp = 1.0 - fp
    return ((i * n_p + j, i * n_p + j1, i1 * n_p + j, i1 * n_p + j1),
            (go * gp, go * fp, fo * gp, fo * fp), hermite(fo), fp)


@jitable
def boundary(h_weights, fp, b00, s00, b01, s01, b10, s10, b11, s11):
    """
    One segment boundary [m] at a point, unclamped: cubic Hermite in Ω, then linear in p0.

    ``b..`` and ``s..`` are the boundary and its Ω slope (times ΔΩ) at the corners of ``cell``,
    in its order; ``h_weights`` its Hermite weights. Scalars or numpy arrays.
    """
    h00, h10, h01, h11 = h_weights
    b_lo = h00 * b00 + h10 * s00 + h01 * b10 + h11 * s10
    b_hi = h00 * b01 + h10 * s01 + h01 * b11 + h11 * s11
    return b_lo + fp * (b_hi - b_lo)


@jitable
def segment_row(t, t0, scale, count):
    """
    Row m (0..count - 2) of a corner node's segment at coordinate t, and the fraction past it.

    Returns (m, a, held): the node's rows sit at uniform steps of t from its own t0 (``grid``),
    ``scale`` = 1/(1 - t0); a < 0 below the first row (an onset under H = 0), held at 1 past
    the last row (``held`` True).
    """
    u = (t - t0) * scale * (count - 1)
    m = int(math.floor(u))
    if m < 0:
        m = 0
    elif m > count - 2:
        m = count - 2
    a = u - m
    if a > 1.0:
        return m, 1.0, True
    return m, a, False


@jitable
def corner_rows(node, weight, t, count, offset, rows, t0, scale):
    """
    One cell corner's share of a point: rows (b, b + 1, c) of ``values`` and their weights.

    Returns (b, w_b, w_b1, w_c, c, a, held), the last two those of ``segment_row``. Inside
    the node's column of rows: linear between rows b and b + 1 (c = b + 1, weight 0). Below
    its first row (a < 0): the quadratic through rows b, b + 1, b + 2 (see GridPart),
    f0 + a (f1 - f0) + q (f2 - 2 f1 + f0) with q = a (a - 1) / 2, regrouped by row.
    """
    m, a, held = segment_row(t, t0, scale, count)
    base = node * rows + offset + m
    if a < 0.0:
        q = 0.5 * a * (a - 1.0)
        return (base, weight * (1.0 - a + q), weight * (a - 2.0 * q), weight * q, base + 2, a,
                held)
    wa = weight * a
    return base, weight - wa, wa, 0.0, base + 1, a, held


@jitable
def _lookup_range(start, stop, om, hh, pp, o_min, o_inv, n_o, p_min, p_inv, n_p, h_min, h_max,
                  bounds, slopes, node_t0, node_scale, inv_power, anchored, seg_nodes, offsets,
                  rows, values, cell_flags, scaled, out, out_flags):
    """Interpolate points ``start:stop`` (clamped, valid) into ``out`` (N, F), ``out_flags``."""
    n_fields = values.shape[1]
    segments = seg_nodes.shape[0]
    for n in range(start, stop):
        deflection, pressure = hh[n], pp[n]
        (k00, k01, k10, k11), (w00, w01, w10, w11), h_weights, fp = cell(
            om[n], pressure, o_min, o_inv, n_o, p_min, p_inv, n_p)
        # The segment of H, each inner boundary clamped to [previous one, H_max] as it comes
        # (the segments stay ordered); origin: the segment's lower boundary before that clamp
        # where it lies below (a root map starts at an onset under H = 0). Inline, not a
        # function: as one, numba's loop ran ~25 % slower.
        seg = 0
        lo = h_min
        origin = h_min
        hi = h_max
        prev = h_min
        for k in range(1, segments):
            raw = boundary(h_weights, fp, bounds[k00, k], slopes[k00, k], bounds[k01, k],
                           slopes[k01, k], bounds[k10, k], slopes[k10, k], bounds[k11, k],
                           slopes[k11, k])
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
        b0, u0, v0, w0, c0, _a0, _held0 = corner_rows(k00, w00, t, count, offset, rows,
                                                      node_t0[k00, seg], node_scale[k00, seg])
        b1, u1, v1, w1, c1, _a1, _held1 = corner_rows(k01, w01, t, count, offset, rows,
                                                      node_t0[k01, seg], node_scale[k01, seg])
        b2, u2, v2, w2, c2, _a2, _held2 = corner_rows(k10, w10, t, count, offset, rows,
                                                      node_t0[k10, seg], node_scale[k10, seg])
        b3, u3, v3, w3, c3, _a3, _held3 = corner_rows(k11, w11, t, count, offset, rows,
                                                      node_t0[k11, seg], node_scale[k11, seg])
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


def compiled(fn, parallel=False):
    """
    Return loop ``fn`` compiled as every loop of the package is, or None without numba.

    Cached on disk (``cache=True``), releasing the GIL while it runs (``nogil``: other threads
    go on), numpy's error model (a division by zero gives inf or nan, not a check per
    division); ``parallel`` for a ``prange`` loop on the thread pool (run it under POOL_LOCK).
    """
    if numba is None:
        return None
    return numba.njit(cache=True, nogil=True, error_model='numpy', parallel=parallel)(fn)


KERNEL = compiled(_lookup_loop)
PARALLEL_KERNEL = compiled(_lookup_chunks, parallel=True)
CLAMP_KERNEL = compiled(_clamp_loop)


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


__all__ = ['available', 'boundary', 'cell', 'CHUNK_POINTS', 'CLAMP_KERNEL', 'compiled',
           'corner_rows', 'hermite', 'jitable', 'KERNEL', 'PARALLEL_KERNEL',
           'PARALLEL_MIN_POINTS', 'POOL_LOCK', 'run', 'segment_row', 'threads']
