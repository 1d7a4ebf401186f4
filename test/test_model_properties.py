"""
Property tests of the model core.

Random valid inputs, the scalar reference, the free region's derivatives, the inverse and
calibration round trips.
"""

import math

from hypothesis import given, settings, strategies as st
import numpy as np
import pytest

from scalar_reference import edges as scalar_edges, load_and_drag as scalar_load_and_drag
from tire_shell_ros.model import contact_patch, deflection_for_load, Flag, free_wave, solve
from tire_shell_ros.model.calibrate import KA_from_patch_length, loss_from_drag
from tire_shell_ros.model.groups import deflection_from_theta0
from tire_shell_ros.tire_file import load_tire

BIAS = load_tire('bias_ply_7.50x14')
BELTED = load_tire('belted_7.50x14')

tires = st.sampled_from([BIAS, BELTED])
omegas = st.floats(0.0, 164.0)
theta0s = st.floats(0.3, 0.5)
pressures = st.floats(1.0e5, 3.5e5)
losses = st.sampled_from(['viscous', 'structural'])


@settings(max_examples=60, deadline=None)
@given(tires, omegas, theta0s, pressures, losses)
def test_outputs_finite_and_edges_inside_quarter_turn(tire, omega, theta0, pressure, loss):
    sol = solve(tire, omega, deflection_from_theta0(tire, theta0), pressure, loss=loss)
    for name, value in sol.as_dict().items():
        assert np.all(np.isfinite(value)), name
    assert 0 < float(sol.theta_fwd) < math.pi / 2
    assert 0 < float(sol.theta_aft) < math.pi / 2
    assert not sol.flags & (Flag.INPUT_INVALID | Flag.EDGE_NOT_FOUND | Flag.NO_CONTACT)


@settings(max_examples=40, deadline=None)
@given(tires, omegas, pressures, losses)
def test_load_monotone_in_deflection(tire, omega, pressure, loss):
    H = deflection_from_theta0(tire, np.linspace(0.05, 0.6, 60))
    load = solve(tire, omega, H, pressure, loss=loss).load_N
    assert np.all(np.diff(load) >= 0)
    assert load[-1] > load[0]


@pytest.mark.parametrize('loss', ['viscous', 'structural'])
def test_vectorized_edges_match_scalar_brentq(loss):
    rng = np.random.default_rng(7)
    n = 60
    omega = rng.uniform(0, 164, n)
    H = deflection_from_theta0(BIAS, rng.uniform(0.25, 0.55, n))
    p = rng.uniform(1e5, 3.5e5, n)
    for tire in (BIAS, BELTED):
        sol = solve(tire, omega, H, p, loss=loss)
        reference = np.array([scalar_edges(tire, *point, loss=loss)
                              for point in zip(omega, H, p)])
        assert np.max(np.abs(sol.theta_fwd - reference[:, 0])) < 1e-9
        assert np.max(np.abs(sol.theta_aft - reference[:, 1])) < 1e-9
        load_drag = np.array([scalar_load_and_drag(tire, *point, loss=loss)
                              for point in zip(omega, H, p)])
        np.testing.assert_allclose(sol.load_N, load_drag[:, 0], rtol=1e-8)
        np.testing.assert_allclose(sol.drag_N, load_drag[:, 1], rtol=1e-6, atol=1e-6)


def test_decay_root_solves_eq38_in_every_regime():
    WA = np.array([0.0, 10.0, 33.6, 40.0, 120.0, 300.0])
    for CWA in (0.0, 1e-3, 5.0, 40.0):
        d, b_f, b_a = free_wave.wave_numbers(WA, 350.0, CWA)
        y = d * d
        residual = (-4 * y**3 - 2 * (2 + WA) * y**2
                    + (1 + 350 - WA - (2 + WA) ** 2 / 4) * y + (CWA / 4) ** 2)
        assert np.all(np.abs(residual) < 1e-9 * (1 + (2 + WA) ** 2))
        assert np.all(d >= 0)
        for q in (-d + 1j * b_f, d + 1j * b_a):   # Eq. 32 holds for both roots
            quartic = q**4 + (2 + WA) * q**2 - CWA * q + (1 + 350 - WA)
            good = np.isfinite(q)
            assert np.all(np.abs(quartic[good]) < 1e-7 * (1 + np.abs(q[good]) ** 4 + 351))


def test_plane_shape_derivatives_match_finite_differences():
    theta = np.linspace(-0.6, 0.6, 13)
    h = 1e-4
    parts = contact_patch.plane_shape(theta, math.cos(0.375))
    for k in range(5):
        plus = contact_patch.plane_shape(theta + h, math.cos(0.375))[k]
        minus = contact_patch.plane_shape(theta - h, math.cos(0.375))[k]
        np.testing.assert_allclose((plus - minus) / (2 * h), parts[k + 1], rtol=1e-6, atol=1e-7)


