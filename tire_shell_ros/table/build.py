"""
Build a lookup table from the model: choose the nodes, solve them all in one vectorized call.

The deflection axis at each (Ω, p0) node is cut at the contact onsets (see ``grid``):

0. ``[0, H_c)`` no contact (load 0, NO_CONTACT): 2 nodes, linear in H;
1. ``[H_c, H_a)`` patch on the forward side only (the structural law's loss term makes Pθ(0+)
   exceed Pθ(0-)); empty for the viscous law, whose two sides start together;
2. ``[H_a, H_max]`` patch on both sides, ``sqrt`` coordinate.

H_c comes from the model's closed form (Pθ(0+) is linear in cos θ0), kept unclamped so that
its cubic interpolation in Ω stays exact where it crosses H = 0; H_a by bisection on the
solved aft edge. Each segment's end nodes are evaluated a hair (1e-10·a0) on their own side of
the onset and checked against the solved NO_CONTACT flag.
"""

import dataclasses
import time

import numpy as np

from tire_shell_ros.model import Flag, solve, STRUCTURAL, VISCOUS
from tire_shell_ros.table.grid import (
    fill_empty_no_contact,
    GridPart,
    move_end_rows,
    node_deflections,
    uniform_axis,
)
from tire_shell_ros.table.lookup import PRESSURE_SCALED, STORED_FIELDS, TableError, TireTable

FORMAT_NAME = 'tire_shell_ros.lookup_table'
FORMAT_VERSION = 2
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
    n_side : int
        Nodes of the one-sided patch segment (structural law).
    n_contact : int
        Nodes of the two-sided patch segment.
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
    n_side: int = 12
    n_contact: int = 96
    onset_map: str = 'sqrt'

    def validate(self):
        """Raise TableError for a grid that cannot be built."""
        checks = [
            (self.speed_max_mps > 0.0, 'speed_max_mps must be > 0'),
            (self.n_omega >= 3, 'n_omega must be >= 3'),
            (0.0 < self.pressure_min_Pa < self.pressure_max_Pa,
             'need 0 < pressure_min_Pa < pressure_max_Pa'),
            (self.n_pressure >= 2, 'n_pressure must be >= 2'),
            (0.0 < self.theta0_max <= 1.2, 'theta0_max must be in (0, 1.2] rad'),
            (self.n_side >= 2 and self.n_contact >= 2, 'n_side and n_contact must be >= 2'),
            (self.onset_map in ('sqrt', 'root3', 'root4'), 'onset_map must be sqrt|root3|root4'),
        ]
        for ok, message in checks:
            if not ok:
                raise TableError(f'bad grid: {message} (got {self})')

    def as_dict(self):
        return dataclasses.asdict(self)


def _onset_raw(tire, omega, pressure, loss, side=+1):
    """
    Contact onset H [m] of one side, not clamped to H >= 0 (negative: contact at any H).

    Pθ(0±) is linear in cos θ0 (Eq. 22 with Eq. 24 at θ = 0); the model's closed form is for
    the forward side, whose structural loss term g·KA·|z̄| adds to Pθ(0+). On the aft side it
    subtracts, which is the same formula with the loss coefficient negated.
    """
    try:
        from tire_shell_ros.model.groups import dimensionless_groups
        from tire_shell_ros.model.solve import contact_onset_cos_theta0, loss_coefficient
    except ImportError:  # the model's helpers moved: use the public, clamped one
        from tire_shell_ros.model import contact_onset_deflection
        return contact_onset_deflection(tire, omega, pressure, loss=loss)
    groups = dimensionless_groups(tire, omega, pressure)
    coeff = side * loss_coefficient(tire, loss, omega, groups['CWA'])
    c_on = contact_onset_cos_theta0(tire, groups['WA'], groups['PA'], coeff, loss)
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


def _origin_raw(tire, omega, pressure):
    """Viscous law: the virtual onset H_v [m] below H_c, origin of the patch's sqrt coordinate."""
    from tire_shell_ros.model.groups import dimensionless_groups
    from tire_shell_ros.model.solve import virtual_onset_cos_theta0
    groups = dimensionless_groups(tire, omega, pressure)
    c_v = virtual_onset_cos_theta0(tire, groups['WA'], groups['PA'], groups['CWA'])
    return tire.outer_radius_m * (1.0 - c_v)


