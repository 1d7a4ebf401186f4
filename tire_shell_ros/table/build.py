"""
Build a lookup table from the model: choose the nodes, solve them all in one vectorized call.

The deflection axis at each (Ω, p0) node is cut at the contact onsets (see ``grid``).

Viscous law, one part ``rolling`` with both edges in every row:

0. ``[0, H_c)`` no contact (load 0, NO_CONTACT): 2 nodes, linear in H;
1. ``[H_c, H_c]`` empty; its lower boundary H_v <= H_c is the virtual onset
   (``model.solve.virtual_onset_cos_theta0``), the origin of segment 2's coordinate;
2. ``[H_c, H_max]`` patch, ``sqrt`` coordinate from H_v: the edges are near-linear in it.

Structural law (``lookup.SidedTable``): four parts, one per edge (forward, aft) and branch of |z̄|
(inner, outer), each cut once, at that edge's own onset: ``[0, onset)`` no contact,
``[onset, H_max]`` sqrt from the onset; plus the two-sided ``rest`` part for Ω = 0 exactly.

The builder knows no law by name: it asks the law (``model.loss_laws.LossLaw``). A ``kinked``
law (|z̄|: structural, combined) gets the four side parts, any other one the viscous layout
(with the virtual onset where the law is ``shape_proportional``, else from the onset), and a
law that ``jumps_at_rest`` the ``rest`` part; onsets come from the law's ``axle_coefficient``.
A kinked law whose edges pass θ0 at different deflections fore and aft, with no closed form
(``kink_rule`` 'edge': combined), has ``branch_rule: edge`` in its header (each side from its
inner part unless that edge lies beyond θ0, ``lookup.SidedTable``), and each side part the
viscous layout: sqrt from that branch's virtual onset (``side_roots``), the outer parts holding
the branch's root beyond its peak from there on, where the branch alone may have no contact at
the axle.

Onsets come from the model's closed forms (Pθ(0±) is linear in cos θ0), kept unclamped so that
their cubic interpolation in Ω stays exact where they cross H = 0; below 0 a patch segment's
rows start at the onset itself (down to ``grid.ROWS_BELOW`` of the range), solved with
``solve(..., below_flat=True)``. Each segment's end nodes are evaluated a hair (1e-10·a0) on
their own side of the onset, checked against the solver, and moved back to their nominal t.
"""

import dataclasses
import math
import numbers
import time

import numpy as np

from tire_shell_ros.model import contact_patch, FIELD_UNITS, Flag, law_for, LossLawError, solve
from tire_shell_ros.model.groups import dimensionless_groups
from tire_shell_ros.model.loss_laws import INNER, LossLaw, OUTER
from tire_shell_ros.model.loss_registry import law_class
from tire_shell_ros.model.solve import contact_onset_cos_theta0, virtual_onset_cos_theta0
from tire_shell_ros.quoting import quote
from tire_shell_ros.table import side_roots
from tire_shell_ros.table.grid import (
    fill_empty_no_contact,
    GridPart,
    move_end_rows,
    node_deflections,
    ROWS_BELOW,
    uniform_axis,
)
from tire_shell_ros.table.lookup import make_table
from tire_shell_ros.table.schema import (
    EXACT_FIELDS,
    FORMAT_NAME,
    FORMAT_VERSION,
    model_version,
    PRESSURE_SCALED,
    STORED_FIELDS,
    TABLE_LIMIT_BYTES,
    TableError,
)

KMH = 1.0 / 3.6
# How far (× a0) on its own side of an onset a segment's end node is evaluated.
ONSET_GUARD = 1e-10
# Bisection steps for the aft onset: range / 2^44 ~ 2e-15 m.
BISECT_STEPS = 44
# The structural law acts at every Ω > 0: the rolling part's first node stands for Ω -> 0+.
REST_LIMIT_OMEGA = 1e-6


