"""
The contact patch: the shell on the plane (Eq. 24) and the pressure holding it (Eq. 22).

Edges are the first zeros of Pθ going out from θ = 0 on each side.

Angles are measured from the point under the axle, positive forward (θ > 0, Fig. 4). Each side
is handled as a function of the magnitude u = |θ| with ``side`` = +1 (forward) or -1 (aft):
the even part of Eq. 22 is the same on both sides and the loss term changes sign.
"""

import numpy as np

from tire_shell_ros.model import loss_laws
from tire_shell_ros.model.loss_laws import COMBINED, STRUCTURAL, VISCOUS

# The shipped laws' names (a plug-in's come from ``model.loss_registry``).
LOSS_LAWS = (VISCOUS, STRUCTURAL, COMBINED)
# The structural law's two smooth branches, |z̄| taken as -z̄ (inside |θ| < θ0, where z̄ < 0)
# or as +z̄ (outside) at every θ: the lookup table tabulates each edge on each branch.
STRUCTURAL_INNER = 'structural_inner'
STRUCTURAL_OUTER = 'structural_outer'
STRUCTURAL_BRANCHES = (STRUCTURAL_INNER, STRUCTURAL_OUTER)
# Shipped laws by name, without a tire: their patch terms need only the coefficients.
_BY_NAME = {}

# Edges are searched on u in (0, U_MAX]; sec(u) and its derivatives blow up at π/2.
U_MAX = 1.45
SCAN_POINTS = 40


def plane_shape(theta, cos_theta0):
    """
    Shell deflection on the plane and its derivatives, Eqs. 24-27 (plus the 3rd and 5th).

    Parameters
    ----------
    theta : array_like
        Angle from the axle's vertical [rad].
    cos_theta0 : array_like
        cos θ0 of the deflection (Fig. 4).

    Returns
    -------
    tuple of ndarray
        z̄, z̄', z̄'', z̄''', z̄'''', z̄''''' (dimensionless, per radian^k).

    """
    sec = 1.0 / np.cos(theta)
    tan = np.tan(theta)
    sec2 = sec * sec
    r = cos_theta0 * sec
    z0 = r - 1.0                                            # Eq. 24
    z1 = r * tan                                            # Eq. 25
    z2 = r * (2.0 * sec2 - 1.0)                             # Eq. 26: (1 + sin²)/cos²
    z3 = r * tan * (6.0 * sec2 - 1.0)                       # d/dθ of Eq. 26
    z4 = r * ((24.0 * sec2 - 20.0) * sec2 + 1.0)            # Eq. 27: (5 + 18 sin² + sin⁴)/cos⁴
    z5 = r * tan * ((120.0 * sec2 - 60.0) * sec2 + 1.0)     # d/dθ of Eq. 27
    return z0, z1, z2, z3, z4, z5


def static_offset(WA, KA, PA):
    """Return WA·(1 + PA/(1 + KA)) of Eq. 22, the centrifugal load on the inflated shell."""
    return WA * (1.0 + PA / (1.0 + KA))


def patch_law(loss):
    """Return the ``LossLaw`` a patch function was given: itself, or a shipped law's name."""
    if isinstance(loss, loss_laws.LossLaw):
        return loss
    law = _BY_NAME.get(loss)
    if law is None:
        name, _, branch = str(loss).partition('_')
        if name not in loss_laws.SHIPPED or (branch and branch not in loss_laws.BRANCHES):
            raise loss_laws.LossLawError(f'loss must be a LossLaw or one of {LOSS_LAWS}, '
                                         f'not {loss!r}')
        law = loss_laws.SHIPPED[name](None, branch=branch or None)
        _BY_NAME[loss] = law
    return law


def _coefficients(loss_coeff):
    """Return a law's per-point coefficients as a tuple (one array: the one coefficient)."""
    return tuple(loss_coeff) if isinstance(loss_coeff, tuple) else (loss_coeff,)