def _onsets(tire, omega, pressure, loss, h_max, solve_fn):
    """
    Segment limits at every (Ω, p0) node: boundaries (.., K + 1), lower and upper (.., K).

    Viscous (K = 3): [0, H_c, H_v, H_max]; the middle segment is empty (both sides start
    at H_c) and only carries H_v < H_c, the origin of the two-sided segment's sqrt coordinate.
    Structural (K = 3): [0, H_c, H_a, H_max] with H_a the aft onset (not below H_c).
    """
    a0 = tire.outer_radius_m
    guard = ONSET_GUARD * a0
    raw = _onset_raw(tire, omega, pressure, loss)
    on = np.clip(raw, 0.0, h_max)
    above = np.minimum(np.where(raw > 0.0, on + guard, 0.0), h_max)
    below = np.maximum(on - guard, 0.0)

    def contact(h):
        return _has_contact(solve_fn(tire, omega, h, pressure, loss=loss))

    # Check the closed form against the solver's own NO_CONTACT flag; bisect where it disagrees.
    wrong = ~contact(above) & (raw < h_max)
    wrong |= contact(below) & (raw > guard)
    if wrong.any():
        lo0 = np.where(wrong, 0.0, below)
        hi0 = np.where(wrong, h_max, above)
        b_lo, b_hi = _bisect(contact, lo0, hi0, BISECT_STEPS)
        below = np.where(wrong, b_lo, below)
        above = np.where(wrong, b_hi, above)
        raw = np.where(wrong, b_hi, raw)
    full_max = np.full(raw.shape, h_max)
    zero = np.zeros(raw.shape)
    if loss == VISCOUS:
        origin = np.minimum(_origin_raw(tire, omega, pressure), raw)
        boundaries = np.stack([zero, raw, origin, full_max], axis=-1)
        lower = np.stack([zero, above, above], axis=-1)
        upper = np.stack([below, above, full_max], axis=-1)
        return boundaries, lower, upper
    # Aft onset: the first H where the aft edge is > 0.
    aft_raw = np.maximum(_onset_raw(tire, omega, pressure, loss, side=-1), raw)
    aft_on = np.clip(aft_raw, 0.0, h_max)
    aft_above = np.minimum(np.maximum(np.where(aft_raw > raw, aft_on + guard, above), above),
                           h_max)
    aft_below = np.where(aft_raw > raw, np.maximum(aft_on - guard, above), aft_above)

    def aft_open(h):
        s = solve_fn(tire, omega, h, pressure, loss=loss)
        return ~(np.asarray(s.theta_aft) == 0.0)

    wrong = ~aft_open(aft_above) & (aft_raw < h_max)
    wrong |= aft_open(aft_below) & (aft_raw > raw + guard)
    if wrong.any():
        b_lo, b_hi = _bisect(aft_open, above, np.full(above.shape, h_max), BISECT_STEPS)
        top_open = aft_open(np.full(above.shape, h_max))
        fixed = np.where(top_open, b_hi, h_max)
        aft_raw = np.where(wrong, fixed, aft_raw)
        aft_above = np.where(wrong, fixed, aft_above)
        aft_below = np.where(wrong, np.where(top_open, b_lo, h_max), aft_below)
    boundaries = np.stack([zero, raw, aft_raw, full_max], axis=-1)
    lower = np.stack([zero, above, aft_above], axis=-1)
    upper = np.stack([below, aft_below, full_max], axis=-1)
    return boundaries, lower, upper


def segment_layout(loss_law, spec):
    """Names, nodes and coordinate maps of the deflection segments, and the boundary names."""
    if loss_law == STRUCTURAL:
        names = ('no_contact', 'forward_side_only', 'contact')
        nodes = (2, spec.n_side, spec.n_contact)
        maps = ('linear', spec.onset_map, spec.onset_map)
        bounds = ('zero', 'contact_onset', 'aft_onset', 'max')
    else:
        names = ('no_contact', 'origin', 'contact')
        nodes = (2, 2, spec.n_contact)
        maps = ('linear', 'linear', spec.onset_map)
        bounds = ('zero', 'contact_onset', 'virtual_onset', 'max')
    return names, nodes, maps, bounds


def _build_part(tire, loss, omega_nodes, omega_eval, pressure_nodes, spec, h_max, solve_fn):
    o = omega_eval[:, None]
    p = pressure_nodes[None, :]
    o, p = np.broadcast_arrays(o, p)
    boundaries, lower, upper = _onsets(tire, o, p, loss, h_max, solve_fn)
    _names, nodes, maps, _bounds = segment_layout(loss, spec)
    H, t_nominal, t_evaluated = node_deflections(boundaries, lower, upper, nodes, maps,
                                                 return_coordinates=True)
    sol = solve_fn(tire, o[..., None], H, p[..., None], loss=loss)
    values = np.stack([np.asarray(getattr(sol, f), dtype=float) for f in STORED_FIELDS], axis=-1)
    move_end_rows(values, t_nominal, t_evaluated, nodes)
    scaled = [STORED_FIELDS.index(f) for f in PRESSURE_SCALED]
    values[..., scaled] /= p[..., None, None]
    flags = np.asarray(sol.flags, dtype=np.int64)
    fill_empty_no_contact(values, flags, nodes[0])
    part = GridPart(omega_nodes, pressure_nodes, boundaries, nodes, maps, values, flags)
    return part, int(H.size)


