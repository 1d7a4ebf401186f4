"""The model against the report's own statements (sections IV-VII), one test each."""

import numpy as np
import pytest

from tire_shell_ros.model import Flag, solve
from tire_shell_ros.model.groups import deflection_from_theta0
from tire_shell_ros.model.units import LBF_N, MPH_mps, PSI_Pa
from tire_shell_ros.tire_file import load_tire

THETA0 = 0.375   # the report's fixed deflection, Figs. 5-15


@pytest.fixture(scope='module')
def bias():
    return load_tire('bias_ply_7.50x14')


@pytest.fixture(scope='module')
def belted():
    return load_tire('belted_7.50x14')


def at_mph(tire, mph, psi=24.0, loss='viscous', theta0=THETA0):
    omega = np.asarray(mph, dtype=float) * MPH_mps / tire.outer_radius_m
    return solve(tire, omega, deflection_from_theta0(tire, theta0), psi * PSI_Pa, loss=loss)


def test_omega_per_mph_matches_eq54(bias):
    """Eq. 54: Ω = 1.32 rad/s per mph with a0 = 13.35 in."""
    assert MPH_mps / bias.outer_radius_m == pytest.approx(1.32, abs=0.005)


@pytest.mark.parametrize('loss', ['viscous', 'structural'])
def test_static_patch_symmetric_and_drag_zero(bias, loss):
    sol = at_mph(bias, 0.0, loss=loss)
    assert sol.theta_fwd == pytest.approx(float(sol.theta_aft), abs=1e-12)
    assert float(sol.drag_N) == pytest.approx(0.0, abs=1e-9)
    assert float(sol.load_N) > 0


def test_bias_ply_patch_longer_than_belted_at_rest(bias, belted):
    """Section VI, Fig. 5: the bias ply static patch is considerably longer."""
    b, r = at_mph(bias, 0.0), at_mph(belted, 0.0)
    assert float(b.theta_fwd + b.theta_aft) > 1.1 * float(r.theta_fwd + r.theta_aft)


def test_bias_ply_edges_both_move_forward_with_speed(bias):
    """Fig. 5: for the bias ply tire the forward and aft edges both move forward."""
    sol = at_mph(bias, np.arange(0.0, 101.0, 10.0))
    assert np.all(np.diff(sol.theta_fwd) > 0)      # forward edge further ahead
    assert np.all(np.diff(sol.theta_aft) < 0)      # aft edge comes forward


def test_viscous_drag_grows_with_speed_and_pressure(bias, belted):
    """Fig. 7: drag increases with velocity and is greater at higher inflation pressure."""
    for tire in (bias, belted):
        low = at_mph(tire, np.arange(0.0, 91.0, 10.0), psi=24.0)
        high = at_mph(tire, np.arange(0.0, 91.0, 10.0), psi=40.0)
        assert np.all(np.diff(low.drag_N) > 0)
        assert np.all(high.drag_N[1:] > low.drag_N[1:])


def test_decay_drops_sharply_and_forward_wavenumber_grows(bias):
    """Fig. 10: d drops abruptly from 20 to 100 mph; b_F rises rapidly (plotted at 1/10)."""
    sol = at_mph(bias, [20.0, 100.0])
    assert sol.decay_d[1] < 0.2 * sol.decay_d[0]
    assert sol.wavenumber_fwd[1] > 2.0 * sol.wavenumber_fwd[0]


def test_aft_wavenumber_rises_then_falls(bias):
    """Fig. 10: b_A first increases, then decreases with speed."""
    sol = at_mph(bias, np.arange(0.0, 121.0, 5.0))
    peak = int(np.argmax(sol.wavenumber_aft))
    assert 0 < peak < sol.wavenumber_aft.size - 1
    assert sol.wavenumber_aft[-1] < sol.wavenumber_aft[peak]


