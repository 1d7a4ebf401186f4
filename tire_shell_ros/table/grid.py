"""
The interpolation engine: one tabulated part of a table over (Ω, H, p0), in numpy.

A part stores node values on uniform axes of wheel speed Ω and inflation pressure p0. The
deflection axis is not one uniform axis: at each (Ω, p0) node it is cut at the *boundaries*
(0, the onsets of the part's layout, H_max; see ``build``) into segments, and each segment has
its own uniform local coordinate t in [0, 1]:

- ``linear``: H = lo + (hi - lo)·t (the no-contact range, where fields are smooth in H);
- ``sqrt``: H = origin + (hi - origin)·t², i.e. t = sqrt((H - origin)/(hi - origin)), the
  origin being the segment's unclamped lower boundary (an onset, or below it the viscous law's
  virtual onset). Just above an onset the patch edges and the load grow like sqrt(H - origin):
  in t they are smooth, so linear interpolation in t meets the accuracy goal with few nodes
  where a plain H grid cannot. A node's rows start at its own t0 = t(first row), below H = 0
  where the onset is (``ROWS_BELOW``).

Lookup finds the cell arithmetically (uniform axes, precomputed strides), interpolates the
boundaries at (Ω, p0) (cubic Hermite in Ω, exact for the Ω² dependence of the onset, linear in
p0), picks the segment, and interpolates every stored field trilinearly in (Ω, t, p0) with the
8 corner rows of one C-contiguous (cells, fields) array. Flags are never interpolated: each cell
carries the OR of its 8 corner flags. One point at a time (``GridPart.point``) it runs the
per-point functions of ``kernels`` as plain Python, the ones the compiled loops run.
"""

import numpy as np

from tire_shell_ros.model.flags import Flag
from tire_shell_ros.table import kernels

# Segment coordinate maps: t = ((H - origin)/(hi - origin))**(1/power).
SEGMENT_MAPS = {'linear': 1, 'sqrt': 2, 'root3': 3, 'root4': 4}
_OUT = int(Flag.OUT_OF_TABLE)
_INVALID = int(Flag.INPUT_INVALID)
_REVERSED = int(Flag.REVERSED_ROTATION)
_NO_CONTACT = int(Flag.NO_CONTACT)
# Points per chunk of a batch lookup: the (chunk, fields) temporaries stay in cache.
CHUNK = 16384
# A sqrt segment whose lower boundary (an onset) lies below the table's lowest deflection
# starts its rows there, down to this fraction of the deflection range below it (the model
# solves H < 0 as cos θ0 > 1): the rows then begin at the onset itself, where the fields
# start, instead of extrapolating below a first row at H = 0.
ROWS_BELOW = 0.05


def uniform_axis(start, stop, count):
    """Return ``count`` uniform nodes from ``start`` to ``stop`` (both included)."""
    return np.linspace(float(start), float(stop), int(count))


