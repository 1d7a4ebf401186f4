"""
``TireTable``: the model's solution, precomputed, looked up in microseconds.

A table holds one or two grid parts (``GridPart``): ``rolling`` over the whole speed range
and, for a loss law that is discontinuous at rest (structural damping acts at every speed above
zero and not at Ω = 0, Eq. 56), a ``rest`` part used at exactly Ω = 0. The structural law's
table, ``SidedTable``, tabulates each patch edge on its own and combines them at lookup.
``load_table`` makes the right one of the two from a file that ``table_file`` reads.
"""

import math
import os
import pathlib
from typing import Any, Literal, overload

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tire_shell_ros.model import Flag, SOLUTION_FIELDS, Tire
from tire_shell_ros.model.groups import dimensionless_groups
from tire_shell_ros.model.solve import structural_kink_cos_theta0
from tire_shell_ros.table import bisection, inverse_kernel, kernels, point_kernel, table_file
from tire_shell_ros.table.grid import CHUNK, clamp_numpy, GridPart

# The first boundary above the no-contact segment: the forward contact onset.
ONSET_BOUNDARY = 1

_OUT = int(Flag.OUT_OF_TABLE)
_INVALID = int(Flag.INPUT_INVALID)
_REVERSED = int(Flag.REVERSED_ROTATION)
_NO_CONTACT = int(Flag.NO_CONTACT)

# What ``lookup`` returns: field -> array of the broadcast shape (numpy scalars for one point).
Lookup = dict[str, Any]