def side_pressure(u, side, cos_theta0, WA, KA, offset, loss_coeff, loss, derivative=False):
    """
    Pθ on one side of the patch, Eq. 22 solved for the right-hand side with Eq. 24 imposed.

    Parameters
    ----------
    u : array_like
        |θ| [rad], >= 0.
    side : float or array_like
        +1 forward, -1 aft.
    cos_theta0, WA, KA, offset : array_like
        cos θ0, WA, KA and ``static_offset(WA, KA, PA)``.
    loss_coeff : tuple of array_like, or array_like
        The loss law's ``coefficients`` (viscous: CWA, Eq. 18; structural: g·KA for Ω > 0 and
        0 at rest, Eq. 63); one array for a one-coefficient law.
    loss : LossLaw or str
        The loss law (``model.loss_laws``), or a shipped law's name (``'viscous'``,
        ``'structural'``, one of ``STRUCTURAL_BRANCHES``).
    derivative : bool
        Also return dPθ/du.

    Returns
    -------
    ndarray or tuple of ndarray
        Pθ (dimensionless; times E·h·α²/a it is a pressure), and dPθ/du when asked.

    """
    law = patch_law(loss)
    coeffs = _coefficients(loss_coeff)
    if derivative:
        z0, z1, z2, z3, z4, z5 = plane_shape(u, cos_theta0)
    else:
        # The hot path of every search: only the terms Pθ itself needs (Eqs. 24-27).
        cos = np.cos(u)
        sec2 = 1.0 / (cos * cos)
        r = cos_theta0 / cos
        z0 = r - 1.0
        z2 = r * (2.0 * sec2 - 1.0)
        z4 = r * ((24.0 * sec2 - 20.0) * sec2 + 1.0)
    # Eq. 22 solved for Pθ, with CWA·z̄' replaced by the loss law's term.
    even = offset - (z4 + (2.0 + WA) * z2 + (1.0 + KA - WA) * z0)
    if not derivative:
        z1 = r * np.tan(u) if law.needs_slope else None
        return even + law.patch_term(coeffs, z0, z1, side)
    term, d_term = law.patch_term(coeffs, z0, z1, side, z2)
    d_even = -(z5 + (2.0 + WA) * z3 + (1.0 + KA - WA) * z1)
    return even + term, d_even + d_term


def find_edges(cos_theta0, WA, KA, offset, loss_coeff, loss, side):
    """
    First zero of Pθ going out from θ = 0 on one side (Section IV).

    A coarse scan brackets the first sign change, then safeguarded Newton (bisection when a
    step leaves the bracket) converges to ~1e-13 rad.

    Returns
    -------
    edge : ndarray
        |θ| of the edge [rad]; 0 where Pθ(0±) <= 0 on that side; NaN where no zero was found
        before ``U_MAX``.
    found : ndarray of bool
        False where the scan found no sign change.

    """
    law = patch_law(loss)
    coeffs = _coefficients(loss_coeff)
    shape = np.broadcast(cos_theta0, WA, KA, offset, *coeffs).shape
    args = [np.broadcast_to(np.asarray(a, dtype=float), shape).ravel()
            for a in (cos_theta0, WA, KA, offset, *coeffs)]
    n = args[0].size
    start = side_pressure(np.zeros(n), side, *args[:4], tuple(args[4:]), law)
    lo = np.zeros(n)
    hi = np.full(n, np.nan)
    open_ = start > 0.0
    grid = np.linspace(0.0, U_MAX, SCAN_POINTS + 1)[1:]
    prev = 0.0
    for u_k in grid:
        idx = np.nonzero(open_)[0]
        if idx.size == 0:
            break
        value = side_pressure(np.full(idx.size, u_k), side,
                              *(a[idx] for a in args[:4]), tuple(a[idx] for a in args[4:]), law)
        crossed = value <= 0.0
        hit = idx[crossed]
        lo[hit] = prev
        hi[hit] = u_k
        open_[hit] = False
        prev = u_k
    found = np.isfinite(hi) | (start <= 0.0)
    edge = np.where(start <= 0.0, 0.0, np.nan)
    work = np.nonzero(np.isfinite(hi))[0]
    if work.size:
        edge[work] = _newton_in_bracket(lo[work], hi[work], side,
                                        [a[work] for a in args], law)
    return edge.reshape(shape), found.reshape(shape)