def test_free_region_matches_patch_and_third_derivative():
    """Eq. 46 matches deflection and slope at the edge (Eq. 45); z''' (Eq. 50) by differences."""
    d, b, z_p, edge, cos0 = 1.3, 4.1, 0.2, 0.3, math.cos(0.375)
    S, K = free_wave.edge_constants(edge, cos0, d, b, z_p)
    z0, z1, *_ = contact_patch.plane_shape(edge, cos0)
    h = 1e-3
    s = np.array([0.0, h, 2 * h, 3 * h, -h, -2 * h])
    z = free_wave.free_shape(s, d, b, S, K, z_p)
    assert z[0] == pytest.approx(float(z0), abs=1e-14)
    assert (z[1] - z[4]) / (2 * h) == pytest.approx(float(z1), rel=1e-5)
    third = (z[2] - 2 * z[1] + 2 * z[4] - z[5]) / (2 * h**3)
    assert third == pytest.approx(float(free_wave.free_third_derivative_at_edge(d, b, S, K)),
                                  rel=1e-4)


@settings(max_examples=30, deadline=None)
@given(tires, omegas, theta0s, pressures)
def test_inverse_load_round_trip(tire, omega, theta0, pressure):
    H = float(deflection_from_theta0(tire, theta0))
    load = float(solve(tire, omega, H, pressure).load_N)
    assert float(deflection_for_load(tire, load, omega, pressure)) == pytest.approx(H, abs=1e-9)


@pytest.mark.parametrize('KA', [120.0, 190.0, 350.0, 800.0])
def test_calibration_round_trip_KA(KA):
    tire = BIAS.replace(KA=KA)
    H = float(deflection_from_theta0(tire, 0.4))
    sol = solve(tire, 0.0, H)
    length = float(sol.x_fwd_m - sol.x_aft_m)
    assert KA_from_patch_length(BIAS, H, length) == pytest.approx(KA, abs=1e-6)


@pytest.mark.parametrize('loss,attr', [('viscous', 'viscous_c_bar'),
                                       ('structural', 'structural_g')])
def test_calibration_round_trip_loss(loss, attr):
    H = float(deflection_from_theta0(BELTED, 0.375))
    drag = float(solve(BELTED, 70.0, H, loss=loss).drag_N)
    fitted = loss_from_drag(BELTED.replace(**{attr: 0.01}), drag, 70.0, H, loss=loss)
    assert fitted == pytest.approx(getattr(BELTED, attr), rel=1e-6)


def test_invalid_inputs_become_nan_and_flag():
    sol = solve(BIAS, [np.nan, 10.0, 10.0, np.inf, 10.0], [0.02, -0.01, 0.02, 0.02, 0.02],
                [2e5, 2e5, -1.0, 2e5, 2e5])
    bad = sol.flags & Flag.INPUT_INVALID != 0
    assert bad.tolist() == [True, True, True, True, False]
    assert np.all(np.isnan(sol.load_N[:4])) and np.isfinite(sol.load_N[4])


def test_negative_speed_solved_as_reverse_and_flagged():
    sol = solve(BIAS, [-50.0, 50.0], 0.02)
    assert sol.flags[0] & Flag.REVERSED_ROTATION and not sol.flags[1] & Flag.REVERSED_ROTATION
    assert sol.load_N[0] == sol.load_N[1]


@pytest.mark.parametrize('side', [+1, -1])
def test_structural_free_region_equivalent_damping_solves_eq64(side):
    WA = np.linspace(0.0, 150.0, 16)
    for KA, g in ((350.0, 0.2), (190.0, 0.5)):
        cwa = free_wave.structural_equivalent_CWA(WA, KA, g * KA, side)
        y, b_f_sq, b_a_sq = free_wave.wave_numbers_squared(WA, KA, cwa)
        q_sq = y + (b_f_sq if side > 0 else b_a_sq)     # |q|², also on an overdamped side
        np.testing.assert_allclose(cwa * np.sqrt(q_sq), g * KA, rtol=1e-10)


@pytest.mark.parametrize('tire', [BIAS, BELTED], ids=['bias', 'belted'])
def test_virtual_onset_is_where_the_viscous_pressure_first_touches_zero(tire):
    # Pθ = N - cos θ0·G(θ): at cos θ0 = N/G_min the peak of Pθ over θ > 0 is exactly 0, and
    # the virtual onset lies below the onset (contact at H_c, where Pθ(0) = 0).
    from tire_shell_ros.model.groups import dimensionless_groups
    from tire_shell_ros.model.solve import contact_onset_cos_theta0, virtual_onset_cos_theta0
    omega = np.linspace(0.0, 160.0, 9)[:, None]
    p0 = np.array([1.0e5, 2.2e5, 3.5e5])[None, :]
    g = dimensionless_groups(tire, omega, p0)
    WA, PA, CWA = np.broadcast_arrays(g['WA'], g['PA'], g['CWA'])
    c_v = virtual_onset_cos_theta0(tire, WA, PA, CWA)
    c_on = contact_onset_cos_theta0(tire, WA, PA, CWA, 'viscous')
    assert np.all(c_v >= c_on - 1e-15) and np.all(c_v[1:] > c_on[1:])
    KA = np.full(WA.shape, tire.KA)
    theta = np.linspace(0.0, 0.6, 6001)[:, None, None]
    offset = contact_patch.static_offset(WA, KA, PA)
    peak = contact_patch.side_pressure(theta, 1.0, c_v, WA, KA, offset, CWA, 'viscous').max(0)
    assert np.all(peak <= 1e-12) and np.all(peak > -1e-5)   # the grid misses the top by ~h²·G
    deeper = c_v * (1.0 - 1e-4)
    peak = contact_patch.side_pressure(theta, 1.0, deeper, WA, KA, offset, CWA, 'viscous').max(0)
    assert np.all(peak > 0.0)


