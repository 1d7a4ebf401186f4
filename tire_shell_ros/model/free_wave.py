"""
The free shell fore and aft of the patch (section V).

Decay d, wave numbers b_F, b_A (Eqs. 38-40), the standing-wave critical speed, the constants
of Eq. 46, the deflection shape (Eqs. 41b, 44) and the edge shear mismatch (Eqs. 49-52).
"""

import numpy as np


def decay_squared(WA, KA, CWA, max_iter=60):
    """
    Return the positive real root d² of Eq. 38, for every point.

    Eq. 38 in y = d² is f(y) = -4y³ - 2(2+WA)y² + B·y + (CWA/4)² with
    B = 1 + KA - WA - (2+WA)²/4. f(0) >= 0 and f is concave for y > 0, so there is exactly one
    positive root whatever the sign of B (below or above the critical speed). Newton from a point
    with f <= 0 to its right converges monotonically to it.

    Returns
    -------
    ndarray
        d² >= 0 (0 only when CWA = 0 and B <= 0: undamped waves past the critical speed).

    """
    WA, KA, CWA = np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in (WA, KA, CWA)))
    B = 1.0 + KA - WA - 0.25 * (2.0 + WA) ** 2
    C = (0.25 * CWA) ** 2
    two_wa = 2.0 * (2.0 + WA)
    # f(y) <= -4y³ + max(B,0)·y + C <= 0 once 2y³ >= max(B,0)·y and 2y³ >= C.
    y = np.maximum(np.sqrt(np.maximum(B, 0.0) / 2.0), np.cbrt(C / 2.0))
    y = np.where(np.isfinite(y), y, np.nan)
    for _ in range(max_iter):
        f = ((-4.0 * y - two_wa) * y + B) * y + C
        slope = (-12.0 * y - 2.0 * two_wa) * y + B
        with np.errstate(divide='ignore', invalid='ignore'):
            step = np.where(slope < 0.0, f / slope, 0.0)
        y_new = np.maximum(y - step, 0.0)
        converged = np.abs(y_new - y) <= 1e-15 * np.maximum(y, 1e-300)
        y = y_new
        if np.all(converged | ~np.isfinite(y)):
            break
    return y


def wave_numbers_squared(WA, KA, CWA):
    """
    d², b_F², b_A² from Eqs. 38-40, with the signs Eq. 39 gives.

    Eq. 39 with -d gives b_F and with +d gives b_A (Eq. 40). CWA/(4d) is computed as
    sqrt(C/d²), whose limit sqrt(-B) at CWA -> 0 past the critical speed keeps the undamped
    wave numbers b² = (2+WA)/2 ± sqrt(-B) instead of 0/0. b² < 0 means that side's free
    solution does not oscillate (two real roots: overdamped); d² + b² is then still the product
    of those roots, so |q| = sqrt(d² + b²) stays meaningful for Eq. 64.
    """
    WA, KA, CWA = np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in (WA, KA, CWA)))
    y = decay_squared(WA, KA, CWA)
    B = 1.0 + KA - WA - 0.25 * (2.0 + WA) ** 2
    with np.errstate(divide='ignore', invalid='ignore'):
        ratio = np.where(y > 0.0, np.sqrt((0.25 * CWA) ** 2 / y), np.sqrt(np.maximum(-B, 0.0)))
    half = 0.5 * (2.0 + WA)
    return y, y + ratio + half, y - ratio + half      # Eq. 39 with -d, +d (Eq. 40)


def wave_numbers(WA, KA, CWA):
    """
    Decay d and wave numbers b_F, b_A from Eqs. 38-40 (see ``wave_numbers_squared``).

    Returns
    -------
    d, b_F, b_A : ndarray
        Per radian; b = 0 on an overdamped side (b² < 0, no oscillation).

    """
    y, b_fwd_sq, b_aft_sq = wave_numbers_squared(WA, KA, CWA)
    return np.sqrt(y), np.sqrt(np.maximum(b_fwd_sq, 0.0)), np.sqrt(np.maximum(b_aft_sq, 0.0))


def critical_WA(KA):
    """
    WA at which the undamped positive root of Eq. 38 vanishes: (2+WA)²/4 = 1+KA-WA.

    Solving WA² + 8·WA - 4·KA = 0 for its positive root.
    """
    return -4.0 + 2.0 * np.sqrt(4.0 + np.asarray(KA, dtype=float))