@dataclasses.dataclass(frozen=True)
class GridSpec:
    """
    Where the nodes go. Defaults: 0-200 km/h, θ0 up to 0.5, 100-350 kPa.

    Attributes
    ----------
    speed_max_mps : float
        Highest forward speed V = Ω·a0 [m/s]; the Ω axis is 0..V/a0.
    n_omega : int
        Uniform Ω nodes.
    pressure_min_Pa, pressure_max_Pa : float
        Inflation pressure range [Pa].
    n_pressure : int
        Uniform p0 nodes.
    theta0_max : float
        Largest deflection as θ0 [rad]: H_max = a0·(1 - cos θ0).
    n_contact : int
        Nodes of the patch segment (of every part).
    onset_map : str
        Coordinate above an onset: ``sqrt`` (t = sqrt(H - H_c), scaled), ``root3``, ``root4``
        (more nodes close to the onset).

    """

    speed_max_mps: float = 200.0 * KMH
    n_omega: int = 81
    pressure_min_Pa: float = 100e3
    pressure_max_Pa: float = 350e3
    n_pressure: int = 12
    theta0_max: float = 0.5
    n_contact: int = 96
    onset_map: str = 'sqrt'

    def validate(self, loss_law=None):
        """
        Raise TableError for a grid that cannot be built.

        With ``loss_law``, also for one whose table would exceed ``TABLE_LIMIT_BYTES``, the
        largest file ``TireTable.load`` reads: every table built can be loaded.
        """
        counts = (self.n_omega, self.n_pressure, self.n_contact)
        floats = (self.speed_max_mps, self.pressure_min_Pa, self.pressure_max_Pa,
                  self.theta0_max)
        checks = [
            (all(isinstance(n, numbers.Integral) and not isinstance(n, bool) for n in counts),
             'node counts must be integers'),
            (all(isinstance(x, numbers.Real) and math.isfinite(x) for x in floats),
             'speeds, pressures and theta0_max must be finite numbers'),
        ]
        if all(ok for ok, _message in checks):
            checks += [
                (self.speed_max_mps > 0.0, 'speed_max_mps must be > 0'),
                (self.n_omega >= 3, 'n_omega must be >= 3'),
                (0.0 < self.pressure_min_Pa < self.pressure_max_Pa,
                 'need 0 < pressure_min_Pa < pressure_max_Pa'),
                (self.n_pressure >= 2, 'n_pressure must be >= 2'),
                (0.0 < self.theta0_max <= 1.2, 'theta0_max must be in (0, 1.2] rad'),
                (self.n_contact >= 2, 'n_contact must be >= 2'),
                (self.onset_map in ('sqrt', 'root3', 'root4'),
                 'onset_map must be sqrt|root3|root4'),
            ]
        for ok, message in checks:
            if not ok:
                raise TableError(f'bad grid: {message} (got {quote(str(self), limit=400)})')
        if loss_law is not None and self.table_bytes(loss_law) > TABLE_LIMIT_BYTES:
            raise TableError(f'bad grid: its {loss_law} table would hold '
                             f'{self.table_bytes(loss_law) / 2**20:.0f} MiB, more than the '
                             f'{TABLE_LIMIT_BYTES / 2**20:.0f} MiB a table file may '
                             f'(n_omega x n_pressure x n_contact = {self.n_omega} x '
                             f'{self.n_pressure} x {self.n_contact})')

    def table_bytes(self, loss_law):
        """Return the bytes of this grid's arrays for ``loss_law`` (a file is a few kB more)."""
        per_row = (len(STORED_FIELDS) + 1) * 8          # float64 values, int64 flags
        both = segment_layout('both', self)[1]
        side = segment_layout('side', self)[1]

        def part(n_o, nodes):
            return n_o * self.n_pressure * (sum(nodes) * per_row + (len(nodes) + 1) * 8)

        # A name's class attributes say the layout (no tire needed).
        law = loss_law if isinstance(loss_law, LossLaw) else _law_class(loss_law)
        rest = part(2, both) if law.jumps_at_rest else 0
        if law.kinked:
            return 4 * part(self.n_omega, both if law.kink_rule == 'edge' else side) + rest
        return part(self.n_omega, both) + rest

    def as_dict(self):
        return dataclasses.asdict(self)


