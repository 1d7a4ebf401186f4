"""
The structural law's table: each patch edge tabulated on its own, then combined.

The structural loss pressure g·KA·|z̄| (Eq. 63) has a kink at z̄ = 0, i.e. at θ = θ0 (Eq. 24).
It makes the structural law's patch piecewise: where the patch exists at every deflection
(N > 8 + KA, high speed), both edges lie outside θ0 below the deflection H_k at which they
pass it together (``model.solve.structural_kink_cos_theta0``) and inside above; elsewhere they
lie inside. Each edge on each branch (|z̄| = -z̄ inside, +z̄ outside) is one smooth function
of (Ω, H, p0) that grows like sqrt(H - its own onset) across the whole grid, but the two sides
open at different deflections whose order swaps where N = 8 + KA, and all onsets and H_k meet
at H = 0 there: no one cut of the H axis fits both edges. So the table holds four side parts
(``fwd_inner``, ``aft_inner``, ``fwd_outer``, ``aft_outer``), each a ``GridPart`` cut at its own
onset only, and a lookup takes each edge from its inner part at H >= H_k and its outer part
below (H_k in closed form at the query), then adds the sides' shares of Eq. 53 (load, moment,
drag) and takes everything else from the forward part. At Ω = 0 exactly the structural law has
no loss: the two-sided ``rest`` part answers, as in ``TireTable``.
"""


import numpy as np

from tire_shell_ros.model import Flag
from tire_shell_ros.model.groups import dimensionless_groups
from tire_shell_ros.model.solve import structural_kink_cos_theta0
from tire_shell_ros.table.lookup import TireTable

_NO_CONTACT = int(Flag.NO_CONTACT)
# Taken from the aft part; load, moment and drag are the sum of both parts; the rest forward.
AFT_FIELDS = ('theta_aft', 'x_aft_m', 'shear_aft_N')
SUMMED_FIELDS = ('load_N', 'drag_N', 'moment_Nm')


class SidedTable(TireTable):
    """
    A structural-law table of four side parts and a rest part (see the module docstring).

    Same interface as ``TireTable``; ``rolling`` is the ``fwd_inner`` part (its axes, and its
    onset boundary is where the patch appears) and ``parts`` holds all five.
    """

    def __init__(self, header, tire, parts, path=None):
        super().__init__(header, tire, {'rolling': parts['fwd_inner'], 'rest': parts.get('rest')},
                         path=path)
        self.parts = dict(parts)
        self._aft = [self.fields.index(f) for f in AFT_FIELDS]
        self._summed = [self.fields.index(f) for f in SUMMED_FIELDS]
        # WA = Ω̄²/α² is Ω² times, and PA = PO/α² is p0 times, a constant of the tire (Eqs.
        # 14-18): one evaluation gives both, then a query costs two products.
        unit = dimensionless_groups(tire, 1.0, 1.0)
        self._wa_per_omega2, self._pa_per_pa = float(unit['WA']), float(unit['PA'])
        self._ka = float(tire.KA)

    def kink_deflection(self, omega, pressure):
        """Deflection H_k [m] at which both edges pass θ0 (< 0: none at H >= 0)."""
        c_k = structural_kink_cos_theta0(self._wa_per_omega2 * omega * omega, self._ka,
                                         self._pa_per_pa * pressure)
        return self.a0 * (1.0 - c_k)

    def _rolling_values(self, o, h, p):
        """Combine the forward and aft parts (inner at H >= H_k, outer below) at 1-D inputs."""
        # Most points lie above the kink: every point through the inner parts, then the few
        # below it again through the outer ones.
        fwd, f_cell = self._evaluate(self.parts['fwd_inner'], o, h, p)
        aft, a_cell = self._evaluate(self.parts['aft_inner'], o, h, p)
        index = np.nonzero(h < self.kink_deflection(o, p))[0]
        if index.size:
            o_, h_, p_ = o[index], h[index], p[index]
            fwd[index], f_cell[index] = self._evaluate(self.parts['fwd_outer'], o_, h_, p_)
            aft[index], a_cell[index] = self._evaluate(self.parts['aft_outer'], o_, h_, p_)
        fwd[:, self._aft] = aft[:, self._aft]
        fwd[:, self._summed] += aft[:, self._summed]
        # NO_CONTACT only where neither side has a patch; every other flag from either side.
        cell = ((f_cell | a_cell) & ~_NO_CONTACT) | (f_cell & a_cell & _NO_CONTACT)
        return fwd, cell

    def _scalar_row(self, part, omega, deflection, pressure):
        """Return both sides' parts at one clamped, valid point, combined as in a batch."""
        if part is self.rest:
            return self._point(part, omega, deflection, pressure)
        branch = 'outer' if deflection < self.kink_deflection(omega, pressure) else 'inner'
        fwd, f_cell = self._point(self.parts[f'fwd_{branch}'], omega, deflection, pressure)
        aft, a_cell = self._point(self.parts[f'aft_{branch}'], omega, deflection, pressure)
        row = fwd
        row[self._aft] = aft[self._aft]
        row[self._summed] += aft[self._summed]
        cell = ((f_cell | a_cell) & ~_NO_CONTACT) | (f_cell & a_cell & _NO_CONTACT)
        return row, cell

    def _load_at(self, oc, hc, pc):
        """Interpolated load [N] only (the inverse's inner loop)."""
        return self._interpolate(oc, hc, pc)[0][:, self._load_index]

    def describe(self):
        """One-paragraph summary: tire, loss law, axes and node counts."""
        return (super().describe() + f'; parts {", ".join(sorted(self.parts))} (each edge on '
                'each branch of |z̄| on its own, combined at lookup)')
