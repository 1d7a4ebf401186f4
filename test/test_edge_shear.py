"""
The Eq. 46 datum: the free shell matched to the patch on one datum, the inflated shell.

Eq. 24's z̄ is measured from the inflated shell, Eq. 30's z_p from the undeformed one; the
printed Eq. 46 subtracts one from the other. With the consistent level (docs/model.md) the
static edge shear forces are small, as section V says static tests show, where the printed
form gives hundreds of pounds.
"""

import math
import pathlib
import re

import numpy as np
import pytest

from tire_shell_ros.model import contact_patch, free_wave, profiles, solve
from tire_shell_ros.model.groups import deflection_from_theta0, dimensionless_groups
from tire_shell_ros.model.units import LBF_N
from tire_shell_ros.tire_file import load_tire

BIAS = load_tire('bias_ply_7.50x14')
BELTED = load_tire('belted_7.50x14')
THETA0 = 0.375


def _static_shear_lbf(tire, level):
    """Q_F at rest, 24 psi, θ0 = 0.375 [lbf], with the free level ``level(WA, KA, PA)``."""
    sol = solve(tire, 0.0, deflection_from_theta0(tire, THETA0))
    groups = dimensionless_groups(tire, 0.0, tire.inflation_pressure_Pa)
    z_p = level(groups['WA'], tire.KA, groups['PA'])
    cos0 = math.cos(THETA0)
    S, K = free_wave.edge_constants(sol.theta_fwd, cos0, sol.decay_d, sol.wavenumber_fwd, z_p)
    free = free_wave.free_third_derivative_at_edge(sol.decay_d, sol.wavenumber_fwd, S, K)
    patch3 = contact_patch.plane_shape(sol.theta_fwd, cos0)[3]
    return float(tire.shear_scale_N * (free - patch3)) / LBF_N, sol


def test_inflated_level_is_eq30_less_the_inflation_deflection():
    WA = np.array([0.0, 3.0, 12.0])
    KA, PA = 350.0, 40.0
    np.testing.assert_allclose(
        free_wave.inflated_particular_solution(WA, KA, PA),
        free_wave.particular_solution(WA, KA, PA) - PA / (1.0 + KA), rtol=1e-12, atol=1e-15)
    assert free_wave.inflated_particular_solution(0.0, KA, PA) == 0.0   # at rest: none


@pytest.mark.parametrize('tire, low_lbf, high_lbf', [(BIAS, 0.0, 10.0), (BELTED, -50.0, -20.0)])
def test_static_edge_shear_is_small_with_the_consistent_datum(tire, low_lbf, high_lbf):
    consistent, sol = _static_shear_lbf(tire, free_wave.inflated_particular_solution)
    # solve() uses the consistent level, and at rest both edges carry the same force.
    assert float(sol.shear_fwd_N) / LBF_N == pytest.approx(consistent, rel=1e-12)
    assert float(sol.shear_aft_N) == pytest.approx(float(sol.shear_fwd_N), rel=1e-9)
    assert low_lbf < consistent < high_lbf
    # Against the load it is a few per cent at most; the printed datum's is half the load.
    printed, _ = _static_shear_lbf(tire, free_wave.particular_solution)
    load_lbf = float(sol.load_N) / LBF_N
    assert abs(consistent) < 0.06 * load_lbf
    assert printed < -0.5 * load_lbf
    assert printed == pytest.approx(-430.0, rel=0.15) if tire is BIAS else printed < -300.0


def test_static_free_shell_relaxes_to_the_inflated_shell():
    """At rest the free shell starts on the patch edge and tends to z̄ = 0 far from it."""
    H = deflection_from_theta0(BIAS, THETA0)
    sol = solve(BIAS, 0.0, H)
    edge = float(sol.theta_fwd)
    theta = np.array([edge - 1e-9, edge + 1e-9, math.pi])
    z = profiles.radial_deflection(BIAS, 0.0, H, BIAS.inflation_pressure_Pa, theta)
    assert z[0] == pytest.approx(z[1], abs=1e-8)
    # Eq. 41b's envelope |C, D|·exp(-d·s) bounds it: no constant offset is left at θ = π.
    d, b = float(sol.decay_d), float(sol.wavenumber_fwd)
    S, K = free_wave.edge_constants(edge, math.cos(THETA0), d, b, 0.0)
    envelope = math.hypot(float(S), float(K)) * math.exp(-d * (math.pi - edge))
    assert abs(z[2]) <= envelope
    assert envelope < 1e-3 * abs(z[0])


def test_edges_load_drag_and_pressure_do_not_depend_on_the_datum():
    """Only Q_F, Q_A (and the drawn free shell) use the free level; Eq. 53 without them not."""
    H = deflection_from_theta0(BIAS, THETA0)
    sol = solve(BIAS, np.array([0.0, 30.0, 60.0]), H)
    patch_only = BIAS.inflation_pressure_Pa * BIAS.structural_radius_m * BIAS.width_m * (
        sol.theta_fwd + sol.theta_aft)
    np.testing.assert_allclose(sol.load_N, patch_only, rtol=1e-12)
    with_shear = solve(BIAS, np.array([0.0, 30.0, 60.0]), H, include_shear=True)
    np.testing.assert_allclose(with_shear.load_N - sol.load_N,
                               sol.shear_fwd_N + sol.shear_aft_N, rtol=1e-9)


def test_docs_quote_the_static_shear_the_code_computes():
    """docs/model.md's four static shear forces are these, to the digit it prints."""
    text = (pathlib.Path(__file__).resolve().parents[1] / 'docs' / 'model.md').read_text()
    quoted = re.search(r'Q_F = Q_A = (-?[\d.]+) lbf \(bias ply\) and (-?[\d.]+) lbf \(belted\), '
                       r'where the printed form gives\s+(-?[\d.]+) lbf and (-?[\d.]+) lbf',
                       text)
    assert quoted, 'docs/model.md no longer quotes the static edge shear'
    computed = []
    for level, digits in ((free_wave.inflated_particular_solution, 1),
                          (free_wave.particular_solution, 0)):
        for tire in (BIAS, BELTED):
            computed.append(f'{_static_shear_lbf(tire, level)[0]:.{digits}f}')
    assert list(quoted.groups()) == [computed[0], computed[1], computed[2], computed[3]]