def _law(tire, loss_law):
    """Return the ``LossLaw`` of a table (``TableError`` naming the law if there is none)."""
    try:
        return law_for(tire, loss_law)
    except LossLawError as exc:
        raise TableError(f'cannot build a table for tire {tire.name!r}: {exc}') from None


def _law_class(name):
    try:
        return law_class(name)
    except LossLawError as exc:
        raise TableError(f'bad grid: {exc}') from None


def _onset_raw(tire, omega, pressure, loss, side=+1):
    """
    Contact onset H [m] of one side, not clamped to H >= 0 (negative: contact at any H).

    Pθ(0±) is linear in cos θ0 (Eq. 22 with Eq. 24 at θ = 0); the model's closed form is for
    the forward side, where the law adds L·(1 - cos θ0) to Pθ(0+) (``axle_coefficient``: the
    structural g·KA·|z̄|). On the aft side it subtracts: the same formula with L negated.
    """
    law = law_for(tire, loss)
    groups = dimensionless_groups(tire, omega, pressure)
    coeffs = law.coefficients(omega, groups)
    c_on = contact_onset_cos_theta0(tire, groups['WA'], groups['PA'], coeffs, law, side=side)
    return tire.outer_radius_m * (1.0 - c_on)


def _has_contact(sol):
    return (np.asarray(sol.flags) & int(Flag.NO_CONTACT)) == 0


def _bisect(predicate, lo, hi, steps):
    """Vectorized bisection: predicate(hi) True, predicate(lo) False; returns (lo, hi)."""
    lo, hi = lo.copy(), hi.copy()
    for _ in range(steps):
        mid = 0.5 * (lo + hi)
        yes = predicate(mid)
        hi = np.where(yes, mid, hi)
        lo = np.where(yes, lo, mid)
    return lo, hi


def _origin_raw(tire, omega, pressure, law, raw):
    """
    Return the virtual onset H_v [m] below H_c, origin of the patch's sqrt coordinate.

    A ``shape_proportional`` law's (the viscous law's), from the law; a law that
    ``jumps_at_rest`` has no loss in its rest part, where the viscous formula at Ω = 0
    (CWA = 0) holds; any other law's patch starts at its onset ``raw``.
    """
    groups = dimensionless_groups(tire, omega, pressure)
    if law.shape_proportional:
        c_v = virtual_onset_cos_theta0(tire, groups['WA'], groups['PA'],
                                       law.coefficients(omega, groups), law)
    elif law.jumps_at_rest:
        c_v = virtual_onset_cos_theta0(tire, groups['WA'], groups['PA'], groups['CWA'])
    else:
        return raw
    return tire.outer_radius_m * (1.0 - c_v)


def _verified_onset(raw, h_max, guard, contact):
    """
    Check a closed-form onset against the solver; return (raw, above, below) per node.

    ``above``/``below`` are the deflections of the first contact node and of the last
    no-contact node, a guard either side of the onset; where the solver's own contact test
    disagrees with the closed form, bisect on it.
    """
    on = np.clip(raw, 0.0, h_max)
    floor = -ROWS_BELOW * h_max
    above = np.minimum(np.maximum(raw, floor) + guard, h_max)
    below = np.maximum(on - guard, 0.0)
    wrong = ~contact(above) & (raw < h_max)
    wrong |= contact(below) & (raw > guard)
    if wrong.any():
        lo0 = np.where(wrong, 0.0, below)
        hi0 = np.where(wrong, h_max, above)
        b_lo, b_hi = _bisect(contact, lo0, hi0, BISECT_STEPS)
        below = np.where(wrong, b_lo, below)
        above = np.where(wrong, b_hi, above)
        raw = np.where(wrong, b_hi, raw)
    return raw, above, below