class TireTable:
    """
    A lookup table of the shell model for one tire and loss law.

    Parameters
    ----------
    header : dict
        The self-describing header (axes, fields, units, tire, loss law, model version...).
    tire : tire_shell_ros.model.Tire
        The tire the table was built for.
    parts : dict
        ``{'rolling': GridPart}``, and ``'rest': GridPart`` for a loss law with a rest part.
    path : pathlib.Path, optional
        Where the table was loaded from.

    """

    def __init__(self, header: dict[str, Any], tire: Tire, parts: dict[str, GridPart],
                 path: pathlib.Path | None = None) -> None:
        self.header = header
        self.tire = tire
        self.loss_law: str = header['loss_law']
        self.path = path
        self.fields: tuple[str, ...] = tuple(header['fields'])
        self.value_fields = self.fields + ('omega_rad_s', 'deflection_m', 'pressure_Pa')
        self.rolling = parts['rolling']
        self.rest = parts.get('rest')
        self.a0 = float(tire.outer_radius_m)
        self.omega_range = (self.rolling.o_min, self.rolling.o_max)
        self.deflection_range = (self.rolling.h_min, self.rolling.h_max)
        self.pressure_range = (self.rolling.p_min, self.rolling.p_max)
        self._load_index = self.fields.index('load_N')
        self._scaled = np.array([f in header.get('pressure_scaled_fields', ())
                                 for f in self.fields])
        self._scaled_index = np.nonzero(self._scaled)[0]
        self._scaled_list = self._scaled_index.tolist()
        self._nan_row = np.full(len(self.fields), np.nan)

    @classmethod
    def load(cls, path: str | os.PathLike[str], *, tire: Tire | None = None,
             loss_law: str | None = None, check_model: bool = True) -> 'TireTable':
        """Load and validate a table file; see ``load_table``."""
        return load_table(path, tire=tire, loss_law=loss_law, check_model=check_model)

    def save(self, path: str | os.PathLike[str], *, overwrite: bool = False) -> None:
        """Write the table to ``path`` (.npz, no pickle); see ``table_file.save_table``."""
        table_file.save_table(self, path, overwrite=overwrite)

    # ---------------------------------------------------------------- lookup
    def lookup(self, omega_rad_s: ArrayLike, deflection_m: ArrayLike,
               pressure_Pa: ArrayLike | None = None) -> Lookup:
        """
        Evaluate the table at operating points (broadcast arrays, or one scalar point).

        Parameters
        ----------
        omega_rad_s : array_like
            Wheel speed Ω [rad/s]; Ω < 0 is looked up as |Ω| and flagged REVERSED_ROTATION.
        deflection_m : array_like
            Deflection H [m].
        pressure_Pa : array_like, optional
            Inflation pressure p0 [Pa]; default the tire's.

        Returns
        -------
        dict
            Field -> array of the broadcast shape (numpy scalars for a scalar point), the
            ``model.SOLUTION_FIELDS``. Inputs outside the grid are clamped to it (never
            extrapolated) and flagged OUT_OF_TABLE; ``omega_rad_s``, ``deflection_m`` and
            ``pressure_Pa`` are the values used. NaN/Inf, H < 0 or p0 < 0 give NaN outputs and
            INPUT_INVALID. ``flags`` (int64) is the OR of the enclosing cell's node flags.

        """
        if pressure_Pa is None:
            pressure_Pa = self.tire.inflation_pressure_Pa
        if (type(omega_rad_s) in _SCALARS and type(deflection_m) in _SCALARS
                and type(pressure_Pa) in _SCALARS):
            # The type() test makes all three plain numbers; mypy does not follow it.
            return self._lookup_scalar(float(omega_rad_s),  # type: ignore[arg-type]
                                       float(deflection_m),  # type: ignore[arg-type]
                                       float(pressure_Pa))  # type: ignore[arg-type]
        return self._lookup_array(omega_rad_s, deflection_m, pressure_Pa)

    # The node's scalar entry point: one point as plain floats (see the function).
    lookup_values = point_kernel.lookup_values

    def _clamp_scalar(self, omega, deflection, pressure):
        flags = 0
        if omega < 0.0:
            omega = -omega
            flags |= _REVERSED
        part = self.rolling
        if omega > part.o_max:
            omega, flags = part.o_max, flags | _OUT
        elif omega < part.o_min:
            omega, flags = part.o_min, flags | _OUT
        if deflection > part.h_max:
            deflection, flags = part.h_max, flags | _OUT
        elif deflection < part.h_min:
            deflection, flags = part.h_min, flags | _OUT
        if pressure > part.p_max:
            pressure, flags = part.p_max, flags | _OUT
        elif pressure < part.p_min:
            pressure, flags = part.p_min, flags | _OUT
        if omega == 0.0 and self.rest is not None:
            part = self.rest
        return part, omega, deflection, pressure, flags

    def _lookup_scalar(self, omega, deflection, pressure):
        if not (math.isfinite(omega) and math.isfinite(deflection) and math.isfinite(pressure)
                and deflection >= 0.0 and pressure >= 0.0):
            return self._invalid_scalar(omega, deflection, pressure)
        part, omega, deflection, pressure, flags = self._clamp_scalar(
            omega, deflection, pressure)
        row, cell_flags = self._scalar_row(part, omega, deflection, pressure)
        return self._scalar_result(row, omega, deflection, pressure, flags | cell_flags)

    def _scalar_row(self, part, omega, deflection, pressure):
        """Return the stored fields and cell flags at one clamped, valid point of ``part``."""
        return self._point(part, omega, deflection, pressure)

    def _point(self, part, omega, deflection, pressure):
        """One part at one clamped point: (fields row, p0-scaled fields multiplied back, flags)."""
        if point_kernel.POINT_KERNEL is not None:
            # A fresh row each call: a table may be shared by threads (a node's reload).
            row = np.empty(len(self.fields))
            return row, int(point_kernel.point(part, self._scaled, omega, deflection, pressure,
                                               row))
        row, cell = part.point(omega, deflection, pressure)
        row = np.array(row, dtype=float)
        row[self._scaled_index] *= pressure
        return row, int(cell)

    def _scalar_result(self, row, omega, deflection, pressure, flags):
        """Return the lookup dict of one point: interpolated ``row`` plus the exact fields."""
        out = dict(zip(self.fields, row))
        out['omega_rad_s'] = np.float64(omega)
        out['speed_mps'] = np.float64(omega * self.a0)
        out['deflection_m'] = np.float64(deflection)
        out['pressure_Pa'] = np.float64(pressure)
        # numpy's arccos, as the vector path's: libm's acos differs by an ulp at ~1 point in 10.
        out['theta0'] = np.arccos(np.float64(1.0 - deflection / self.a0))
        out['flags'] = np.int64(flags)
        return out

    def _invalid_scalar(self, omega, deflection, pressure):
        out = dict(zip(self.fields, self._nan_row))
        out['omega_rad_s'] = np.float64(omega)
        out['speed_mps'] = np.float64(np.nan)
        out['deflection_m'] = np.float64(deflection)
        out['pressure_Pa'] = np.float64(pressure)
        out['theta0'] = np.float64(np.nan)
        out['flags'] = np.int64(_INVALID)
        return out

    def _clamp_arrays(self, omega_rad_s, deflection_m, pressure_Pa):
        """Broadcast, validate and clamp: 1-D (omega, H, p, flags, invalid, shape)."""
        om, H, p = np.broadcast_arrays(*(np.asarray(x, dtype=float)
                                         for x in (omega_rad_s, deflection_m, pressure_Pa)))
        shape = om.shape
        om, H, p = om.ravel(), H.ravel(), p.ravel()
        part = self.rolling
        limits = (part.o_min, part.o_max, part.h_min, part.h_max, part.p_min, part.p_max)
        if kernels.CLAMP_KERNEL is not None:
            n = om.size
            oc, hc, pc = np.empty(n), np.empty(n), np.empty(n)
            flags = np.empty(n, dtype=np.int64)
            invalid = np.empty(n, dtype=bool)
            kernels.CLAMP_KERNEL(om, H, p, *limits, _REVERSED, _OUT, _INVALID, oc, hc, pc, flags,
                                 invalid)
            return oc, hc, pc, flags, invalid, shape, (om, H, p)
        return (*clamp_numpy(om, H, p, *limits, _REVERSED, _OUT, _INVALID), shape,
                (om, H, p))

    def _interpolate(self, oc, hc, pc):
        """All stored fields (N, F) and cell flags at clamped valid 1-D inputs."""
        if self.rest is None or not np.any(oc == 0.0):
            return self._rolling_values(oc, hc, pc)
        out = np.empty((oc.size, len(self.fields)))
        cell = np.empty(oc.size, dtype=np.int64)
        at_rest = oc == 0.0
        rolling, rest = np.nonzero(~at_rest)[0], np.nonzero(at_rest)[0]
        out[rolling], cell[rolling] = self._rolling_values(oc[rolling], hc[rolling],
                                                           pc[rolling])
        out[rest], cell[rest] = self._evaluate(self.rest, oc[rest], hc[rest], pc[rest])
        return out, cell

    def _rolling_values(self, o, h, p):
        """Return the stored fields and cell flags where the rolling part answers (1-D inputs)."""
        return self._evaluate(self.rolling, o, h, p)

    def _evaluate(self, part, o, h, p):
        """One part's fields (pressure-scaled ones multiplied back), cell flags; 1-D inputs."""
        m = o.size
        out = np.empty((m, len(self.fields)))
        cell = np.empty(m, dtype=np.int64)
        if m == 0:
            return out, cell
        if kernels.KERNEL is not None:
            kernels.run(part, self._scaled, o, h, p, out, cell)
            return out, cell
        for start in range(0, m, CHUNK):
            sl = slice(start, start + CHUNK)
            values, fl = part.interpolate(*part.locate(o[sl], h[sl], p[sl]))
            if self._scaled_list:
                values[:, self._scaled_index] *= p[sl][:, None]
            out[sl], cell[sl] = values, fl
        return out, cell

    def _lookup_array(self, omega_rad_s, deflection_m, pressure_Pa):
        oc, hc, pc, flags, invalid, shape, raw = self._clamp_arrays(
            omega_rad_s, deflection_m, pressure_Pa)
        values, cell = self._interpolate(oc, hc, pc)
        any_invalid = invalid.any()
        if any_invalid:
            flags |= np.where(invalid, 0, cell)
            values[invalid] = np.nan
        else:
            flags |= cell
        out = {name: values[:, k].reshape(shape) for k, name in enumerate(self.fields)}
        speed = oc * self.a0
        theta0 = np.arccos(1.0 - hc / self.a0)
        if any_invalid:
            oc, hc, pc = (np.where(invalid, r, c) for r, c in zip(raw, (oc, hc, pc)))
            speed = np.where(invalid, np.nan, speed)
            theta0 = np.where(invalid, np.nan, theta0)
        out['omega_rad_s'] = oc.reshape(shape)
        out['speed_mps'] = speed.reshape(shape)
        out['deflection_m'] = hc.reshape(shape)
        out['pressure_Pa'] = pc.reshape(shape)
        out['theta0'] = theta0.reshape(shape)
        out['flags'] = flags.reshape(shape)
        return {name: out[name] for name in SOLUTION_FIELDS}

    # ---------------------------------------------------------------- inverse
    def onset_deflection(self, omega_rad_s: ArrayLike,
                         pressure_Pa: ArrayLike | None = None) -> NDArray[np.float64]:
        """Deflection [m] at which the contact patch appears, interpolated from the table."""
        if pressure_Pa is None:
            pressure_Pa = self.tire.inflation_pressure_Pa
        oc, _hc, pc, _flags, invalid, shape, _raw = self._clamp_arrays(
            omega_rad_s, 0.0, pressure_Pa)
        onset = self._onset(oc, pc)
        return np.where(invalid, np.nan, onset).reshape(shape)

    def _onset(self, oc, pc):
        onset = np.empty(oc.size)
        for part, index in self._split_rest(oc):
            o_, p_ = (oc, pc) if index is None else (oc[index], pc[index])
            bounds = part.boundaries_at(o_, p_)
            if index is None:
                onset[:] = bounds[:, ONSET_BOUNDARY]
            else:
                onset[index] = bounds[:, ONSET_BOUNDARY]
        return onset

    def _split_rest(self, oc):
        if self.rest is not None:
            at_rest = oc == 0.0
            if at_rest.any():
                return [(self.rolling, np.nonzero(~at_rest)[0]),
                        (self.rest, np.nonzero(at_rest)[0])]
        return [(self.rolling, None)]

    def _load_at(self, oc, hc, pc):
        """Interpolated load [N] only (the inverse's inner loop)."""
        if kernels.KERNEL is not None:
            return self._interpolate(oc, hc, pc)[0][:, self._load_index]
        out = np.empty(oc.size)
        k = self._load_index
        for part, index in self._split_rest(oc):
            o_, h_, p_ = (oc, hc, pc) if index is None else (oc[index], hc[index], pc[index])
            values, _ = part.interpolate(*part.locate(o_, h_, p_), column=k)
            values = values[:, 0] * p_ if self._scaled[k] else values[:, 0]
            if index is None:
                out[:] = values
            else:
                out[index] = values
        return out

    @overload
    def deflection_for_load(self, load_N: ArrayLike, omega_rad_s: ArrayLike,
                            pressure_Pa: ArrayLike | None = None, *,
                            return_flags: Literal[False] = False,
                            iterations: int = 48) -> NDArray[np.float64]: ...

    @overload
    def deflection_for_load(self, load_N: ArrayLike, omega_rad_s: ArrayLike,
                            pressure_Pa: ArrayLike | None = None, *, return_flags: Literal[True],
                            iterations: int = 48
                            ) -> tuple[NDArray[np.float64], NDArray[np.int64]]: ...

    def deflection_for_load(self, load_N: ArrayLike, omega_rad_s: ArrayLike,
                            pressure_Pa: ArrayLike | None = None, *, return_flags: bool = False,
                            iterations: int = 48
                            ) -> NDArray[np.float64] | tuple[NDArray[np.float64],
                                                             NDArray[np.int64]]:
        """
        Deflection H [m] that carries ``load_N`` at (Ω, p0): the table's own inverse.

        The table's load is monotone in H above the contact onset; a compiled safeguarded
        Newton on the interpolant itself (``inverse_kernel``: Newton in the segment coordinate,
        in which the interpolant is piecewise linear, inside the bisection's bracket from the
        onset to the largest deflection) inverts it to ~1e-16 m in a few steps: ``lookup`` at
        the returned deflection gives back the requested load. Without numba, the numpy
        bisection (``_deflection_for_load_bisection``) answers, to the same width.

        Parameters
        ----------
        load_N : array_like
            Vertical load [N].
        omega_rad_s, pressure_Pa : array_like
            Operating point, as for ``lookup``.
        return_flags : bool
            Also return an int64 flag mask: NO_CONTACT where load <= 0 (the onset deflection is
            returned), OUT_OF_TABLE where the load is below the smallest load with contact (the
            onset deflection) or above the load at the table's largest deflection (that
            deflection), or where Ω or p0 was clamped to the grid, REVERSED_ROTATION for
            Ω < 0, INPUT_INVALID (NaN) for NaN/Inf inputs or p0 < 0.
        iterations : int
            Width of the answer: the deflection range / 2^iterations (48: ~1e-16 m), what as
            many bisection steps give.

        Returns
        -------
        ndarray, or (ndarray, ndarray)
            Deflection [m] of the broadcast shape, and the flags if asked.

        """
        if pressure_Pa is None:
            pressure_Pa = self.tire.inflation_pressure_Pa
        if inverse_kernel.SOLVE_ONE is None:
            return self._deflection_for_load_bisection(load_N, omega_rad_s, pressure_Pa,
                                                       return_flags=return_flags,
                                                       iterations=iterations)
        packed = self._inverse_tables()
        if (type(load_N) in _SCALARS and type(omega_rad_s) in _SCALARS
                and type(pressure_Pa) in _SCALARS):
            # The type() test makes all three plain numbers; mypy does not follow it.
            h, flag = inverse_kernel.solve_one(packed, float(load_N),  # type: ignore[arg-type]
                                               float(omega_rad_s),  # type: ignore[arg-type]
                                               float(pressure_Pa),  # type: ignore[arg-type]
                                               iterations)
            # 0-d arrays, as for any other 0-d input.
            if return_flags:
                return np.array(h), np.array(flag, dtype=np.int64)
            return np.array(h)
        load, om, p = (np.asarray(x, dtype=float) for x in (load_N, omega_rad_s, pressure_Pa))
        shape = np.broadcast_shapes(load.shape, om.shape, p.shape)
        result, flags = inverse_kernel.solve(packed, _flat(load, shape), _flat(om, shape),
                                             _flat(p, shape), iterations)
        if return_flags:
            return result.reshape(shape), flags.reshape(shape)
        return result.reshape(shape)

    def _inverse_parts(self):
        """(GridPart, load column, p0-scaled) of each part, the part of each role, constants."""
        load = (self._load_index, bool(self._scaled[self._load_index]))
        parts = [(self.rolling, *load)]
        rest = -1
        if self.rest is not None:
            parts.append((self.rest, *load))
            rest = 1
        return parts, (0, -1, 0, -1, rest), (0.0, 0.0, 0.0)

    def _inverse_tables(self) -> 'inverse_kernel.Packed':
        """Return the parts packed for the compiled inverse, made on first use (then read only)."""
        packed = self.__dict__.get('_packed_inverse')
        if packed is None:
            # Two threads may both pack; each gets a complete one, the last one stays.
            parts, roles, kink = self._inverse_parts()
            packed = inverse_kernel.pack(parts, roles, kink, self.rolling, self.a0,
                                         edge_rule=getattr(self, 'edge_rule', False))
            self._packed_inverse = packed
        return packed

    def _deflection_for_load_bisection(self, load_N: ArrayLike, omega_rad_s: ArrayLike,
                                       pressure_Pa: ArrayLike | None = None, *,
                                       return_flags: bool = False, iterations: int = 48
                                       ) -> NDArray[np.float64] | tuple[NDArray[np.float64],
                                                                        NDArray[np.int64]]:
        """
        ``deflection_for_load`` by a vectorized bisection on the interpolated load (numpy).

        The answer without numba, the baseline the compiled inverse is checked against
        (``bisection.deflection_for_load``).
        """
        return bisection.deflection_for_load(self, load_N, omega_rad_s, pressure_Pa,
                                             return_flags=return_flags, iterations=iterations)

    def describe(self) -> str:
        """One-paragraph summary: tire, loss law, axes and node counts."""
        # From the parts, which the loader checked, not the header's descriptive 'axes'.
        part = self.rolling
        return (f"table for {self.tire.name} ({self.loss_law} loss), model "
                f"{self.header['model_version']}: "
                f"Ω {part.o_min:g}..{part.o_max:g} rad/s ({part.n_o} nodes), "
                f"H {part.h_min:g}..{part.h_max:g} m ({part.rows} rows in "
                f"{part.segments} segments), p0 {part.p_min:g}..{part.p_max:g} Pa "
                f"({part.n_p} nodes)")


