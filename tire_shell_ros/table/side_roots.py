"""
One side of a kinked law on one branch of |z̄|, where its edges pass θ0 apart (``build``).

On a fixed branch (|z̄| read as -z̄ or +z̄ at every θ) every term of Eq. 22 with Eqs. 24-27 is
affine in cos θ0 at a fixed θ, as for the viscous law: Pθ(u) = N_b - cos θ0·G_b(u) on each
side, N_b = Pθ at cos θ0 = 0 and G_b independent of the deflection. A side's edges are the
roots of G_b(u) = N_b/cos θ0 either side of the minimum of G_b, at u* (the peak of Pθ: ahead
of the axle on the forward side, where the viscous term tilts it; at the axle on the aft
side). The root beyond u*, the *down-crossing*, exists from the branch's virtual onset
cos θ0 = N_b/G_b(u*) on and grows like sqrt(H - H_v) from there: the table's sqrt origin.

Where a law's edge lies beyond θ0, Pθ there is the outer branch's, and the edge is the outer
branch's down-crossing even where that branch's Pθ(0+) <= 0, where ``solve`` (first zero
from θ = 0) reports no edge for the branch: ``down_crossing`` finds it. Pure numpy on the
model's ``contact_patch.side_pressure``; arrays of one shape throughout.
"""

import numpy as np

from tire_shell_ros.model import contact_patch, free_wave

# The peak of Pθ at cos θ0 = 1 lies in (0, PEAK_SPAN) (the sec θ terms dominate beyond; the
# model's ``virtual_onset_cos_theta0`` searches the same span).
PEAK_SPAN = 0.8
# Bisection steps: the peak's angle to 1.6/2^53 and a root on [u*, U_MAX] to 1.45/2^53 rad
# (both ~2e-16 rad, the resolution of the angle itself).
STEPS = 53


def _pressure(u, side, cos0, WA, KA, offset, coeffs, law, derivative=False):
    return contact_patch.side_pressure(u, side, cos0, WA, KA, offset, coeffs, law,
                                       derivative=derivative)


def peak_angle(side, WA, KA, offset, coeffs, law):
    """
    Return u* [rad], where Pθ of ``law`` (a branch) on ``side`` peaks, its formula continued.

    Pθ = N_b - cos θ0·G_b(u): the peak's angle does not depend on the deflection, so it is
    found once per (Ω, p0) at cos θ0 = 1, by bisection on the sign of dPθ/du over
    |u| < ``PEAK_SPAN``. The side's formula continued past the axle (u < 0) is the viscous
    law's other side, where the viscous term tilts Pθ forward: a peak there (u* < 0) makes
    the edge grow like sqrt(H - H_v) from a virtual onset below the one where Pθ(0) = 0.
    """
    one = np.ones(np.shape(WA))
    args = (one, WA, KA, offset, coeffs, law)
    lo = np.full(one.shape, -PEAK_SPAN)
    hi = np.full(one.shape, PEAK_SPAN)
    for _ in range(STEPS):
        mid = 0.5 * (lo + hi)
        up = _pressure(mid, side, *args, derivative=True)[1] > 0.0
        lo = np.where(up, mid, lo)
        hi = np.where(up, hi, mid)
    return 0.5 * (lo + hi)


def virtual_onset_cos(u_star, side, WA, KA, offset, coeffs, law):
    """
    Return cos θ0 = N_b/G_b(u*) at which ``law``'s side first has Pθ > 0 (at u*).

    N_b is Pθ at cos θ0 = 0, and G_b(u*) = N_b - Pθ(u*) at cos θ0 = 1. A law that is not affine
    in cos θ0 (a plug-in's may not be) gets an approximate origin, which only moves the sqrt
    coordinate: ``build`` checks the onsets against the solver, and ``down_crossing`` every
    root.
    """
    zero, one = np.zeros(np.shape(WA)), np.ones(np.shape(WA))
    level = _pressure(zero, side, zero, WA, KA, offset, coeffs, law)
    peak = _pressure(u_star, side, one, WA, KA, offset, coeffs, law)
    with np.errstate(divide='ignore', invalid='ignore'):
        return level / (level - peak)


def has_root(u_star, side, cos0, WA, KA, offset, coeffs, law):
    """Return True where Pθ(u*) > 0: the side's down-crossing exists at this cos θ0."""
    return _pressure(u_star, side, cos0, WA, KA, offset, coeffs, law) > 0.0


def down_crossing(u_star, side, cos0, WA, KA, offset, coeffs, law):
    """
    Return the root of Pθ beyond u* >= 0 [rad] (1-D arrays where ``has_root``), by bisection.

    Pθ(u*) > 0 and Pθ(U_MAX) < 0 (the sec⁴ θ term of Eq. 27 dominates there).
    """
    lo = np.array(u_star, dtype=float)
    hi = np.full(lo.shape, contact_patch.U_MAX)
    args = (cos0, WA, KA, offset, coeffs, law)
    for _ in range(STEPS):
        mid = 0.5 * (lo + hi)
        inside = _pressure(mid, side, *args) > 0.0
        lo = np.where(inside, mid, lo)
        hi = np.where(inside, hi, mid)
    return 0.5 * (lo + hi)


def edge_shear(tire, edge, cos0, d, b, WA, KA, PA):
    """
    Return the shear mismatch Q [N] at one edge (Eq. 52), as ``model.solve`` computes it.

    The free shell's z''' at the edge (Eqs. 41-46, on the inflated datum) minus the patch's
    outward z̄''' (Eq. 25's next derivative); d, b that side's decay and wave number.
    """
    z_p = free_wave.inflated_particular_solution(WA, KA, PA)
    S, K = free_wave.edge_constants(edge, cos0, d, b, z_p)
    free = free_wave.free_third_derivative_at_edge(d, b, S, K)
    patch3 = contact_patch.plane_shape(edge, cos0)[3]
    return tire.shear_scale_N * (free - patch3)