def _two_sided_limits(tire, omega, pressure, loss, h_max, solve_fn):
    """
    Viscous law (and any law at rest): boundaries [0, H_c, H_v, H_max] per node.

    Both edges open at H_c. The middle segment is empty and only carries H_v <= H_c
    (``model.solve.virtual_onset_cos_theta0``), the origin of the patch segment's sqrt
    coordinate, in which both edges are near-linear from the onset on.
    """
    guard = ONSET_GUARD * tire.outer_radius_m

    def contact(h):
        return _has_contact(solve_fn(tire, omega, h, pressure, loss=loss, below_flat=True))

    raw, above, below = _verified_onset(_onset_raw(tire, omega, pressure, loss), h_max, guard,
                                        contact)
    zero, full_max = np.zeros(raw.shape), np.full(raw.shape, h_max)
    origin = np.minimum(_origin_raw(tire, omega, pressure, loss, raw), raw)
    boundaries = np.stack([zero, raw, origin, full_max], axis=-1)
    lower = np.stack([zero, above, above], axis=-1)
    upper = np.stack([below, above, full_max], axis=-1)
    return boundaries, lower, upper


def _side_law(law, branch):
    """Return the law a side part solves: the law on that branch of |z̄|."""
    return law.branch(branch)


def _side_limits(tire, law, omega, pressure, side, branch, h_max, solve_fn):
    """
    Kinked law, one side on one branch: boundaries [0, onset, H_max] per node.

    Pθ(0±) = N - cos θ0·(8 + KA) ± g·KA·|cos θ0 - 1|: on the inner branch the forward side
    opens at the model's closed form with +g·KA and the aft side with -g·KA; the outer branch
    (z̄ > 0) swaps the two. Below 0 (contact at any H >= 0) the onset stays the origin.
    """
    guard = ONSET_GUARD * tire.outer_radius_m
    edge = 'theta_fwd' if side > 0 else 'theta_aft'
    branch_law = _side_law(law, branch)
    sign = side if branch == INNER else -side

    def contact(h):
        sol = solve_fn(tire, omega, h, pressure, loss=branch_law, below_flat=True)
        return np.asarray(getattr(sol, edge)) > 0.0

    raw = _onset_raw(tire, omega, pressure, law, side=sign)
    raw, above, below = _verified_onset(raw, h_max, guard, contact)
    zero, full_max = np.zeros(raw.shape), np.full(raw.shape, h_max)
    boundaries = np.stack([zero, raw, full_max], axis=-1)
    lower = np.stack([zero, above], axis=-1)
    upper = np.stack([below, full_max], axis=-1)
    return boundaries, lower, upper


def _patch_groups(tire, law, omega, pressure):
    """WA, KA, ``static_offset`` and the law's coefficients at (Ω, p0) (arrays of one shape)."""
    groups = dimensionless_groups(tire, omega, pressure)
    shape = np.broadcast(omega, pressure).shape
    WA = np.broadcast_to(groups['WA'], shape)
    KA = np.full(shape, float(tire.KA))
    coeffs = tuple(np.broadcast_to(c, shape) for c in law.coefficients(
        np.broadcast_to(omega, shape), groups))
    offset = contact_patch.static_offset(WA, KA, np.broadcast_to(groups['PA'], shape))
    return WA, KA, offset, coeffs