def _newton_in_bracket(lo, hi, side, args, loss, tol=1e-13, max_iter=80):
    """Vectorized safeguarded Newton for Pθ(u) = 0 with Pθ(lo) > 0 >= Pθ(hi)."""
    u = 0.5 * (lo + hi)
    active = np.arange(u.size)
    for _ in range(max_iter):
        a = [x[active] for x in args]
        value, slope = side_pressure(u[active], side, *a[:4], tuple(a[4:]), loss,
                                     derivative=True)
        lo_a, hi_a = lo[active], hi[active]
        positive = value > 0.0
        lo_a = np.where(positive, u[active], lo_a)
        hi_a = np.where(positive, hi_a, u[active])
        with np.errstate(divide='ignore', invalid='ignore'):
            step = value / slope
        candidate = u[active] - step
        bad = ~np.isfinite(candidate) | (candidate <= lo_a) | (candidate >= hi_a)
        new_u = np.where(bad, 0.5 * (lo_a + hi_a), candidate)
        lo[active], hi[active] = lo_a, hi_a
        done = (np.abs(new_u - u[active]) < tol) | (hi_a - lo_a < tol)
        u[active] = new_u
        active = active[~done]
        if active.size == 0:
            break
    return u


def max_side_pressure(edge, side, cos_theta0, WA, KA, offset, loss_coeff, loss, iterations=40,
                      tol=1e-11):
    """
    Maximum of Pθ over 0 <= u <= edge on one side.

    Pθ is unimodal on each side (the loss term is the only odd part), so the peak is where
    dPθ/du changes sign from + to -; where dPθ/du(0+) <= 0 the peak is at u = 0. Searching the
    sides apart also handles the structural law, whose loss term jumps at θ = 0. The sign
    change is found by the Illinois method on the analytic derivative.
    """
    loss = patch_law(loss)
    args = (cos_theta0, WA, KA, offset, *_coefficients(loss_coeff))
    edge = np.where(np.isfinite(edge), edge, 0.0)
    shape = np.broadcast(edge, *args).shape
    flat = [np.broadcast_to(np.asarray(a, dtype=float), shape).ravel() for a in (edge,) + args]
    edge, args = flat[0], flat[1:]
    tiny = np.full(edge.size, 1e-9)
    value0 = side_pressure(np.zeros(edge.size), side, *args[:4], tuple(args[4:]), loss)
    _v, slope0 = side_pressure(tiny, side, *args[:4], tuple(args[4:]), loss, derivative=True)
    _v, slope1 = side_pressure(edge, side, *args[:4], tuple(args[4:]), loss, derivative=True)
    best_u = np.zeros(edge.size)
    work = np.nonzero((slope0 > 0.0) & (slope1 < 0.0) & (edge > 1e-9))[0]
    lo, hi = tiny[work], edge[work].copy()
    f_lo, f_hi = slope0[work], slope1[work]
    last = np.zeros(work.size)
    u = 0.5 * (lo + hi)
    for _ in range(iterations):
        if work.size == 0:
            break
        a = [x[work] for x in args]
        u = hi - f_hi * (hi - lo) / (f_hi - f_lo)
        u = np.where(np.isfinite(u) & (u > lo) & (u < hi), u, 0.5 * (lo + hi))
        _v, f_u = side_pressure(u, side, *a[:4], tuple(a[4:]), loss, derivative=True)
        positive = f_u > 0.0
        f_hi = np.where(positive & (last > 0), 0.5 * f_hi, f_hi)   # Illinois: stale end halved
        f_lo = np.where(~positive & (last < 0), 0.5 * f_lo, f_lo)
        lo, f_lo = np.where(positive, u, lo), np.where(positive, f_u, f_lo)
        hi, f_hi = np.where(positive, hi, u), np.where(positive, f_hi, f_u)
        last = np.where(positive, 1.0, -1.0)
        done = (hi - lo < tol) | (f_u == 0.0)
        best_u[work[done]] = u[done]
        keep = ~done
        best_u[work[keep]] = u[keep]
        work, lo, hi, f_lo, f_hi, last = (
            work[keep], lo[keep], hi[keep], f_lo[keep], f_hi[keep], last[keep])
    peak = side_pressure(best_u, side, *args[:4], tuple(args[4:]), loss)
    # u = 0+ counts too: the structural law's loss term jumps there.
    return np.maximum(peak, value0).reshape(shape)