def test_wave_parameters_independent_of_deflection(bias):
    """End of section VI: d, b_F, b_A (and the critical speed) do not depend on deflection."""
    omega = np.full(4, 60.0)
    sol = solve(bias, omega, deflection_from_theta0(bias, np.array([0.3, 0.35, 0.45, 0.5])))
    for field in ('decay_d', 'wavenumber_fwd', 'wavenumber_aft', 'critical_speed_mps'):
        values = getattr(sol, field)
        assert np.ptp(values) <= 1e-12 * np.max(np.abs(values)), field


@pytest.mark.parametrize('name,quoted_psi', [('bias_ply_7.50x14', 28.5), ('belted_7.50x14', 25.5)])
def test_static_max_contact_pressure_matches_report(name, quoted_psi):
    """Section VII: static maxima about 28.5 psi (bias) and 25.5 psi (belted) at 24 psi."""
    sol = at_mph(load_tire(name), 0.0)
    assert float(sol.max_pressure_Pa) / PSI_Pa == pytest.approx(quoted_psi, rel=0.10)


def test_structural_drag_peaks_at_low_speed_then_falls(bias, belted):
    """Fig. 13: hysteresis drag peaks at low velocity (the 20 mph point) then decreases."""
    for tire in (bias, belted):
        sol = at_mph(tire, [0.0, 20.0, 60.0, 100.0, 120.0], loss='structural')
        assert sol.drag_N[0] == pytest.approx(0.0, abs=1e-9)
        assert sol.drag_N[1] > 0
        assert np.all(np.diff(sol.drag_N[1:]) < 0)


def test_structural_belted_load_grows_remarkably(bias, belted):
    """Fig. 12: the belted tire's load grows faster with speed than the bias ply's."""
    b = at_mph(bias, [0.0, 120.0], loss='structural')
    r = at_mph(belted, [0.0, 120.0], loss='structural')
    assert r.load_N[1] / r.load_N[0] > b.load_N[1] / b.load_N[0]


def test_bias_ply_structural_load_dips_before_rising(bias):
    """Section VII: the bias ply load first decreases with speed, then increases."""
    sol = at_mph(bias, [0.0, 5.0, 20.0, 60.0, 120.0], loss='structural')
    assert sol.load_N[1] < sol.load_N[0]
    assert np.all(np.diff(sol.load_N[1:]) > 0)


def test_critical_speed_where_undamped_root_vanishes(bias):
    """DESIGN: at zero damping the positive root vanishes where (2+WA)²/4 = 1+KA-WA."""
    sol = solve(bias.replace(viscous_c_bar=0.0), 10.0, 0.02)
    v_c = float(sol.critical_speed_mps)
    below = solve(bias.replace(viscous_c_bar=0.0), 0.999 * v_c / bias.outer_radius_m, 0.02)
    above = solve(bias.replace(viscous_c_bar=0.0), 1.001 * v_c / bias.outer_radius_m, 0.02)
    WA = float(solve(bias, v_c / bias.outer_radius_m, 0.02).WA)
    assert (2 + WA) ** 2 / 4 == pytest.approx(1 + bias.KA - WA, rel=1e-9)
    assert float(below.decay_d) > 0.01 and float(above.decay_d) == 0.0
    assert above.flags & Flag.PAST_CRITICAL_SPEED and not below.flags & Flag.PAST_CRITICAL_SPEED


def test_no_contact_below_onset(bias):
    """A light deflection where Pθ(0) <= 0 has no patch: zero load, flagged."""
    sol = solve(bias, 0.0, [0.001, 0.03])
    assert sol.flags[0] & Flag.NO_CONTACT and sol.load_N[0] == 0.0
    assert not sol.flags[1] & Flag.NO_CONTACT and sol.load_N[1] > 0


def test_load_about_the_report_magnitude(bias):
    """Sanity of units: a 7.50x14 at 24 psi and θ0 = 0.375 carries several hundred lbf."""
    load_lbf = float(at_mph(bias, 0.0).load_N) / LBF_N
    # A NaN load fails this too: every comparison with NaN is false.
    assert 500 < load_lbf < 1500
