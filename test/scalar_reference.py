"""
Scalar reference for the patch edges (Eq. 22 with Eqs. 24-27).

One point at a time with math and scipy's brentq, written independently of the vectorized
solver to check it.
"""

import math

from scipy.optimize import brentq


def side_pressure(u, side, theta0, tire, omega_rad_s, pressure_Pa, loss):
    """Pθ at |θ| = u on one side, straight from Eq. 22 (derivatives of Eq. 24 by hand)."""
    alpha2 = tire.thickness_m ** 2 / (12 * tire.structural_radius_m ** 2)
    c1 = math.sqrt(tire.youngs_modulus_Pa / tire.density_kg_m3)
    omega_bar = omega_rad_s * tire.structural_radius_m / c1
    WA = omega_bar ** 2 / alpha2
    PA = tire.structural_radius_m * pressure_Pa / (tire.youngs_modulus_Pa * tire.thickness_m)
    PA /= alpha2
    KA = tire.KA
    theta = side * u
    c, s = math.cos(theta), math.sin(theta)
    r = math.cos(theta0) / c
    z = -(1 - r)
    z1 = r * s / c
    z2 = r * (1 + s * s) / (c * c)
    z4 = r * (5 + 18 * s * s + s ** 4) / c ** 4
    if loss == 'viscous':
        CWA = tire.viscous_c_bar * omega_bar / alpha2
        damping = -CWA * z1
    else:
        sign = (z1 > 0) - (z1 < 0) if omega_rad_s > 0 else 0
        damping = -tire.structural_g * KA * abs(z) * sign
    lhs = z4 + (2 + WA) * z2 + damping + (1 + KA - WA) * z - WA * (1 + PA / (1 + KA))
    return -lhs


def edge(side, tire, omega_rad_s, deflection_m, pressure_Pa, loss='viscous', step=1e-3):
    """First zero of Pθ going out from 0 on one side; 0.0 without contact on that side."""
    theta0 = math.acos(1 - deflection_m / tire.outer_radius_m)

    def f(u):
        return side_pressure(u, side, theta0, tire, omega_rad_s, pressure_Pa, loss)

    u_prev, f_prev = 1e-12, f(1e-12)
    if f_prev <= 0:
        return 0.0
    u = step
    while u < 1.45:
        value = f(u)
        if value <= 0:
            return brentq(f, u_prev, u, xtol=1e-15, rtol=1e-15, maxiter=200)
        u_prev, f_prev = u, value
        u += step
    return math.nan


def edges(tire, omega_rad_s, deflection_m, pressure_Pa, loss='viscous'):
    """(θ_F, θ_A) for one point."""
    return (edge(+1, tire, omega_rad_s, deflection_m, pressure_Pa, loss),
            edge(-1, tire, omega_rad_s, deflection_m, pressure_Pa, loss))


def load_and_drag(tire, omega_rad_s, deflection_m, pressure_Pa, loss='viscous'):
    """Eq. 53 without the shear terms, drag = moment / axle height."""
    fwd, aft = edges(tire, omega_rad_s, deflection_m, pressure_Pa, loss)
    a, bw = tire.structural_radius_m, tire.width_m
    load = pressure_Pa * a * bw * (fwd + aft)
    moment = pressure_Pa * a * a * bw * (fwd ** 2 - aft ** 2) / 2
    return load, moment / (tire.outer_radius_m - deflection_m)