def _edge_rule_limits(tire, law, omega, pressure, side, branch, h_max, solve_fn):
    """
    Kinked law read by its edges (``kink_rule`` 'edge'): boundaries [0, onset, origin, H_max].

    The layout of the viscous law's part (``segment_layout('both')``), per side and branch
    (``side_roots``): the patch's sqrt coordinate starts at the branch's virtual onset, below
    the closed-form onset where the viscous term tilts Pθ forward. An inner part opens at its
    closed-form onset (the law's edge is 0 below it); an outer part holds the branch's
    down-crossing from its virtual onset on (the law's edge where it lies beyond θ0, wherever
    the inner branch has contact). Also returns u*, where the side's Pθ peaks.
    """
    guard = ONSET_GUARD * tire.outer_radius_m
    a0 = tire.outer_radius_m
    branch_law = _side_law(law, branch)
    WA, KA, offset, coeffs = _patch_groups(tire, law, omega, pressure)
    args = (WA, KA, offset, coeffs, branch_law)
    u_star = side_roots.peak_angle(side, *args)
    origin = a0 * (1.0 - side_roots.virtual_onset_cos(u_star, side, *args))
    # Finite and above -a0 (cos θ0 <= 2): G_b(u*) <= 0 would mean contact at every H.
    origin = np.where(np.isfinite(origin) & (origin > -a0), origin, -a0)
    # Where the side's peak lies past the axle, its edges start at θ = 0 (Pθ(0) = 0).
    u_star = np.maximum(u_star, 0.0)
    if branch == OUTER:
        raw = a0 * (1.0 - side_roots.virtual_onset_cos(u_star, side, *args))
        raw = np.where(np.isfinite(raw) & (raw > -a0), raw, -a0)

        def contact(h):
            return side_roots.has_root(u_star, side, 1.0 - h / a0, *args)
    else:
        raw = _onset_raw(tire, omega, pressure, law, side=side)
        edge = 'theta_fwd' if side > 0 else 'theta_aft'

        def contact(h):
            sol = solve_fn(tire, omega, h, pressure, loss=branch_law, below_flat=True)
            return np.asarray(getattr(sol, edge)) > 0.0

    raw, above, below = _verified_onset(raw, h_max, guard, contact)
    zero, full_max = np.zeros(raw.shape), np.full(raw.shape, h_max)
    origin = np.minimum(origin, raw)
    boundaries = np.stack([zero, raw, origin, full_max], axis=-1)
    lower = np.stack([zero, above, above], axis=-1)
    upper = np.stack([below, above, full_max], axis=-1)
    return boundaries, lower, upper, u_star


def segment_layout(kind, spec):
    """Names, nodes and coordinate maps of a part's deflection segments; boundary names."""
    if kind == 'side':
        return (('no_contact', 'contact'), (2, spec.n_contact), ('linear', spec.onset_map),
                ('zero', 'side_onset', 'max'))
    return (('no_contact', 'origin', 'contact'), (2, 2, spec.n_contact),
            ('linear', 'linear', spec.onset_map),
            ('zero', 'contact_onset', 'virtual_onset', 'max'))


def _solve_rows(tire, loss, omega_eval, pressure_nodes, boundaries, lower, upper, nodes, maps,
                solve_fn):
    o = omega_eval[:, None, None]
    p = pressure_nodes[None, :, None]
    H, t_nominal, t_evaluated = node_deflections(boundaries, lower, upper, nodes, maps,
                                                 return_coordinates=True)
    sol = solve_fn(tire, o, H, p, loss=loss, below_flat=True)
    return H, t_nominal, t_evaluated, sol


def _finish_part(omega_nodes, pressure_nodes, boundaries, nodes, maps, values, flags, t_nominal,
                 t_evaluated):
    move_end_rows(values, t_nominal, t_evaluated, nodes)
    scaled = [STORED_FIELDS.index(f) for f in PRESSURE_SCALED]
    values[..., scaled] /= pressure_nodes[None, :, None, None]
    fill_empty_no_contact(values, flags, nodes[0])
    return GridPart(omega_nodes, pressure_nodes, boundaries, nodes, maps, values, flags)


def _build_part(tire, loss, omega_nodes, omega_eval, pressure_nodes, spec, h_max, solve_fn):
    """Build a part with both sides in every row (viscous law; structural at rest)."""
    o, p = np.broadcast_arrays(omega_eval[:, None], pressure_nodes[None, :])
    boundaries, lower, upper = _two_sided_limits(tire, o, p, loss, h_max, solve_fn)
    _names, nodes, maps, _bounds = segment_layout('both', spec)
    H, t_nom, t_eval, sol = _solve_rows(tire, loss, omega_eval, pressure_nodes, boundaries,
                                        lower, upper, nodes, maps, solve_fn)
    values = np.stack([np.asarray(getattr(sol, f), dtype=float) for f in STORED_FIELDS], axis=-1)
    flags = np.asarray(sol.flags, dtype=np.int64)
    part = _finish_part(omega_nodes, pressure_nodes, boundaries, nodes, maps, values, flags,
                        t_nom, t_eval)
    return part, int(H.size)