# SidedTable: from the aft part; the sum of both parts; the rest from the forward part.
INNER_PARTS, OUTER_PARTS = ('fwd_inner', 'aft_inner'), ('fwd_outer', 'aft_outer')
AFT_FIELDS = ('theta_aft', 'x_aft_m', 'shear_aft_N')
SUMMED_FIELDS = ('load_N', 'drag_N', 'moment_Nm')


class SidedTable(TireTable):
    """
    The structural law's table: each patch edge tabulated on its own, then combined.

    The structural loss pressure g·KA·|z̄| (Eq. 63) has a kink at z̄ = 0, i.e. at θ = θ0
    (Eq. 24). It makes the structural law's patch piecewise: where the patch exists at every
    deflection (N > 8 + KA, high speed), both edges lie outside θ0 below the deflection H_k at
    which they pass it together (``model.solve.structural_kink_cos_theta0``) and inside above;
    elsewhere they lie inside. Each edge on each branch (|z̄| = -z̄ inside, +z̄ outside) is one
    smooth function of (Ω, H, p0) that grows like sqrt(H - its own onset) across the whole
    grid, but the two sides open at different deflections whose order swaps where N = 8 + KA,
    and all onsets and H_k meet at H = 0 there: no one cut of the H axis fits both edges. So
    the table holds four side parts (``fwd_inner``, ``aft_inner``, ``fwd_outer``,
    ``aft_outer``), each a ``GridPart`` cut at its own onset only, and a lookup takes each edge
    from its inner part at H >= H_k and its outer part below (H_k in closed form at the query),
    then adds the sides' shares of Eq. 53 (load, moment, drag) and takes everything else from
    the forward part. At Ω = 0 exactly the structural law has no loss: the two-sided ``rest``
    part answers, as in ``TireTable``. The combined law's edges pass θ0 apart (header
    ``branch_rule: edge``): a side is the outer part's where the inner part's edge lies beyond
    θ0, and there the forward maximum pressure is the larger of the two forward parts'.

    Same interface as ``TireTable``; ``rolling`` is the ``fwd_inner`` part (its axes, and its
    onset boundary is where the patch appears) and ``parts`` holds all five.
    """

    def __init__(self, header: dict[str, Any], tire: Tire, parts: dict[str, GridPart],
                 path: pathlib.Path | None = None) -> None:
        base = {'rolling': parts['fwd_inner']}
        if 'rest' in parts:
            base['rest'] = parts['rest']
        super().__init__(header, tire, base, path=path)
        self.parts = dict(parts)
        self._aft = [self.fields.index(f) for f in AFT_FIELDS]
        self._summed = [self.fields.index(f) for f in SUMMED_FIELDS]
        # WA = Ω̄²/α² is Ω² times, and PA = PO/α² is p0 times, a constant of the tire (Eqs.
        # 14-18): one evaluation gives both, then a query costs two products.
        unit = dimensionless_groups(tire, 1.0, 1.0)
        self._wa_per_omega2, self._pa_per_pa = float(unit['WA']), float(unit['PA'])
        self._ka = float(tire.KA)
        self._edges = (self.fields.index('theta_fwd'), self.fields.index('theta_aft'))
        self._peak = self.fields.index('max_pressure_Pa')
        self.edge_rule = header.get('branch_rule') == 'edge'

    def _outer_sides(self, o, h, p, fwd, aft, outer=None):
        """
        Where each side takes its outer part, given the inner parts' rows (fwd, aft).

        By the edges (``outer``: the outer parts' rows): Pθ is the larger of the two branches'
        ahead of the axle and the smaller behind it (the |z̄| term opposes the motion, and
        the inner branch is the larger inside θ0 forward, the smaller aft), so the forward
        edge is the larger of the two parts' where the inner one has contact, the aft edge
        the smaller: the parts' edges meet where the law's edge passes θ0, so the switch
        moves no edge, nor load, drag or moment, by more than the parts' interpolation.
        """
        if not self.edge_rule:
            below = h < self.kink_deflection(o, p)
            return below, below
        f_in, a_in = fwd[..., self._edges[0]], aft[..., self._edges[1]]
        f_out, a_out = outer[0][..., self._edges[0]], outer[1][..., self._edges[1]]
        return (f_out > f_in) & (f_in > 0.0), a_out < a_in

    def _outer_row(self, outer, inner):
        """
        Return the forward row where its edge lies beyond θ0: the outer part's (``outer``).

        For the edge rule with the larger maximum pressure of the two parts (each its branch's
        own, ``build``): Pθ is the inner branch's up to θ0 and the outer one's beyond, each the
        larger on its own range.
        """
        if self.edge_rule:
            k = self._peak
            outer[..., k] = np.maximum(outer[..., k], inner[..., k])
        return outer

    def kink_deflection(self, omega: float | NDArray[np.float64],
                        pressure: float | NDArray[np.float64]) -> float | NDArray[np.float64]:
        """Deflection H_k [m] at which both edges pass θ0 (< 0: none at H >= 0), as Ω's shape."""
        c_k = structural_kink_cos_theta0(self._wa_per_omega2 * omega * omega, self._ka,
                                         self._pa_per_pa * pressure)
        return self.a0 * (1.0 - c_k)

    def _rolling_values(self, o, h, p):
        """Combine the forward and aft parts (inner or outer, ``_outer_sides``) at 1-D inputs."""
        fwd, f_cell = self._evaluate(self.parts['fwd_inner'], o, h, p)
        aft, a_cell = self._evaluate(self.parts['aft_inner'], o, h, p)
        # By the edges every point needs the outer parts' edges; by H_k (most points lie
        # above it) only the points below it the outer parts.
        outer = [self._evaluate(self.parts[n], o, h, p) for n in OUTER_PARTS] if (
            self.edge_rule) else None
        uses = self._outer_sides(o, h, p, fwd, aft, outer and [rows for rows, _c in outer])
        for k, (rows, cells, use) in enumerate(zip((fwd, aft), (f_cell, a_cell), uses)):
            index = np.nonzero(use)[0]
            if index.size:
                values, cell = ((outer[k][0][index], outer[k][1][index]) if outer else
                                self._evaluate(self.parts[OUTER_PARTS[k]], o[index], h[index],
                                               p[index]))
                rows[index] = self._outer_row(values, rows[index]) if k == 0 else values
                cells[index] = cell
        fwd[:, self._aft] = aft[:, self._aft]
        fwd[:, self._summed] += aft[:, self._summed]
        # NO_CONTACT only where neither side has a patch; every other flag from either side.
        cell = ((f_cell | a_cell) & ~_NO_CONTACT) | (f_cell & a_cell & _NO_CONTACT)
        return fwd, cell

    def _scalar_row(self, part, omega, deflection, pressure):
        """Return both sides' parts at one clamped, valid point, combined as in a batch."""
        if part is self.rest:
            return self._point(part, omega, deflection, pressure)
        point = (omega, deflection, pressure)
        rows, cells = zip(*(self._point(self.parts[n], *point) for n in INNER_PARTS))
        rows, cells = list(rows), list(cells)
        outer = [self._point(self.parts[n], *point) for n in OUTER_PARTS] if (
            self.edge_rule) else None
        uses = self._outer_sides(omega, deflection, pressure, *rows,
                                 outer and [r for r, _c in outer])
        for k, use in enumerate(uses):
            if use:
                row, cells[k] = outer[k] if outer else self._point(self.parts[OUTER_PARTS[k]],
                                                                   *point)
                rows[k] = self._outer_row(row, rows[k]) if k == 0 else row
        row, aft = rows
        row[self._aft] = aft[self._aft]
        row[self._summed] += aft[self._summed]
        f_cell, a_cell = cells
        cell = ((f_cell | a_cell) & ~_NO_CONTACT) | (f_cell & a_cell & _NO_CONTACT)
        return row, cell

    def _load_at(self, oc, hc, pc):
        """Interpolated load [N] only (the bisection's inner loop)."""
        return self._interpolate(oc, hc, pc)[0][:, self._load_index]

    def _inverse_parts(self):
        """Return the side parts (forward, aft; inner, outer), the rest part, kink constants."""
        load = (self._load_index, bool(self._scaled[self._load_index]))
        names = ['fwd_inner', 'aft_inner', 'fwd_outer', 'aft_outer']
        parts = [(self.parts[name], *load) for name in names]
        rest = -1
        if self.rest is not None:
            parts.append((self.rest, *load))
            rest = len(names)
        return parts, (0, 1, 2, 3, rest), (self._wa_per_omega2, self._pa_per_pa, self._ka)

    def describe(self) -> str:
        """One-paragraph summary: tire, loss law, axes and node counts."""
        return (super().describe() + f'; parts {", ".join(sorted(self.parts))} (each edge on '
                'each branch of |z̄| on its own, combined at lookup)')