@pytest.mark.parametrize('tire', [BIAS, BELTED], ids=['bias', 'belted'])
def test_structural_edges_pass_theta0_at_the_kink_deflection(tire):
    # Where N > 8 + KA (contact at any deflection) both edges cross θ0 at one deflection H_k.
    from tire_shell_ros.model.groups import dimensionless_groups
    from tire_shell_ros.model.solve import structural_kink_cos_theta0
    omega, p0 = np.array([100.0, 130.0, 160.0]), np.array([3.0e5, 2.0e5, 1.5e5])
    g = dimensionless_groups(tire, omega, p0)
    c_k = structural_kink_cos_theta0(g['WA'], tire.KA, g['PA'])
    assert np.all(c_k < 1.0)
    sol = solve(tire, omega, tire.outer_radius_m * (1.0 - c_k), p0, loss='structural')
    np.testing.assert_allclose(sol.theta_fwd, sol.theta0, atol=1e-9)
    np.testing.assert_allclose(sol.theta_aft, sol.theta0, atol=1e-9)
    # At low speed (patch onset above H = 0) there is no crossing at any H >= 0.
    g = dimensionless_groups(tire, 10.0, 2e5)
    assert structural_kink_cos_theta0(g['WA'], tire.KA, g['PA']) > 1.0


def test_below_flat_changes_nothing_at_h_above_zero_and_continues_below():
    rng = np.random.default_rng(4)
    omega, H, p = rng.uniform(0, 160, 300), rng.uniform(0, 0.04, 300), rng.uniform(1e5, 3.5e5, 300)
    for loss in ('viscous', 'structural'):
        a = solve(BIAS, omega, H, p, loss=loss).as_dict()
        b = solve(BIAS, omega, H, p, loss=loss, below_flat=True).as_dict()
        for name in a:
            np.testing.assert_array_equal(a[name], b[name], err_msg=name)
    # At 160 rad/s the patch exists at H < 0: the fields continue smoothly through H = 0.
    H = np.array([-2e-4, -1e-4, 0.0, 1e-4, 2e-4])
    assert np.all(solve(BIAS, 160.0, H[:2], 2e5).flags & Flag.INPUT_INVALID)
    sol = solve(BIAS, 160.0, H, 2e5, below_flat=True)
    assert not np.any(sol.flags & (Flag.INPUT_INVALID | Flag.NO_CONTACT))
    assert np.all(np.isnan(sol.theta0[:2])) and np.all(np.isfinite(sol.load_N))
    second = np.diff(sol.load_N, 2)     # the same curvature either side of H = 0: no kink
    np.testing.assert_allclose(second, second[1], rtol=0.02)


@pytest.mark.parametrize('tire', [BIAS, BELTED], ids=['bias', 'belted'])
def test_structural_edges_are_the_inner_branch_above_the_kink_and_outer_below(tire):
    from tire_shell_ros.model.contact_patch import STRUCTURAL_INNER, STRUCTURAL_OUTER
    from tire_shell_ros.model.groups import dimensionless_groups
    from tire_shell_ros.model.solve import structural_kink_cos_theta0
    rng = np.random.default_rng(8)
    omega, H, p = rng.uniform(1, 160, 400), rng.uniform(0, 0.04, 400), rng.uniform(1e5, 3.5e5, 400)
    g = dimensionless_groups(tire, omega, p)
    outer = H < tire.outer_radius_m * (1.0 - structural_kink_cos_theta0(g['WA'], tire.KA, g['PA']))
    assert 0 < outer.sum() < outer.size
    true = solve(tire, omega, H, p, loss='structural')
    inner_s = solve(tire, omega, H, p, loss=STRUCTURAL_INNER)
    outer_s = solve(tire, omega, H, p, loss=STRUCTURAL_OUTER)
    for edge in ('theta_fwd', 'theta_aft'):
        pick = np.where(outer, getattr(outer_s, edge), getattr(inner_s, edge))
        np.testing.assert_allclose(pick, getattr(true, edge), atol=1e-10)