# The fields a side part holds for its own side; the other side's are zero in it.
SIDE_FIELDS = {+1: ('theta_fwd', 'x_fwd_m', 'shear_fwd_N'),
               -1: ('theta_aft', 'x_aft_m', 'shear_aft_N')}


def _build_side_part(tire, law, side, branch, omega_nodes, omega_eval, pressure_nodes, spec,
                     h_max, solve_fn):
    """
    One side's edge on one branch of a kinked law, and what follows from it alone.

    Rows hold that side's edge, x and shear, its own share of Eq. 53 (load p0·a·b_w·θ, moment
    ±p0·a²·b_w·θ²/2, drag = moment/axle height), the maximum contact pressure and every field
    that does not depend on the patch; NO_CONTACT and EDGE_NOT_FOUND refer to this side.
    The maximum pressure: for a law whose peak is at the axle (``peak_at_axle``, structural)
    Pθ(0+) of the inner branch wherever there is contact (the forward side's value there
    exceeding the aft's by 2·g·KA·(1 - cos θ0)); else the forward side's maximum of Pθ up to
    its edge (the law's terms raise Pθ ahead of the axle and lower it behind, so the forward
    side holds the peak), on the whole law as ``solve`` takes it, or for the edge rule on the
    part's branch (a lookup beyond θ0 takes the larger of the two branches', ``SidedTable``).
    """
    o, p = np.broadcast_arrays(omega_eval[:, None], pressure_nodes[None, :])
    edge_rule = law.kink_rule == 'edge'
    if edge_rule:
        boundaries, lower, upper, u_star = _edge_rule_limits(tire, law, o, p, side, branch,
                                                             h_max, solve_fn)
    else:
        boundaries, lower, upper = _side_limits(tire, law, o, p, side, branch, h_max,
                                                solve_fn)
    _names, nodes, maps, _bounds = segment_layout(part_kind(SIDE_NAMES[side, branch], law),
                                                  spec)
    branch_law = _side_law(law, branch)
    H, t_nom, t_eval, sol = _solve_rows(tire, branch_law, omega_eval, pressure_nodes,
                                        boundaries, lower, upper, nodes, maps, solve_fn)
    fields = {f: np.array(getattr(sol, f), dtype=float) for f in STORED_FIELDS}
    for name in SIDE_FIELDS[-side]:
        fields[name] = np.zeros(H.shape)
    theta = fields[SIDE_FIELDS[side][0]]
    p0 = pressure_nodes[None, :, None]
    a, width = tire.structural_radius_m, tire.width_m
    cos0 = 1.0 - H / tire.outer_radius_m
    groups = dimensionless_groups(tire, o[..., None], p0)
    WA, PA = np.broadcast_arrays(groups['WA'], groups['PA'], H)[:2]
    KA = np.full(H.shape, float(tire.KA))
    coeff = tuple(np.broadcast_to(c, H.shape) for c in law.coefficients(
        np.broadcast_to(o[..., None], H.shape), groups))
    offset = contact_patch.static_offset(WA, KA, PA)
    if edge_rule and branch == OUTER:
        _down_crossing_rows(tire, side, sol, fields, (np.broadcast_to(u_star[..., None],
                                                                      H.shape), cos0, WA, KA,
                                                      offset, coeff, branch_law, PA))
    fields['load_N'] = p0 * a * width * theta                               # Eq. 53
    fields['moment_Nm'] = side * 0.5 * p0 * a * a * width * theta**2        # Eq. 53
    fields['drag_N'] = fields['moment_Nm'] / (tire.outer_radius_m * cos0)
    if law.peak_at_axle:
        peak = contact_patch.side_pressure(np.zeros(H.shape), 1.0, cos0, WA, KA, offset, coeff,
                                           law.branch(INNER))
    else:
        peak = contact_patch.max_side_pressure(fields['theta_fwd'], 1.0, cos0, WA, KA, offset,
                                               coeff, branch_law if edge_rule else law)
    fields['max_pressure_Pa'] = np.where(theta > 0.0,
                                         p0 + tire.shell_pressure_scale_Pa * peak, 0.0)
    values = np.stack([fields[f] for f in STORED_FIELDS], axis=-1)
    flags = np.asarray(sol.flags, dtype=np.int64) & ~int(Flag.NO_CONTACT | Flag.EDGE_NOT_FOUND)
    flags |= np.where(theta == 0.0, int(Flag.NO_CONTACT), 0)
    flags |= np.where(np.isnan(theta), int(Flag.EDGE_NOT_FOUND), 0)
    part = _finish_part(omega_nodes, pressure_nodes, boundaries, nodes, maps, values, flags,
                        t_nom, t_eval)
    return part, int(H.size)