def structural_equivalent_CWA(WA, KA, gKA, side, iterations=60, rtol=1e-13, *,
                              viscous_CWA=None):
    """
    Return the viscous-equivalent CWA of the structural law in the free region (Eq. 64).

    Eq. 64 writes the structural loss as a viscous one with c = g·KA·|z̄/z̄'|. For a free wave
    z̄ ∝ exp(qθ) the ratio |z̄/z̄'| is 1/|q| with q = ∓d + i·b of that side, so CWA solves
    CWA·|q(CWA)| = g·KA; q itself depends on CWA through Eqs. 38-39. Solved per side by the
    Illinois method on a bracket [0, hi] that is doubled until it holds the root.

    With ``viscous_CWA`` (the combined law) a viscous CWA_v acts beside the structural loss:
    CWA = CWA_v + g·KA/|q(CWA)|, i.e. (CWA - CWA_v)·|q(CWA)| = g·KA, on [CWA_v, hi].

    Returns
    -------
    ndarray
        CWA_eq (0, or CWA_v, where g·KA is 0, i.e. at rest).

    """
    WA, KA, gKA = np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in (WA, KA, gKA)))
    shape = WA.shape
    WA, KA, gKA = WA.ravel(), KA.ravel(), gKA.ravel()
    if viscous_CWA is None:
        base = None
        result = np.zeros(WA.size)
    else:
        base = np.broadcast_to(np.asarray(viscous_CWA, dtype=float), shape).ravel()
        result = base.copy()

    def mismatch(cwa, idx):
        y, b_fwd_sq, b_aft_sq = wave_numbers_squared(WA[idx], KA[idx], cwa)
        q_sq = y + (b_fwd_sq if side > 0 else b_aft_sq)
        own = cwa if base is None else cwa - base[idx]
        return own * np.sqrt(np.maximum(q_sq, 0.0)) - gKA[idx]

    work = np.nonzero(gKA > 0.0)[0]
    lo = np.zeros(work.size) if base is None else base[work].copy()
    f_lo = -gKA[work]
    hi = gKA[work].copy() if base is None else base[work] + gKA[work]
    f_hi = mismatch(hi, work)
    for _ in range(60):
        short = f_hi < 0.0
        if not np.any(short):
            break
        lo, f_lo = np.where(short, hi, lo), np.where(short, f_hi, f_lo)
        hi = np.where(short, 2.0 * hi, hi)
        f_hi = np.where(short, mismatch(hi, work), f_hi)
    last = np.zeros(work.size)
    for _ in range(iterations):
        if work.size == 0:
            break
        c = hi - f_hi * (hi - lo) / (f_hi - f_lo)
        c = np.where(np.isfinite(c) & (c > lo) & (c < hi), c, 0.5 * (lo + hi))
        f_c = mismatch(c, work)
        below = f_c < 0.0
        f_hi = np.where(below & (last < 0), 0.5 * f_hi, f_hi)   # Illinois: stale end halved
        f_lo = np.where(~below & (last > 0), 0.5 * f_lo, f_lo)
        lo, f_lo = np.where(below, c, lo), np.where(below, f_c, f_lo)
        hi, f_hi = np.where(below, hi, c), np.where(below, f_hi, f_c)
        last = np.where(below, -1.0, 1.0)
        result[work] = c
        keep = ~((hi - lo <= rtol * hi) | (f_c == 0.0))
        work, lo, hi, f_lo, f_hi, last = (
            work[keep], lo[keep], hi[keep], f_lo[keep], f_hi[keep], last[keep])
    return result.reshape(shape)


def particular_solution(WA, KA, PA):
    """z_p = (PA + WA)/(1 + KA - WA), Eq. 30, from the undeformed shell; NaN if 1 + KA <= WA."""
    den = 1.0 + KA - WA
    with np.errstate(divide='ignore', invalid='ignore'):
        return np.where(den > 0.0, (PA + WA) / den, np.nan)


def inflated_particular_solution(WA, KA, PA):
    """
    Return the free shell's level from the inflated shell, z_p - PA/(1 + KA) (Eqs. 20-22, 30).

    Eq. 24's z̄ is measured from the inflated shell (Eq. 21 subtracts Eq. 20's inflation
    deflection PA/(1 + KA)); Eq. 30's z_p from the undeformed one. The constant solution of
    Eq. 22 itself with Pθ = 0 is (1 + KA - WA)·z̄ = WA·(1 + PA/(1 + KA)), which is that
    difference: (PA + WA)/(1 + KA - WA) - PA/(1 + KA). Eq. 46 as printed subtracts z_p from z̄,
    mixing the two datums. This level vanishes at rest, so the static free shell relaxes to the
    inflated radius and the static edge shear Q is small, as section V says static tests show
    (docs/model.md). NaN where 1 + KA - WA <= 0.
    """
    den = 1.0 + KA - WA
    with np.errstate(divide='ignore', invalid='ignore'):
        return np.where(den > 0.0, WA * (1.0 + PA / (1.0 + KA)) / den, np.nan)


def edge_constants(edge, cos_theta0, d, b, z_p):
    """
    Constants of Eq. 46 for one side: (C, D) forward (46a-b) or (-A', B') aft (46c-d).

    ``z_p`` is the free shell's level on z̄'s datum: ``inflated_particular_solution``, not the
    printed Eq. 46's (PA + WA)/(1 + KA - WA), which mixes two datums.

    The free solution e^{-d·s}(S·sin b·s + K·cos b·s) (s measured outward from the edge) matches
    the patch's deflection (Eq. 24) and outward slope (Eq. 25) at the edge, Eq. 45. Returns
    (S, K): S = C or -A', K = D or B'.
    """
    cos_e = np.cos(edge)
    K = (cos_theta0 / cos_e - 1.0) - z_p                           # Eq. 46a / 46c
    with np.errstate(divide='ignore', invalid='ignore'):
        S = (d / b) * K + (np.sin(edge) * cos_theta0 / cos_e**2) / b  # Eq. 46b / 46d
    return S, K


def free_shape(s, d, b, S, K, z_p):
    """Free deflection z at s >= 0 [rad] outward from an edge, Eqs. 41b/44 + z_p (z̄'s datum)."""
    return np.exp(-d * s) * (S * np.sin(b * s) + K * np.cos(b * s)) + z_p


def free_third_derivative_at_edge(d, b, S, K):
    """
    Z''' at the edge (s = 0) of e^{-d·s}(S·sin b·s + K·cos b·s), Eqs. 50-51 at θ1 = 0.

    With q = -d + i·b the function is Re[(K - iS)·e^{qs}], so z'''(0) = K·Re q³ + S·Im q³ =
    K(3db² - d³) + S(3d²b - b³). (Eq. 50 as printed has 2db² where this derivation, and Eq.
    51's own D term, give 2d²b; we use the derivative, checked numerically in the tests.)
    """
    return K * (3.0 * d * b * b - d**3) + S * (3.0 * d * d * b - b**3)
