"""
Compiled lookup loop (numba), the same arithmetic as ``GridPart.point`` for every point.

numba is optional: without it (``KERNEL is None``) lookups use the numpy path of ``grid.py``,
which gives the same numbers, about 10x slower in batches. ``cache=True`` keeps the compiled
code in ``__pycache__`` so only the first process after an install pays the compile (~2 s).
"""

import math
import os

import numpy as np

try:  # pragma: no cover - exercised by whichever environment runs the tests
    if os.environ.get('TIRE_SHELL_NO_NUMBA'):
        raise ImportError('disabled by TIRE_SHELL_NO_NUMBA')
    import numba
except ImportError:  # pragma: no cover
    numba = None


def _lookup_loop(om, hh, pp, o_min, o_inv, n_o, p_min, p_inv, n_p, h_min, h_max, bounds,
                 slopes, node_t0, node_scale, inv_power, anchored, seg_nodes, offsets, rows,
                 values, cell_flags, scaled, out, out_flags):
    """Interpolate every point (clamped, valid inputs) into ``out`` (N, F) and ``out_flags``."""
    n_fields = values.shape[1]
    segments = seg_nodes.shape[0]
    for n in range(om.shape[0]):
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
        steps = count - 1
        offset = offsets[seg]
        go = 1.0 - fo
        gp = 1.0 - fp
        for f in range(n_fields):
            out[n, f] = 0.0
        flags = 0
        for c in range(4):
            if c == 0:
                node, weight = k00, go * gp
            elif c == 1:
                node, weight = k01, go * fp
            elif c == 2:
                node, weight = k10, fo * gp
            else:
                node, weight = k11, fo * fp
            u = (t - node_t0[node, seg]) * node_scale[node, seg] * steps
            m = int(math.floor(u))
            if m < 0:
                m = 0
            elif m > count - 2:
                m = count - 2
            a = u - m
            if a > 1.0:
                a = 1.0
            base = node * rows + offset + m
            flags |= cell_flags[base]
            if a < 0.0:
                # Below the node's first row: quadratic extrapolation (see GridPart).
                q = 0.5 * a * (a - 1.0)
                for f in range(n_fields):
                    f0 = values[base, f]
                    f1 = values[base + 1, f]
                    f2 = values[base + 2, f]
                    out[n, f] += weight * (f0 + a * (f1 - f0) + q * (f2 - 2.0 * f1 + f0))
            else:
                wa = weight * a
                wb = weight - wa
                for f in range(n_fields):
                    out[n, f] += wb * values[base, f] + wa * values[base + 1, f]
        for f in range(n_fields):
            if scaled[f]:
                out[n, f] *= pressure
        out_flags[n] = flags


KERNEL = None
if numba is not None:  # pragma: no cover
    KERNEL = numba.njit(cache=True, nogil=True, error_model='numpy')(_lookup_loop)


def run(part, scaled, omega, deflection, pressure, out, out_flags, kernel=None):
    """Run the loop (compiled if available) for one ``GridPart`` over 1-D clamped inputs."""
    fn = kernel or KERNEL or _lookup_loop
    fn(omega, deflection, pressure, part.o_min, part.o_inv, part.n_o, part.p_min, part.p_inv,
       part.n_p, part.h_min, part.h_max, part.flat_bounds, part.flat_slopes, part.node_t0,
       part.node_scale, part.inv_power, part.sqrt_arr, part.nodes_arr, part.offsets,
       part.rows, part.flat_values, part.cell_flags, scaled, out, out_flags)


def available():
    """Tell whether the compiled loop is in use."""
    return KERNEL is not None


__all__ = ['available', 'KERNEL', 'np', 'run']