def _down_crossing_rows(tire, side, sol, fields, rows):
    """
    Give an outer part's rows the branch's down-crossing where ``solve`` found no edge.

    There the branch's Pθ(0±) <= 0 but Pθ(u*) > 0 (``side_roots``): the edge, its x (Eq. 53's
    axle height times tan θ) and its shear (Eq. 52), in place in ``fields``.
    """
    u_star, cos0, WA, KA, offset, coeff, branch_law, PA = rows
    name, x_name, shear_name = SIDE_FIELDS[side]
    theta = fields[name]
    need = (theta == 0.0) & side_roots.has_root(u_star, side, cos0, WA, KA, offset, coeff,
                                                branch_law)
    if not need.any():
        return
    pick = [np.asarray(x)[need] for x in (u_star, cos0, WA, KA, offset)]
    root = side_roots.down_crossing(pick[0], side, *pick[1:], tuple(c[need] for c in coeff),
                                    branch_law)
    decay = sol.decay_d if side > 0 else sol.decay_d_aft
    wave = sol.wavenumber_fwd if side > 0 else sol.wavenumber_aft
    theta[need] = root
    fields[x_name][need] = side * tire.outer_radius_m * pick[1] * np.tan(root)
    fields[shear_name][need] = side_roots.edge_shear(tire, root, pick[1], decay[need],
                                                     wave[need], pick[2], pick[3], PA[need])


# A kinked law's parts: (name, side, branch).
SIDE_PARTS = (('fwd_inner', +1, INNER), ('aft_inner', -1, INNER), ('fwd_outer', +1, OUTER),
              ('aft_outer', -1, OUTER))
SIDE_NAMES = {(side, branch): name for name, side, branch in SIDE_PARTS}


def build_table(tire, loss_law=None, spec=None, *, progress=None, solve_fn=solve):
    """
    Solve the model on the grid and return a ``TireTable`` (not yet saved).

    Parameters
    ----------
    tire : tire_shell_ros.model.Tire
        The tire.
    loss_law : str or LossLaw, optional
        Loss law passed to ``solve`` (a shipped or registered name); default the tire file's
        (viscous when it names none). ``TableError`` names a law that cannot be used.
    spec : GridSpec, optional
        Node placement; default ``GridSpec()``.
    progress : callable, optional
        Called with one-line progress messages.
    solve_fn : callable
        The solver, ``model.solve`` (a stand-in only for tests of the builder itself).

    """
    law = _law(tire, loss_law)
    spec = spec or GridSpec()
    spec.validate(law)
    say = progress or (lambda _msg: None)
    start = time.perf_counter()
    a0 = tire.outer_radius_m
    h_max = a0 * (1.0 - np.cos(spec.theta0_max))
    omega_nodes = uniform_axis(0.0, spec.speed_max_mps / a0, spec.n_omega)
    pressure_nodes = uniform_axis(spec.pressure_min_Pa, spec.pressure_max_Pa, spec.n_pressure)
    say(f'solving {spec.n_omega} x {spec.n_pressure} (Ω, p0) nodes for the contact onsets')
    omega_eval = omega_nodes.copy()
    if law.jumps_at_rest:
        omega_eval[0] = REST_LIMIT_OMEGA
    if not law.kinked:
        rolling, count = _build_part(tire, law, omega_nodes, omega_eval, pressure_nodes,
                                     spec, h_max, solve_fn)
        parts = {'rolling': rolling}
    else:
        parts, count = {}, 0
        for name, side, branch in SIDE_PARTS:
            parts[name], n = _build_side_part(tire, law, side, branch, omega_nodes, omega_eval,
                                              pressure_nodes, spec, h_max, solve_fn)
            count += n
    if law.jumps_at_rest:
        rest_nodes = np.zeros(2)
        parts['rest'], n = _build_part(tire, law, rest_nodes, rest_nodes, pressure_nodes,
                                       spec, h_max, solve_fn)
        count += n
    say(f'solved {count} grid nodes ({time.perf_counter() - start:.2f} s)')
    elapsed = time.perf_counter() - start
    header = make_header(tire, law, spec, parts, model_version(), elapsed, count)
    return make_table(header, tire, parts)


