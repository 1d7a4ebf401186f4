"""
The default grid against the direct solve at random points inside the grid (not nodes).

Goal (issue 4): load within 0.5 %, drag within 0.5 % or 0.5 N (the larger), max pressure within
0.5 %, patch edges within 1e-3 rad, asserted at every point for both tires and the three shipped
loss laws (docs/lookup_table.md, for the measured margins over 10^6 points).
"""

import functools

import numpy as np
import pytest

from tire_shell_ros.model import Flag, solve
from tire_shell_ros.table import build_table
from tire_shell_ros.tire_file import load_tire

POINTS = 20000
TIRES = ['bias_ply_7.50x14', 'belted_7.50x14']
LAWS = ['viscous', 'structural', 'combined']


@functools.lru_cache(maxsize=None)
def default_grid(tire_name, loss):
    """Build the default grid of a tire and loss law once per test run."""
    tire = load_tire(tire_name)
    return tire, build_table(tire, loss)


def scaled_errors(ref, got):
    """Each field's error as a multiple of its bound (<= 1 meets the goal)."""
    def relative(field):
        scale = np.maximum(5e-3 * np.abs(ref[field]), 1e-300)
        return np.where(ref[field] == 0.0, np.abs(got[field]) / 1e-300,
                        np.abs(got[field] - ref[field]) / scale)

    drag = np.abs(got['drag_N'] - ref['drag_N']) / np.maximum(5e-3 * np.abs(ref['drag_N']), 0.5)
    edge = np.maximum(np.abs(got['theta_fwd'] - ref['theta_fwd']),
                      np.abs(got['theta_aft'] - ref['theta_aft'])) / 1e-3
    return relative('load_N'), drag, relative('max_pressure_Pa'), edge


def errors(table, tire, loss, seed, points=POINTS):
    """Errors / bounds at uniform random points of the whole grid, with ref and got."""
    rng = np.random.default_rng(seed)
    omega = rng.uniform(*table.omega_range, points)
    H = rng.uniform(*table.deflection_range, points)
    p = rng.uniform(*table.pressure_range, points)
    ref = solve(tire, omega, H, p, loss=loss).as_dict()
    got = table.lookup(omega, H, p)
    load, drag, pmax, edge = scaled_errors(ref, got)
    return {'load': load, 'drag': drag, 'pmax': pmax, 'edge': edge, 'ref': ref, 'got': got}


def assert_goal(e):
    for field in ('load', 'drag', 'pmax', 'edge'):
        worst = int(np.argmax(e[field]))
        assert e[field][worst] <= 1.0, (field, e[field][worst], {
            k: float(e['ref'][k][worst]) for k in ('omega_rad_s', 'deflection_m', 'pressure_Pa')})


def assert_contact_and_flags(e):
    # Contact or not is never mixed up: no load where the solve has none, and vice versa.
    no_contact = (e['ref']['flags'] & int(Flag.NO_CONTACT)) != 0
    assert np.all(e['got']['load_N'][no_contact] == 0.0)
    assert np.all(e['got']['load_N'][~no_contact] > 0.0)
    assert np.all(e['got']['flags'][no_contact] & int(Flag.NO_CONTACT))
    # Flags are conservative: every flag of the solve is in the table's answer.
    missing = e['ref']['flags'] & ~e['got']['flags']
    assert np.all(missing == 0)


def kink_deflections(tire, loss, omega, p, side, count, scan=400):
    """
    Deflections [m] where one side's edge passes θ0 (a kinked law): the first ``count``.

    There z̄ = 0 (Eq. 24), and the edge lies beyond θ0 exactly where Pθ(θ0) > 0: a scan of
    Pθ(θ0) over θ0 up to 0.5 rad brackets each sign change, bisection refines it. NaN where a
    point has fewer crossings.
    """
    from tire_shell_ros.model import contact_patch, law_for
    from tire_shell_ros.model.groups import dimensionless_groups
    law = law_for(tire, loss)
    g = dimensionless_groups(tire, omega, p)
    KA = np.full(np.shape(omega), float(tire.KA))
    offset = contact_patch.static_offset(g['WA'], KA, g['PA'])
    coeffs = law.coefficients(np.asarray(omega), g)

    def level(theta0):
        # At u = θ0 both branches agree (z̄ = 0); the inner one keeps |z̄| off its kink.
        return contact_patch.side_pressure(theta0, side, np.cos(theta0), g['WA'], KA, offset,
                                           coeffs, law.branch('inner'))

    grid = np.linspace(1e-6, 0.5, scan)
    values = np.array([level(np.full(np.shape(omega), t)) for t in grid])
    change = np.diff(np.sign(values), axis=0) != 0
    roots = []
    for k in range(count):
        # The k-th sign change along the scan, per point.
        count = np.cumsum(change, axis=0)
        at = np.argmax(count == k + 1, axis=0)
        found = (count[-1] >= k + 1)
        lo, hi = grid[at], grid[np.minimum(at + 1, scan - 1)]
        sign_lo = np.sign(values[at, np.arange(values.shape[1])])
        for _ in range(50):
            mid = 0.5 * (lo + hi)
            same = np.sign(level(mid)) == sign_lo
            lo, hi = np.where(same, mid, lo), np.where(same, hi, mid)
        roots.append(np.where(found, tire.outer_radius_m * (1.0 - np.cos(0.5 * (lo + hi))),
                              np.nan))
    return roots