def build_table(tire, loss_law=VISCOUS, spec=None, *, progress=None, solve_fn=solve):
    """
    Solve the model on the grid and return a ``TireTable`` (not yet saved).

    Parameters
    ----------
    tire : tire_shell_ros.model.Tire
        The tire.
    loss_law : {'viscous', 'structural'}
        Loss law passed to ``solve``.
    spec : GridSpec, optional
        Node placement; default ``GridSpec()``.
    progress : callable, optional
        Called with one-line progress messages.
    solve_fn : callable
        The solver, ``model.solve`` (a stand-in only for tests of the builder itself).

    """
    from tire_shell_ros.table.table_file import model_version
    if loss_law not in (VISCOUS, STRUCTURAL):
        raise TableError(f"loss_law must be 'viscous' or 'structural', not {loss_law!r}")
    spec = spec or GridSpec()
    spec.validate()
    say = progress or (lambda _msg: None)
    start = time.perf_counter()
    a0 = tire.outer_radius_m
    h_max = a0 * (1.0 - np.cos(spec.theta0_max))
    omega_nodes = uniform_axis(0.0, spec.speed_max_mps / a0, spec.n_omega)
    pressure_nodes = uniform_axis(spec.pressure_min_Pa, spec.pressure_max_Pa, spec.n_pressure)
    structural = loss_law == STRUCTURAL
    omega_eval = omega_nodes.copy()
    if structural:
        omega_eval[0] = REST_LIMIT_OMEGA
    say(f'solving {spec.n_omega} x {spec.n_pressure} (Ω, p0) nodes for the contact onsets')
    rolling, count = _build_part(tire, loss_law, omega_nodes, omega_eval, pressure_nodes, spec,
                                 h_max, solve_fn)
    say(f'solved {count} grid nodes ({time.perf_counter() - start:.2f} s)')
    parts = {'rolling': rolling}
    if structural:
        rest_nodes = np.zeros(2)
        parts['rest'], rest_count = _build_part(tire, loss_law, rest_nodes, rest_nodes,
                                                pressure_nodes, spec, h_max, solve_fn)
        count += rest_count
        say(f'solved {rest_count} nodes at rest (Ω = 0 exactly)')
    elapsed = time.perf_counter() - start
    header = make_header(tire, loss_law, spec, parts, model_version(), elapsed, count)
    return TireTable(header, tire, parts)


def make_header(tire, loss_law, spec, parts, version, build_seconds, node_count):
    """Return the self-describing JSON header (the checksum is added when saving)."""
    from tire_shell_ros.model import FIELD_UNITS
    rolling = parts['rolling']
    names, _nodes, _maps, bounds = segment_layout(loss_law, spec)
    return {
        'format': FORMAT_NAME,
        'format_version': FORMAT_VERSION,
        'model_version': version,
        'created_utc': time.strftime('%Y-%m-%dT%H:%M:%SZ', time.gmtime()),
        'tire': tire.as_dict(),
        'loss_law': loss_law,
        'fields': list(STORED_FIELDS),
        'pressure_scaled_fields': list(PRESSURE_SCALED),
        'exact_fields': ['omega_rad_s', 'speed_mps', 'deflection_m', 'pressure_Pa', 'theta0'],
        'units': {f: FIELD_UNITS.get(f, '') for f in STORED_FIELDS + ('flags',)},
        'flag_bits': {f.name: int(f.value) for f in Flag if f.value},
        'axes': {
            'omega': {'unit': 'rad/s', 'min': rolling.o_min, 'max': rolling.o_max,
                      'count': rolling.n_o, 'spacing': 'uniform'},
            'pressure': {'unit': 'Pa', 'min': rolling.p_min, 'max': rolling.p_max,
                         'count': rolling.n_p, 'spacing': 'uniform'},
            'deflection': {
                'unit': 'm', 'min': rolling.h_min, 'max': rolling.h_max,
                'segments': [
                    {'name': name, 'map': m, 'nodes': n}
                    for name, m, n in zip(names, rolling.segment_maps, rolling.segment_nodes)],
                'boundaries': list(bounds),
            },
        },
        'parts': sorted(parts),
        'rest_limit_omega_rad_s': REST_LIMIT_OMEGA if 'rest' in parts else None,
        'interpolation': 'trilinear in (omega, segment coordinate t, pressure); boundaries '
                         'cubic Hermite in omega, linear in pressure; flags OR of cell corners',
        'grid_spec': spec.as_dict(),
        'build_seconds': round(build_seconds, 4),
        'node_count': node_count,
    }
