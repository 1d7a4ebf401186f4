"""Dimensionless groups of the shell equation (Eqs. 12-18), broadcast over operating points."""

import numpy as np


def dimensionless_groups(tire, omega_rad_s, pressure_Pa):
    """
    Return Ω̄, WA, CWA, PA for a tire at wheel speeds and inflation pressures.

    Parameters
    ----------
    tire : Tire
        Shell constants.
    omega_rad_s : array_like
        Wheel angular speed Ω [rad/s], >= 0.
    pressure_Pa : array_like
        Inflation pressure p0 [Pa].

    Returns
    -------
    dict
        ``Omega`` (Ω̄ = Ω·a/c1, Eq. 14), ``WA`` (Ω̄²/α²), ``CWA`` (c̄·Ω̄/α², viscous law),
        ``PA`` (PO/α² with PO = a·p0/(E·h), Eqs. 16 and 18), all arrays.

    """
    omega = np.asarray(omega_rad_s, dtype=float)
    p0 = np.asarray(pressure_Pa, dtype=float)
    alpha2 = tire.alpha2
    omega_bar = omega * tire.structural_radius_m / tire.wave_speed_mps          # Eq. 14
    wa = omega_bar**2 / alpha2                                                   # Eq. 18
    cwa = tire.viscous_c_bar * omega_bar / alpha2                                # Eq. 18
    po = tire.structural_radius_m * p0 / (tire.youngs_modulus_Pa * tire.thickness_m)  # Eq. 16
    pa = po / alpha2                                                             # Eq. 18
    return {'Omega': omega_bar, 'WA': wa, 'CWA': cwa, 'PA': pa}


def omega_from_WA(tire, wa):
    """Invert WA = Ω̄²/α² for the wheel speed Ω [rad/s] (used for the critical speed)."""
    omega_bar = np.sqrt(np.asarray(wa, dtype=float) * tire.alpha2)
    return omega_bar * tire.wave_speed_mps / tire.structural_radius_m


def theta0_from_deflection(tire, deflection_m):
    """Half-angle θ0 of the flattened arc for a deflection H = a0·(1 - cos θ0) (Fig. 4)."""
    ratio = 1.0 - np.asarray(deflection_m, dtype=float) / tire.outer_radius_m
    with np.errstate(invalid='ignore'):
        return np.arccos(np.clip(ratio, -1.0, 1.0))


def deflection_from_theta0(tire, theta0):
    """Deflection H = a0·(1 - cos θ0) [m] (Fig. 4)."""
    return tire.outer_radius_m * (1.0 - np.cos(np.asarray(theta0, dtype=float)))
