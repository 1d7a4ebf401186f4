"""
Distributions along the tire at one operating point.

Contact pressure over the patch and the radial deflection shape all around it (patch, Eq. 24;
free regions, Eqs. 41b and 44).

For plots and figures; the hot path (``solve``) only needs the edges and the peak.
"""

import numpy as np

from tire_shell_ros.model import contact_patch, free_wave, loss_registry
from tire_shell_ros.model.groups import dimensionless_groups, theta0_from_deflection
from tire_shell_ros.model.solve import solve


def _point_terms(tire, omega_rad_s, deflection_m, pressure_Pa, law):
    groups = dimensionless_groups(tire, abs(float(omega_rad_s)), float(pressure_Pa))
    WA, PA = float(groups['WA']), float(groups['PA'])
    KA = float(tire.KA)
    coeffs = tuple(float(c) for c in law.coefficients(np.asarray(abs(float(omega_rad_s))),
                                                      groups))
    cos0 = float(np.cos(theta0_from_deflection(tire, deflection_m)))
    return cos0, WA, KA, PA, contact_patch.static_offset(WA, KA, PA), coeffs


def contact_pressure(tire, omega_rad_s, deflection_m, pressure_Pa, theta, loss=None):
    """
    Return the contact pressure p(θ) = p0 + Pθ·E·h·α²/a [Pa] (NaN outside the patch).

    Parameters
    ----------
    tire : Tire
        Shell constants.
    omega_rad_s, deflection_m, pressure_Pa : float
        One operating point (see ``solve``).
    theta : array_like
        Angles from the axle's vertical, positive forward [rad].
    loss : str or LossLaw, optional
        Loss law (see ``solve``); default the tire file's.

    Returns
    -------
    pressure_Pa : ndarray
        Contact pressure; NaN where θ lies outside [-θ_A, θ_F].
    x_m : ndarray
        Ground position of each θ, +x forward [m].

    """
    theta = np.asarray(theta, dtype=float)
    law = loss_registry.law_for(tire, loss)
    sol = solve(tire, omega_rad_s, deflection_m, pressure_Pa, loss=law)
    cos0, WA, KA, _PA, offset, coeff = _point_terms(
        tire, omega_rad_s, deflection_m, pressure_Pa, law)
    side = np.where(theta >= 0.0, 1.0, -1.0)
    p_theta = contact_patch.side_pressure(np.abs(theta), side, cos0, WA, KA, offset, coeff, law)
    inside = (theta <= sol.theta_fwd) & (theta >= -sol.theta_aft)
    pressure = np.where(inside, float(pressure_Pa) + tire.shell_pressure_scale_Pa * p_theta,
                        np.nan)
    x_m = tire.outer_radius_m * cos0 * np.tan(theta)
    return pressure, x_m


def radial_deflection(tire, omega_rad_s, deflection_m, pressure_Pa, theta, loss=None):
    """
    Dimensionless radial deflection z(θ) all around the patch, for drawing standing waves.

    Inside the patch the shell lies on the plane (z̄, Eq. 24); forward of θ_F it is Eq. 41b and
    aft of -θ_A Eq. 44, each plus the free level z_p on z̄'s datum (the inflated shell,
    ``free_wave.inflated_particular_solution``), with the constants of Eq. 46. Multiply by a for
    metres. Beyond |θ| = π the shape has no meaning (indefinite-diameter approximation).
    """
    theta = np.asarray(theta, dtype=float)
    law = loss_registry.law_for(tire, loss)
    sol = solve(tire, omega_rad_s, deflection_m, pressure_Pa, loss=law)
    cos0, WA, KA, PA, _offset, _coeff = _point_terms(
        tire, omega_rad_s, deflection_m, pressure_Pa, law)
    fwd, aft = float(sol.theta_fwd), float(sol.theta_aft)
    z_p = float(free_wave.inflated_particular_solution(WA, KA, PA))
    d_f, d_a = float(sol.decay_d), float(sol.decay_d_aft)
    b_f, b_a = float(sol.wavenumber_fwd), float(sol.wavenumber_aft)
    S_f, K_f = free_wave.edge_constants(fwd, cos0, d_f, b_f, z_p)
    S_a, K_a = free_wave.edge_constants(aft, cos0, d_a, b_a, z_p)
    with np.errstate(invalid='ignore', divide='ignore'):
        patch = cos0 / np.cos(theta) - 1.0                                   # Eq. 24
    ahead = free_wave.free_shape(theta - fwd, d_f, b_f, S_f, K_f, z_p)       # Eq. 41b
    behind = free_wave.free_shape(-theta - aft, d_a, b_a, S_a, K_a, z_p)     # Eq. 44
    return np.where(theta > fwd, ahead, np.where(theta < -aft, behind, patch))
