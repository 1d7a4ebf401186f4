"""
Calibration for a user's own tire, as section IV describes.

- KA from a static contact patch length measured at a known deflection: at rest Eq. 22 is
  Eq. 23, and Pθ = 0 at the measured edge gives KA in closed form.
- The loss coefficient (c̄ for the viscous law, g for the structural one) from a rolling drag
  measured at one speed: drag grows with the coefficient, so a bracketed root finds it.
"""

import numpy as np
from scipy.optimize import brentq

from tire_shell_ros.model import contact_patch
from tire_shell_ros.model.groups import theta0_from_deflection
from tire_shell_ros.model.solve import solve


class CalibrationError(ValueError):
    """Measurements the model cannot reproduce (with the reason)."""


def KA_from_patch_length(tire, deflection_m, patch_length_m):
    """
    Foundation modulus KA that gives a static patch of ``patch_length_m`` at ``deflection_m``.

    Parameters
    ----------
    tire : Tire
        Supplies a0 (the other constants do not enter the static patch).
    deflection_m : float
        Static deflection H [m].
    patch_length_m : float
        Measured contact length on the ground, edge to edge [m].

    Returns
    -------
    float
        KA (dimensionless, Eq. 18).

    """
    theta0 = float(theta0_from_deflection(tire, deflection_m))
    if not (deflection_m > 0 and patch_length_m > 0 and np.isfinite(theta0)):
        raise CalibrationError('deflection and patch length must be positive numbers')
    axle_height = tire.outer_radius_m * np.cos(theta0)
    edge = float(np.arctan(0.5 * patch_length_m / axle_height))
    half_flat = tire.outer_radius_m * np.sin(theta0)
    if edge >= theta0:
        raise CalibrationError(
            f'a static patch of {patch_length_m:.4f} m is at least the flattened chord '
            f'({2 * half_flat:.4f} m) at this deflection: the shell model needs a shorter patch')
    z0, _z1, z2, _z3, z4, _z5 = contact_patch.plane_shape(edge, np.cos(theta0))
    # Eq. 23 at the edge: z'''' + 2 z'' + (1 + KA) z = -Pθ = 0.
    KA = -(z4 + 2.0 * z2) / z0 - 1.0
    if not KA > 0:
        raise CalibrationError(f'the measured patch implies KA = {KA:.3g} <= 0')
    check = solve(tire.replace(KA=float(KA)), 0.0, deflection_m)
    if abs(float(check.theta_fwd) - edge) > 1e-9:
        raise CalibrationError('the measured edge is not the first zero of the patch pressure '
                               'for any KA: check the deflection and length')
    return float(KA)


def loss_from_drag(tire, drag_N, omega_rad_s, deflection_m, pressure_Pa=None, loss='viscous'):
    """
    Loss coefficient that reproduces a measured drag at one operating point.

    Returns
    -------
    float
        c̄ (viscous, Eq. 16) or g (structural, Eq. 56).

    """
    attr = 'viscous_c_bar' if loss == contact_patch.VISCOUS else 'structural_g'
    if not (drag_N > 0 and omega_rad_s > 0):
        raise CalibrationError('drag and speed must be positive to calibrate a loss law')

    def mismatch(coefficient):
        trial = tire.replace(**{attr: coefficient})
        sol = solve(trial, omega_rad_s, deflection_m, pressure_Pa, loss=loss)
        if sol.flags & 1:
            raise CalibrationError('no contact patch at this deflection')
        return float(sol.drag_N) - drag_N

    hi = 1e-3
    while mismatch(hi) < 0.0:
        hi *= 2.0
        if hi > 1e3:
            raise CalibrationError(f'no loss coefficient up to 1e3 reaches {drag_N} N of drag')
    return float(brentq(mismatch, 0.0, hi, xtol=1e-14, rtol=1e-13))