def node_deflections(boundaries, lower, upper, segment_nodes, segment_maps, *,
                     return_coordinates=False):
    """
    Deflections [m] of every node row, shape (n_omega, n_p, rows).

    Parameters
    ----------
    boundaries : ndarray, shape (n_omega, n_p, K + 1)
        The segment boundaries as ``GridPart`` stores them: unclamped (an onset may be below
        H = 0: contact at any deflection), the first the lowest deflection and the last the
        highest. A ``sqrt`` segment's coordinate starts at its unclamped lower boundary.
    lower, upper : ndarray, shape (n_omega, n_p, K)
        Deflection at which each segment's first and last node is evaluated [m] (the contact
        side and the no-contact side of an onset, a bisection tolerance apart).
    segment_nodes : sequence of int
        Nodes per segment (>= 2).
    segment_maps : sequence of str
        ``'linear'`` or ``'sqrt'`` per segment.
    return_coordinates : bool
        Also return each row's nominal segment coordinate t (the one ``GridPart`` assigns to
        it) and the t of the deflection actually evaluated, which differ at a guarded end.

    """
    starts, ordered = row_starts(boundaries)
    columns, nominal, evaluated = [], [], []
    for k, (count, kind) in enumerate(zip(segment_nodes, segment_maps)):
        tau = np.linspace(0.0, 1.0, int(count))
        lo, hi = lower[..., k:k + 1], upper[..., k:k + 1]
        power = SEGMENT_MAPS[kind]
        if power == 1:
            H = lo + (hi - lo) * tau
            columns.append(H)
            nominal.append(np.broadcast_to(tau, H.shape))
            evaluated.append(np.broadcast_to(tau, H.shape))
            continue
        b_lo, b_hi = starts[..., k:k + 1], ordered[..., k + 1:k + 2]
        origin = np.minimum(boundaries[..., k:k + 1], b_lo)
        t0, span = _root_start(origin, b_lo, b_hi, power)
        t0 = np.minimum(t0, 1.0)
        t = t0 + (1.0 - t0) * tau
        H = np.clip(origin + span * t**power, lo, hi)
        columns.append(H)
        nominal.append(t)
        with np.errstate(divide='ignore', invalid='ignore'):
            t_eval = np.where(span > 0.0, (np.maximum(H - origin, 0.0) / span)**(1.0 / power),
                              t)
        evaluated.append(t_eval)
    H = np.concatenate(columns, axis=-1)
    if not return_coordinates:
        return H
    return H, np.concatenate(nominal, axis=-1), np.concatenate(evaluated, axis=-1)


def move_end_rows(values, nominal, evaluated, segment_nodes):
    """
    Shift each segment's end rows from the t evaluated to the t ``GridPart`` assigns them.

    An end node is evaluated a guard (~1e-10·a0) inside its segment, which in a sqrt coordinate
    is a t offset of ~sqrt(guard/span), not negligible where a field grows like t from 0:
    extrapolate linearly in t from the row and its neighbour (in place, values (.., rows, F)).
    """
    start = 0
    for count in segment_nodes:
        for end, other in ((start, start + 1), (start + count - 1, start + count - 2)):
            t_e, t_n, t_o = evaluated[..., end], nominal[..., end], evaluated[..., other]
            with np.errstate(divide='ignore', invalid='ignore'):
                w = np.where((t_e != t_n) & (t_o != t_e), (t_n - t_e) / (t_o - t_e), 0.0)
            values[..., end, :] += w[..., None] * (values[..., other, :] - values[..., end, :])
        start += count


def row_starts(boundaries):
    """
    Deflection [m] of each segment's first row as the grid assigns it, shape (..., K).

    The running maximum of the boundaries, clamped to the deflection range, except that
    segments above the first start at the running maximum of their own lower boundaries only,
    clamped below at ``ROWS_BELOW`` of the range under the lowest deflection.
    """
    b = np.asarray(boundaries, dtype=float)
    h_lo, h_hi = float(b.reshape(-1, b.shape[-1])[0, 0]), float(b.reshape(-1, b.shape[-1])[0, -1])
    ordered = np.maximum.accumulate(np.clip(b, h_lo, h_hi), axis=-1)
    floor = h_lo - ROWS_BELOW * (h_hi - h_lo)
    inner = np.maximum.accumulate(np.clip(b[..., 1:-1], floor, h_hi), axis=-1)
    return np.concatenate([ordered[..., :1], inner], axis=-1), ordered


def _root_start(origin, lo, hi, power):
    """Return t0 = t(lo) with t = ((H - origin)/(hi - origin))**(1/power), and hi - origin."""
    span = hi - origin
    with np.errstate(divide='ignore', invalid='ignore'):
        t0 = np.where(span > 0.0, (np.maximum(lo - origin, 0.0) / span)**(1.0 / power), 0.0)
    return t0, span