def features(table, tire, loss, omega, p):
    """
    Deflections [m] where fields bend fastest, each with whether to crowd both sides of it.

    The onset(s), and for a kinked law where an edge passes θ0: the structural law's H_k
    (both edges at once, closed form), the combined law's forward and aft crossings (NaN
    where a point has none).
    """
    from tire_shell_ros.model.groups import dimensionless_groups
    from tire_shell_ros.model.solve import structural_kink_cos_theta0
    from tire_shell_ros.table.build import _onset_raw
    out = [(np.maximum(table.onset_deflection(omega, p), 0.0), False)]
    if loss in ('structural', 'combined'):
        out.append((_onset_raw(tire, omega, p, loss, side=-1), False))
    if loss == 'structural':
        g = dimensionless_groups(tire, omega, p)
        out.append((tire.outer_radius_m * (1.0 - structural_kink_cos_theta0(
            g['WA'], tire.KA, g['PA'])), True))
    if loss == 'combined':
        # Pθ(θ0) is concave in tan θ0, and the viscous term lifts it forward and lowers it
        # aft: two crossings at most forward (where the edge dips back inside), one aft.
        for side, count in ((+1, 2), (-1, 1)):
            out += [(root, True) for root in kink_deflections(tire, loss, omega, p, side,
                                                              count)]
    return out


@pytest.mark.parametrize('loss', LAWS)
@pytest.mark.parametrize('tire_name', TIRES)
def test_default_grid_meets_the_accuracy_goal(tire_name, loss):
    tire, table = default_grid(tire_name, loss)
    e = errors(table, tire, loss, seed=11)
    assert_goal(e)
    assert_contact_and_flags(e)


@pytest.mark.parametrize('loss', LAWS)
@pytest.mark.parametrize('tire_name', TIRES)
def test_default_grid_meets_the_goal_next_to_onsets_and_kink(tire_name, loss):
    # Random points crowded into the 0.5 mm above (and for a kink, either side of) each
    # deflection where a field bends: the onset(s), where an edge passes θ0.
    tire, table = default_grid(tire_name, loss)
    rng = np.random.default_rng(13)
    n = POINTS // 2
    omega = rng.uniform(*table.omega_range, n)
    p = rng.uniform(*table.pressure_range, n)
    crowded = []
    for base, both_sides in features(table, tire, loss, omega, p):
        step = rng.uniform(0.0, 5e-4, n) ** 2 / 5e-4
        sign = rng.choice([-1.0, 1.0], n) if both_sides else 1.0
        keep = np.isfinite(base)
        H = np.clip(base + sign * step, *table.deflection_range)[keep]
        ref = solve(tire, omega[keep], H, p[keep], loss=loss).as_dict()
        got = table.lookup(omega[keep], H, p[keep])
        e = {'ref': ref, 'got': got, **dict(zip(('load', 'drag', 'pmax', 'edge'),
                                                scaled_errors(ref, got)))}
        assert_goal(e)
        assert_contact_and_flags(e)
        crowded.append(int(keep.sum()))
    # Every feature was crowded (the combined law's crossings at the points that have them).
    assert min(crowded) > 0, crowded


@pytest.mark.parametrize('loss', ['structural', 'combined'])
def test_rest_part_answers_at_rest_exactly(loss):
    # At rest exactly the structural loss is absent (Eq. 56), and the viscous one with Ω: the
    # two-sided rest part answers.
    tire, table = default_grid('bias_ply_7.50x14', loss)
    H = np.linspace(0.0, table.deflection_range[1], 400)
    p = np.linspace(*table.pressure_range, 400)
    ref = solve(tire, 0.0, H, p, loss=loss).as_dict()
    got = table.lookup(np.zeros(400), H, p)
    e = {'ref': ref, 'got': got, **dict(zip(('load', 'drag', 'pmax', 'edge'),
                                            scaled_errors(ref, got)))}
    assert_goal(e)
    assert_contact_and_flags(e)
    one = table.lookup(0.0, 0.02, 2e5)
    assert one['load_N'] == pytest.approx(float(solve(tire, 0.0, 0.02, 2e5).load_N), rel=5e-3)