def part_kind(name, law):
    """
    Deflection layout of a part: ``'side'`` (one side of the structural law) or ``'both'``.

    A side part of a law read by its edges (``kink_rule`` 'edge', combined) has the viscous
    part's layout: its sqrt origin, the branch's virtual onset, is a boundary of its own.
    """
    if name in SIDE_NAMES.values() and law.kink_rule != 'edge':
        return 'side'
    return 'both'


def make_header(tire, loss_law, spec, parts, version, build_seconds, node_count):
    """Return the self-describing JSON header (the checksum is added when saving)."""
    first = parts['rolling'] if 'rolling' in parts else parts['fwd_inner']
    law = loss_law
    layouts = {}
    for name, part in parts.items():
        names, _nodes, _maps, bounds = segment_layout(part_kind(name, law), spec)
        layouts[name] = {
            'segments': [{'name': n, 'map': m, 'nodes': k}
                         for n, m, k in zip(names, part.segment_maps, part.segment_nodes)],
            'boundaries': list(bounds)}
    extra = {'loss': law.describe()}
    if law.kinked and law.kink_rule == 'edge':
        extra['branch_rule'] = 'edge'
    return {
        'format': FORMAT_NAME,
        'format_version': FORMAT_VERSION,
        'model_version': version,
        'created_utc': time.strftime('%Y-%m-%dT%H:%M:%SZ', time.gmtime()),
        'tire': tire.as_dict(),
        'loss_law': law.name,
        **extra,
        'fields': list(STORED_FIELDS),
        'pressure_scaled_fields': list(PRESSURE_SCALED),
        'exact_fields': list(EXACT_FIELDS),
        'units': {f: FIELD_UNITS.get(f, '') for f in STORED_FIELDS + ('flags',)},
        'flag_bits': {f.name: int(f.value) for f in Flag if f.value},
        'axes': {
            'omega': {'unit': 'rad/s', 'min': first.o_min, 'max': first.o_max,
                      'count': first.n_o, 'spacing': 'uniform'},
            'pressure': {'unit': 'Pa', 'min': first.p_min, 'max': first.p_max,
                         'count': first.n_p, 'spacing': 'uniform'},
            'deflection': {'unit': 'm', 'min': first.h_min, 'max': first.h_max},
        },
        'parts': sorted(parts),
        'part_layouts': layouts,
        'side_parts': {n: {'side': 'forward' if sd > 0 else 'aft',
                           'branch': _side_law(law, b).label}
                       for n, sd, b in SIDE_PARTS if n in parts},
        'rest_limit_omega_rad_s': REST_LIMIT_OMEGA if 'rest' in parts else None,
        'interpolation': 'trilinear in (omega, segment coordinate t, pressure); boundaries '
                         'cubic Hermite in omega, linear in pressure; flags OR of cell corners',
        'grid_spec': spec.as_dict(),
        'build_seconds': round(build_seconds, 4),
        'node_count': node_count,
    }