def clamp_numpy(om, H, p, o_min, o_max, h_min, h_max, p_min, p_max, reversed_flag, out_flag,
                invalid_flag):
    """``kernels._clamp_loop`` in numpy: (clamped Ω, H, p0, flags, invalid) of 1-D inputs."""
    with np.errstate(invalid='ignore'):
        invalid = ~(np.isfinite(om) & np.isfinite(H) & np.isfinite(p) & (H >= 0.0)
                    & (p >= 0.0))
    flags = np.where(om < 0.0, reversed_flag, 0).astype(np.int64)
    oa = np.abs(om)
    oc = np.clip(oa, o_min, o_max)
    hc = np.clip(H, h_min, h_max)
    pc = np.clip(p, p_min, p_max)
    flags |= np.where((oc != oa) | (hc != H) | (pc != p), out_flag, 0)
    if invalid.any():
        oc = np.where(invalid, o_min, oc)
        hc = np.where(invalid, h_min, hc)
        pc = np.where(invalid, p_min, pc)
        flags = np.where(invalid, invalid_flag, flags)
    return oc, hc, pc, flags, invalid


def fill_empty_no_contact(values, flags, n_free):
    """
    Give nodes with contact at every H (onset <= 0) genuine no-contact rows.

    Their no-contact segment is empty, but a query in a neighbouring cell's no-contact range
    still interpolates from them: fill their rows with the first contact row's values, the
    patch fields (those that are exactly 0 at every solved no-contact node: load, edges, ...)
    set to 0, and NO_CONTACT added to the flags.
    """
    no_contact = (flags & _NO_CONTACT) != 0
    free_rows = no_contact[:, :, :n_free]
    genuine = free_rows.all(axis=-1)
    empty = ~genuine
    if not empty.any() or not genuine.any():
        return
    samples = values[:, :, :n_free][genuine]
    patch = np.all(samples == 0.0, axis=(0,))
    patch = np.all(patch, axis=0) if patch.ndim > 1 else patch
    first = values[:, :, n_free][empty]
    filled = np.where(patch, 0.0, first)
    values[:, :, :n_free][empty] = filled[:, None, :]
    flags[:, :, :n_free][empty] = (flags[:, :, n_free][empty] | _NO_CONTACT)[:, None]


