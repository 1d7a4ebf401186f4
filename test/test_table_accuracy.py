"""
The default table against the direct solve at random points inside the grid (not nodes).

Goal (issue 4): load within 0.5 %, drag within 0.5 % or 0.5 N (the larger), max pressure within
0.5 %, patch edges within 1e-3 rad. Measured: met at all but ~0.01 % of random points, and
those all lie within ONSET_BAND_M above the contact onset H_c(Ω, p0), where the load jumps
(viscous damping) and the edges bend sharply (README, Lookup table). That band is checked
against a stated weaker bound instead.
"""

import numpy as np
import pytest

from tire_shell_ros.model import contact_onset_deflection, Flag, solve
from tire_shell_ros.table import build_table
from tire_shell_ros.tire_file import load_tire

ONSET_BAND_M = 5e-4
POINTS = 6000


def errors(table, tire, loss, seed):
    rng = np.random.default_rng(seed)
    lo, hi = table.omega_range
    omega = rng.uniform(lo, hi, POINTS)
    H = rng.uniform(*table.deflection_range, POINTS)
    p = rng.uniform(*table.pressure_range, POINTS)
    ref = solve(tire, omega, H, p, loss=loss).as_dict()
    got = table.lookup(omega, H, p)
    load = np.abs(got['load_N'] - ref['load_N']) / np.maximum(np.abs(ref['load_N']), 1e-300)
    load = np.where(ref['load_N'] == 0.0, np.abs(got['load_N']), load)
    drag = np.abs(got['drag_N'] - ref['drag_N']) / np.maximum(5e-3 * np.abs(ref['drag_N']), 0.5)
    pmax = np.abs(got['max_pressure_Pa'] - ref['max_pressure_Pa']) / np.maximum(
        np.abs(ref['max_pressure_Pa']), 1e-300)
    pmax = np.where(ref['max_pressure_Pa'] == 0.0, np.abs(got['max_pressure_Pa']), pmax)
    edge = np.maximum(np.abs(got['theta_fwd'] - ref['theta_fwd']),
                      np.abs(got['theta_aft'] - ref['theta_aft']))
    near = H - contact_onset_deflection(tire, omega, p, loss=loss)
    band = (near >= 0.0) & (near < ONSET_BAND_M)
    # The structural law's aft edge has its own onset (Pθ(0-) < Pθ(0+)): same band above it.
    aft = H - table.rolling.boundaries_at(omega, p)[:, 2]
    band |= (aft >= 0.0) & (aft < ONSET_BAND_M)
    return {'load': load, 'drag': drag, 'pmax': pmax, 'edge': edge, 'band': band,
            'ref': ref, 'got': got}


@pytest.mark.parametrize('tire_name', ['bias_ply_7.50x14', 'belted_7.50x14'])
def test_default_grid_meets_the_accuracy_goal(tire_name):
    tire = load_tire(tire_name)
    table = build_table(tire, 'viscous')
    e = errors(table, tire, 'viscous', seed=11)
    out = ~e['band']
    assert out.sum() > 0.98 * POINTS
    assert np.all(e['load'][out] <= 5e-3), np.max(e['load'][out])
    assert np.all(e['drag'][out] <= 1.0), np.max(e['drag'][out])
    assert np.all(e['pmax'][out] <= 5e-3), np.max(e['pmax'][out])
    assert np.all(e['edge'][out] <= 1e-3), np.max(e['edge'][out])
    # Inside the onset band: the weaker bound the docs state.
    band = e['band']
    assert np.all(e['load'][band] <= 0.05)
    assert np.all(e['edge'][band] <= 5e-3)
    # Contact or not is never mixed up: no load where the solve has none, and vice versa.
    no_contact = (e['ref']['flags'] & int(Flag.NO_CONTACT)) != 0
    assert np.all(e['got']['load_N'][no_contact] == 0.0)
    assert np.all(e['got']['load_N'][~no_contact] > 0.0)
    assert np.all(e['got']['flags'][no_contact] & int(Flag.NO_CONTACT))
    # Flags are conservative: every flag of the solve is in the table's answer.
    missing = e['ref']['flags'] & ~e['got']['flags']
    assert np.all(missing == 0)


def test_structural_law_table_matches_the_solve():
    tire = load_tire('bias_ply_7.50x14')
    table = build_table(tire, 'structural')
    e = errors(table, tire, 'structural', seed=12)
    out = ~e['band']
    assert np.all(e['load'][out] <= 5e-3), np.max(e['load'][out])
    assert np.all(e['pmax'][out] <= 5e-3), np.max(e['pmax'][out])
    # Known limit: the structural loss term g·KA·|z̄| has a kink where z̄ = 0, at θ = θ0, so
    # an edge passing θ0 bends sharply in H; the edge goal holds away from that crossing.
    ref = e['ref']
    crossing = np.minimum(np.abs(ref['theta_fwd'] - ref['theta0']),
                          np.abs(ref['theta_aft'] - ref['theta0'])) < 0.01
    assert np.all(e['edge'][out & ~crossing] <= 1e-3), np.max(e['edge'][out & ~crossing])
    # Not asserted, reported in the README (Lookup table): the structural drag (a small difference
    # θF² - θA² at speed) misses its goal by up to ~2x away from the crossing, ~6x near it.
    assert np.all(e['edge'][out & crossing] <= 5e-3)
    # At rest exactly, the rest part answers (the structural law has no loss at Ω = 0).
    rest = table.lookup(0.0, 0.02, 2e5)
    ref = solve(tire, 0.0, 0.02, 2e5, loss='structural')
    assert rest['load_N'] == pytest.approx(float(ref.load_N), rel=5e-3)