def make_table(header: dict[str, Any], tire: Tire, parts: dict[str, GridPart],
               path: pathlib.Path | None = None) -> TireTable:
    """Return the table for these parts: ``SidedTable`` for side parts, else ``TireTable``."""
    if 'fwd_inner' in parts:
        return SidedTable(header, tire, parts, path=path)
    return TireTable(header, tire, parts, path=path)


def load_table(path: str | os.PathLike[str], *, tire: Tire | None = None,
               loss_law: str | None = None, check_model: bool = True) -> TireTable:
    """
    Load and validate a table file.

    Parameters
    ----------
    path : str or pathlib.Path
        The ``.npz`` table.
    tire : tire_shell_ros.model.Tire, optional
        When given, the table must have been built for exactly these constants.
    loss_law : str, optional
        When given, the table's loss law must be this one.
    check_model : bool
        Refuse a table built by another version of the model code (default).

    Returns
    -------
    TireTable
        A ``SidedTable`` for a structural-law file.

    Raises
    ------
    TableError
        Missing, truncated, foreign, wrong-version, edited (checksum) or mismatched file.

    """
    path = pathlib.Path(path)
    header, table_tire, parts = table_file.read_table(path, tire=tire, loss_law=loss_law,
                                                      check_model=check_model)
    return make_table(header, table_tire, parts, path=path)


def _flat(x: NDArray[np.float64], shape: tuple[int, ...]) -> NDArray[np.float64]:
    """
    Return ``x`` broadcast to ``shape`` as a C-contiguous, writeable 1-D float64 array.

    The caller's own array where it already is one, else a copy: a view from
    ``np.broadcast_arrays`` warns when numba inspects it, and a read-only one would make numba
    compile the kernel once more for that type.
    """
    if x.shape == shape and x.flags.c_contiguous and x.flags.writeable:
        return x.reshape(-1)
    return np.array(np.broadcast_to(x, shape), dtype=float, order='C').reshape(-1)


_SCALARS = (float, int, np.float64, np.float32, np.int64, np.int32)