class GridPart:
    """
    One tabulated part: node arrays plus the precomputed lookup machinery.

    Parameters
    ----------
    omega_nodes, pressure_nodes : ndarray
        Uniform axes [rad/s], [Pa], at least 2 nodes each, increasing.
    boundaries : ndarray, shape (n_omega, n_p, K + 1)
        Deflection segment boundaries [m]; the first is the table's lowest deflection and the
        last its highest, the same at every node.
    segment_nodes, segment_maps : sequence
        Nodes and coordinate map of each of the K segments.
    values : ndarray, shape (n_omega, n_p, rows, n_fields)
        Node values of the interpolated fields, rows = sum(segment_nodes).
    flags : ndarray of int64, shape (n_omega, n_p, rows)
        Node flags (``model.flags.Flag`` masks).

    """

    def __init__(self, omega_nodes, pressure_nodes, boundaries, segment_nodes, segment_maps,
                 values, flags):
        self.omega_nodes = np.asarray(omega_nodes, dtype=float)
        self.pressure_nodes = np.asarray(pressure_nodes, dtype=float)
        self.boundaries = np.ascontiguousarray(boundaries, dtype=float)
        self.segment_nodes = tuple(int(n) for n in segment_nodes)
        self.segment_maps = tuple(segment_maps)
        self.values = np.ascontiguousarray(values, dtype=float)
        self.flags = np.ascontiguousarray(flags, dtype=np.int64)
        n_o, n_p = self.omega_nodes.size, self.pressure_nodes.size
        self.n_fields = self.values.shape[-1]
        self.rows = sum(self.segment_nodes)
        self.segments = len(self.segment_nodes)
        self.o_min, self.o_max = float(self.omega_nodes[0]), float(self.omega_nodes[-1])
        self.p_min, self.p_max = float(self.pressure_nodes[0]), float(self.pressure_nodes[-1])
        # A degenerate axis (one repeated value, e.g. the rest part at Ω = 0) has step 0.
        self.o_step = (self.o_max - self.o_min) / (n_o - 1)
        self.p_step = (self.p_max - self.p_min) / (n_p - 1)
        self.o_inv = 1.0 / self.o_step if self.o_step > 0 else 0.0
        self.p_inv = 1.0 / self.p_step if self.p_step > 0 else 0.0
        self.n_o, self.n_p = n_o, n_p
        self.h_min = float(self.boundaries[0, 0, 0])
        self.h_max = float(self.boundaries[0, 0, -1])
        # Strides of the flattened (n_o, n_p, rows) cell index.
        self.s_o = n_p * self.rows
        self.s_p = self.rows
        self.flat_values = self.values.reshape(-1, self.n_fields)
        offsets = np.concatenate([[0], np.cumsum(self.segment_nodes)[:-1]]).astype(np.int64)
        self.offsets = offsets
        self.offsets_list = offsets.tolist()
        self.nodes_arr = np.asarray(self.segment_nodes, dtype=np.int64)
        powers = np.asarray([SEGMENT_MAPS[m] for m in self.segment_maps], dtype=float)
        self.sqrt_arr = powers > 1.0          # anchored at the (unclamped) onset
        self.inv_power = 1.0 / powers
        self.inv_power_list = self.inv_power.tolist()
        # dB/dΩ at the nodes, second order everywhere (exact for the Ω² of the onset), 0 at Ω = 0.
        if n_o >= 3 and self.o_step > 0:
            self.boundary_slopes = np.gradient(self.boundaries, self.o_step, axis=0,
                                               edge_order=2)
        else:
            self.boundary_slopes = np.zeros_like(self.boundaries)
        if self.o_min == 0.0:
            # Every boundary depends on Ω through Ω² only (WA; CWA² for the viscous virtual
            # onset): flat at Ω = 0, where a one-sided difference would be off by O(ΔΩ³).
            self.boundary_slopes[0] = 0.0
        self.flat_bounds = np.ascontiguousarray(self.boundaries.reshape(n_o * n_p, -1))
        self.flat_slopes = np.ascontiguousarray(
            (self.boundary_slopes * self.o_step).reshape(n_o * n_p, -1))
        self.cell_flags = self._cell_flags().ravel()
        self.bounds_list = self.flat_bounds.tolist()
        self.slopes_list = self.flat_slopes.tolist()
        # Each node's own sqrt coordinate: its first row sits at t0 = t(lo) of
        # t = sqrt((H - origin)/(hi - origin)), origin being the unclamped onset.
        starts, ordered = row_starts(self.flat_bounds)
        lo = np.where(self.sqrt_arr, starts, ordered[:, :-1])
        hi = ordered[:, 1:]
        origin = np.where(self.sqrt_arr, np.minimum(self.flat_bounds[:, :-1], lo), lo)
        t0, _span = _root_start(origin, lo, hi, 1.0 / self.inv_power)
        t0 = np.where(self.sqrt_arr, np.minimum(t0, 1.0), 0.0)
        self.node_t0 = np.ascontiguousarray(t0)
        with np.errstate(divide='ignore'):
            self.node_scale = np.ascontiguousarray(
                np.where(t0 < 1.0, 1.0 / (1.0 - t0), 0.0))
        self.t0_list = self.node_t0.tolist()
        self.scale_list = self.node_scale.tolist()

    def _cell_flags(self):
        """OR of the 8 corner flags of every cell, stored at the cell's lowest corner."""
        f = self.flags
        hi_o = np.concatenate([f[1:], f[-1:]], axis=0)
        f = f | hi_o
        hi_p = np.concatenate([f[:, 1:], f[:, -1:]], axis=1)
        f = f | hi_p
        hi_r = np.concatenate([f[:, :, 1:], f[:, :, -1:]], axis=2)
        # A cell never spans two segments: the row above a segment's top row is not OR-ed in.
        tops = np.cumsum(self.segment_nodes) - 1
        hi_r[:, :, tops] = f[:, :, tops]
        return f | hi_r

    # ---------------------------------------------------------------- vector path
    def locate(self, omega, deflection, pressure):
        """
        Corner rows and weights for clamped, valid inputs (1-D arrays).

        The query's segment coordinate t comes from the boundaries interpolated at (Ω, p0);
        each of the 4 (Ω, p0) corner nodes then finds t among its own rows (which start at
        its own t0), so the 8 corners are 4 pairs of rows, one pair per corner node.

        Returns
        -------
        bases : list of 4 ndarray of int64
            Flat row index of the lower row at corners (i, j), (i, j+1), (i+1, j), (i+1, j+1).
        fracs : list of 4 ndarray
            Fraction between that row and the next (may leave [0, 1] slightly: a corner
            whose onset is below H = 0 extends its first row linearly).
        fo, fp : ndarray
            Fractions along Ω and p0.

        """
        i, fo, j, fp = self._cell(omega, pressure)
        raw = self._raw_bounds(i, fo, j, fp)
        bounds = self._order(raw)
        inner = bounds[:, 1:-1]
        seg = (deflection[:, None] >= inner).sum(axis=1) if inner.shape[1] else np.zeros(
            deflection.shape, dtype=np.int64)
        lo = np.take_along_axis(bounds, seg[:, None], axis=1)[:, 0]
        hi = np.take_along_axis(bounds, seg[:, None] + 1, axis=1)[:, 0]
        is_sqrt = self.sqrt_arr[seg]
        origin = np.where(is_sqrt, np.minimum(
            np.take_along_axis(raw, seg[:, None], axis=1)[:, 0], lo), lo)
        span = hi - origin
        with np.errstate(divide='ignore', invalid='ignore'):
            r = np.clip(np.where(span > 0.0, (deflection - origin) / span, 0.0), 0.0, 1.0)
        t = r**self.inv_power[seg]
        count = self.nodes_arr[seg]
        last = count - 2
        steps = (count - 1).astype(float)
        offset = self.offsets[seg]
        i1 = np.minimum(i + 1, self.n_o - 1)
        j1 = np.minimum(j + 1, self.n_p - 1)
        bases, fracs = [], []
        for ii, jj in ((i, j), (i, j1), (i1, j), (i1, j1)):
            node = ii * self.n_p + jj
            t0 = self.node_t0[node, seg]
            tau = (t - t0) * self.node_scale[node, seg]
            u = tau * steps
            m = np.clip(np.floor(u).astype(np.int64), 0, last)
            bases.append(node * self.rows + offset + m)
            fracs.append(np.minimum(u - m, 1.0))
        return bases, fracs, fo, fp

    def _cell(self, omega, pressure):
        x = (omega - self.o_min) * self.o_inv
        i = np.minimum(x.astype(np.int64), max(self.n_o - 2, 0))
        y = (pressure - self.p_min) * self.p_inv
        j = np.minimum(y.astype(np.int64), max(self.n_p - 2, 0))
        return i, x - i, j, y - j

    def boundaries_at(self, omega, pressure):
        """Segment boundaries [m] at clamped 1-D (Ω, p0), clamped and ordered: (N, K + 1)."""
        return self._order(self._raw_bounds(*self._cell(omega, pressure)))

    def _order(self, raw):
        return np.maximum.accumulate(np.clip(raw, self.h_min, self.h_max), axis=1)

    def _raw_bounds(self, i, fo, j, fp):
        """Interpolate the stored (unclamped) boundaries: cubic Hermite in Ω, linear in p0."""
        i1 = np.minimum(i + 1, self.n_o - 1)
        j1 = np.minimum(j + 1, self.n_p - 1)
        h_weights = tuple(h[:, None] for h in kernels.hermite(fo))
        fb, fs = self.flat_bounds, self.flat_slopes
        k00, k10 = i * self.n_p + j, i1 * self.n_p + j
        k01, k11 = i * self.n_p + j1, i1 * self.n_p + j1
        return kernels.boundary(h_weights, fp[:, None], fb[k00], fs[k00], fb[k01], fs[k01],
                                fb[k10], fs[k10], fb[k11], fs[k11])

    def interpolate(self, bases, fracs, fo, fp, column=None):
        """Interpolate all fields (or one ``column``) at located points: (N, F) values, flags."""
        if column is None:
            v = self.flat_values
        else:
            cache = self.__dict__.setdefault('_columns', {})
            if column not in cache:
                cache[column] = np.ascontiguousarray(self.flat_values[:, column:column + 1])
            v = cache[column]
        rows = []
        for base, frac in zip(bases, fracs):
            a = v[base]
            b = v[base + 1]
            below = np.nonzero(frac < 0.0)[0]
            if below.size:
                # Below a node's first row (its onset is under H = 0): quadratic extrapolation
                # through its first three rows; the edges grow like t² there, not like t.
                k = base[below]
                f = frac[below][:, None]
                f0, f1, f2 = v[k], v[k + 1], v[k + 2]
                a[below] = f0 + f * (f1 - f0) + 0.5 * f * (f - 1.0) * (f2 - 2.0 * f1 + f0)
                b[below] = a[below]
            a += frac[:, None] * (b - a)
            rows.append(a)
        lo, hi = rows[0], rows[2]
        fp2 = fp[:, None]
        lo += fp2 * (rows[1] - lo)
        hi += fp2 * (rows[3] - hi)
        lo += fo[:, None] * (hi - lo)
        cell = self.cell_flags
        flags = cell[bases[0]] | cell[bases[1]] | cell[bases[2]] | cell[bases[3]]
        return lo, flags

    # ---------------------------------------------------------------- scalar path
    def point(self, omega, deflection, pressure):
        """One clamped, valid point: (row of n_fields values, flags int)."""
        (k00, k01, k10, k11), (w00, w01, w10, w11), h_weights, fp = kernels.cell(
            omega, pressure, self.o_min, self.o_inv, self.n_o, self.p_min, self.p_inv, self.n_p)
        bl, sl = self.bounds_list, self.slopes_list
        b00, b01, b10, b11 = bl[k00], bl[k01], bl[k10], bl[k11]
        s00, s01, s10, s11 = sl[k00], sl[k01], sl[k10], sl[k11]
        # The segment search of kernels._lookup_range (kept inline there for speed).
        seg = 0
        lo = origin = self.h_min
        hi = self.h_max
        prev = self.h_min
        for k in range(1, self.segments):
            raw = kernels.boundary(h_weights, fp, b00[k], s00[k], b01[k], s01[k], b10[k], s10[k],
                                   b11[k], s11[k])
            bk = prev if raw < prev else (hi if raw > hi else raw)
            if deflection >= bk:
                seg, lo, origin = k, bk, raw if raw < bk else bk
            else:
                hi = bk
                break
            prev = bk
        # r**(1/power) here, as in the vector path; the compiled loops take sqrt for the sqrt
        # map (libm's pow(r, 0.5) and sqrt(r) differ in the last bit at ~0.1 % of points).
        if self.segment_maps[seg] != 'linear':
            span = hi - origin
            r = (deflection - origin) / span if span > 0.0 else 0.0
            t = (0.0 if r < 0.0 else (1.0 if r > 1.0 else r))**self.inv_power_list[seg]
        else:
            span = hi - lo
            r = (deflection - lo) / span if span > 0.0 else 0.0
            t = 0.0 if r < 0.0 else (1.0 if r > 1.0 else r)
        count = self.segment_nodes[seg]
        offset = self.offsets_list[seg]
        t0s, scales = self.t0_list, self.scale_list
        index, fracs = [], []
        for node in (k00, k01, k10, k11):
            m, f, _held = kernels.segment_row(t, t0s[node][seg], scales[node][seg], count)
            base = node * self.rows + offset + m
            index.append(base)
            index.append(base + 1)
            fracs.append(f)
        f00, f01, f10, f11 = fracs
        weights = np.array([w00 * (1.0 - f00), w00 * f00, w01 * (1.0 - f01), w01 * f01,
                            w10 * (1.0 - f10), w10 * f10, w11 * (1.0 - f11), w11 * f11])
        rows = self.flat_values[index]
        for c, f in enumerate(fracs):
            if f < 0.0:  # below the node's first row: quadratic extrapolation (see interpolate)
                f0, f1, f2 = self.flat_values[index[2 * c]:index[2 * c] + 3]
                rows = rows.copy() if rows.base is not None else rows
                rows[2 * c] = f0 + f * (f1 - f0) + 0.5 * f * (f - 1.0) * (f2 - 2.0 * f1 + f0)
                rows[2 * c + 1] = rows[2 * c]
        cell = self.cell_flags
        flags = (int(cell[index[0]]) | int(cell[index[2]]) | int(cell[index[4]])
                 | int(cell[index[6]]))
        return weights @ rows, flags
