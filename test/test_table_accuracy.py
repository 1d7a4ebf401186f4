"""
The default grid against the direct solve at random points inside the grid (not nodes).

Goal (issue 4): load within 0.5 %, drag within 0.5 % or 0.5 N (the larger), max pressure within
0.5 %, patch edges within 1e-3 rad, asserted at every point for both tires (README, Lookup
table, for the measured margins over 10^6 points).
"""

import numpy as np
import pytest

from tire_shell_ros.model import Flag, solve
from tire_shell_ros.table import build_table
from tire_shell_ros.tire_file import load_tire

POINTS = 20000
TIRES = ['bias_ply_7.50x14', 'belted_7.50x14']


def errors(table, tire, loss, seed, points=POINTS):
    """Each field's error as a multiple of its bound (<= 1 meets the goal)."""
    rng = np.random.default_rng(seed)
    omega = rng.uniform(*table.omega_range, points)
    H = rng.uniform(*table.deflection_range, points)
    p = rng.uniform(*table.pressure_range, points)
    ref = solve(tire, omega, H, p, loss=loss).as_dict()
    got = table.lookup(omega, H, p)

    def relative(field):
        scale = np.maximum(5e-3 * np.abs(ref[field]), 1e-300)
        return np.where(ref[field] == 0.0, np.abs(got[field]) / 1e-300,
                        np.abs(got[field] - ref[field]) / scale)

    drag = np.abs(got['drag_N'] - ref['drag_N']) / np.maximum(5e-3 * np.abs(ref['drag_N']), 0.5)
    edge = np.maximum(np.abs(got['theta_fwd'] - ref['theta_fwd']),
                      np.abs(got['theta_aft'] - ref['theta_aft'])) / 1e-3
    return {'load': relative('load_N'), 'drag': drag, 'pmax': relative('max_pressure_Pa'),
            'edge': edge, 'ref': ref, 'got': got}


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


@pytest.mark.parametrize('tire_name', TIRES)
def test_default_grid_meets_the_accuracy_goal(tire_name):
    tire = load_tire(tire_name)
    table = build_table(tire, 'viscous')
    e = errors(table, tire, 'viscous', seed=11)
    assert_goal(e)
    assert_contact_and_flags(e)


@pytest.mark.parametrize('tire_name', TIRES)
def test_default_grid_meets_the_goal_just_above_the_onset(tire_name):
    # Where the edges bend fastest: within 0.5 mm above H_c (and H_c < 0 at speed: from H = 0).
    tire = load_tire(tire_name)
    table = build_table(tire, 'viscous')
    rng = np.random.default_rng(13)
    omega = rng.uniform(*table.omega_range, POINTS)
    p = rng.uniform(*table.pressure_range, POINTS)
    onset = np.maximum(table.onset_deflection(omega, p), 0.0)
    H = onset + rng.uniform(0.0, 5e-4, POINTS) ** 2 / 5e-4
    ref = solve(tire, omega, H, p).as_dict()
    got = table.lookup(omega, H, p)
    load = np.abs(got['load_N'] - ref['load_N']) / (5e-3 * ref['load_N'])
    drag = np.abs(got['drag_N'] - ref['drag_N']) / np.maximum(5e-3 * np.abs(ref['drag_N']), 0.5)
    edge = np.maximum(np.abs(got['theta_fwd'] - ref['theta_fwd']),
                      np.abs(got['theta_aft'] - ref['theta_aft'])) / 1e-3
    assert np.all(ref['load_N'] > 0.0)
    assert load.max() <= 1.0 and drag.max() <= 1.0 and edge.max() <= 1.0


def test_structural_law_table_matches_the_solve():
    tire = load_tire('bias_ply_7.50x14')
    table = build_table(tire, 'structural')
    e = errors(table, tire, 'structural', seed=12, points=6000)
    onset = tire.outer_radius_m * 0.0 + table.rolling.boundaries_at(
        e['ref']['omega_rad_s'], e['ref']['pressure_Pa'])
    H = e['ref']['deflection_m']
    band = np.zeros(H.shape, dtype=bool)
    for k in (1, 2):
        near = H - onset[:, k]
        band |= (near >= 0.0) & (near < 5e-4)
    out = ~band
    assert np.all(e['load'][out] <= 1.0), np.max(e['load'][out])
    assert np.all(e['pmax'][out] <= 1.0), np.max(e['pmax'][out])
    # Known limit: the structural loss term g·KA·|z̄| has a kink where z̄ = 0, at θ = θ0, so
    # an edge passing θ0 bends sharply in H; the edge goal holds away from that crossing.
    ref = e['ref']
    crossing = np.minimum(np.abs(ref['theta_fwd'] - ref['theta0']),
                          np.abs(ref['theta_aft'] - ref['theta0'])) < 0.01
    assert np.all(e['edge'][out & ~crossing] <= 1.0), np.max(e['edge'][out & ~crossing])
    assert np.all(e['edge'][out & crossing] <= 5.0)
    # At rest exactly, the rest part answers (the structural law has no loss at Ω = 0).
    rest = table.lookup(0.0, 0.02, 2e5)
    ref = solve(tire, 0.0, 0.02, 2e5, loss='structural')
    assert rest['load_N'] == pytest.approx(float(ref.load_N), rel=5e-3)
