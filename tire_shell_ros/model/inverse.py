"""
The deflection that carries a given load, for "steady state load conditions".

The inverse the report mentions at its end: deflection for a vertical load at a given speed
and pressure.

Load (Eq. 53) grows monotonically with deflection above the contact onset, so a bracketed
Illinois (modified regula falsi) iteration converges in a few solves, vectorized over points.
"""

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tire_shell_ros.model import loss_registry
from tire_shell_ros.model.groups import deflection_from_theta0
from tire_shell_ros.model.solve import contact_onset_deflection, solve
from tire_shell_ros.model.tire import Tire

# Largest θ0 the inverse searches: far past any tire deflection, well inside MAX_THETA0.
INVERSE_MAX_THETA0 = 0.9


def deflection_for_load(tire: Tire, load_N: ArrayLike, omega_rad_s: ArrayLike,
                        pressure_Pa: ArrayLike | None = None, *, loss: str | None = None,
                        include_shear: bool = False, tol_N: float = 1e-7,
                        max_iter: int = 60) -> NDArray[np.float64]:
    """
    Return the deflection H [m] that carries ``load_N`` at (Ω, p0); NaN where none does.

    Parameters
    ----------
    tire : Tire
        Shell constants.
    load_N : array_like
        Vertical load [N], >= 0.
    omega_rad_s, pressure_Pa : array_like
        Operating point (see ``solve``).
    loss : str or LossLaw, optional
        Loss law (see ``solve``); default the tire file's.
    include_shear : bool
        Count the edge shear mismatch in the load (see ``solve``).
    tol_N : float
        Stop when the load is within this of the target [N].
    max_iter : int
        Iteration limit of the Illinois search.

    Returns
    -------
    ndarray
        Deflection [m]. NaN for NaN/negative loads, loads beyond the search range, or loads
        below what the shell already carries at zero deflection (at speed the spinning shell
        can touch the plane with no deflection at all).

    """
    loss = loss_registry.law_for(tire, loss)
    if pressure_Pa is None:
        pressure_Pa = tire.inflation_pressure_Pa
    target, omega, p0 = np.broadcast_arrays(
        *(np.asarray(x, dtype=float) for x in (load_N, omega_rad_s, pressure_Pa)))
    shape = target.shape
    target, omega, p0 = target.ravel(), omega.ravel(), p0.ravel()

    def load_at(H, idx):
        return solve(tire, omega[idx], H, p0[idx], loss=loss,
                     include_shear=include_shear).load_N - target[idx]

    everything = np.arange(target.size)
    lo = np.asarray(contact_onset_deflection(tire, omega, p0, loss), dtype=float).ravel()
    lo = np.where(np.isfinite(lo), lo, 0.0)
    hi = np.full(target.size, float(deflection_from_theta0(tire, INVERSE_MAX_THETA0)))
    f_lo = load_at(lo, everything)
    f_hi = load_at(hi, everything)
    result = np.full(target.size, np.nan)
    exact = np.isfinite(f_lo) & (f_lo == 0.0)
    result[exact] = lo[exact]
    active = np.nonzero(np.isfinite(f_lo) & np.isfinite(f_hi) & (f_lo < 0.0) & (f_hi >= 0.0)
                        & (target >= 0.0))[0]
    lo, hi, f_lo, f_hi = lo[active], hi[active], f_lo[active], f_hi[active]
    side = np.zeros(active.size)
    for _ in range(max_iter):
        if active.size == 0:
            break
        guess = hi - f_hi * (hi - lo) / (f_hi - f_lo)
        guess = np.where(np.isfinite(guess), guess, 0.5 * (lo + hi))
        f_guess = load_at(guess, active)
        done = np.abs(f_guess) <= tol_N
        result[active[done]] = guess[done]
        below = f_guess < 0.0
        # Illinois: halve the stale end's value when the same end survives twice.
        f_hi = np.where(below & (side < 0), 0.5 * f_hi, f_hi)
        f_lo = np.where(~below & (side > 0), 0.5 * f_lo, f_lo)
        lo, f_lo = np.where(below, guess, lo), np.where(below, f_guess, f_lo)
        hi, f_hi = np.where(below, hi, guess), np.where(below, f_hi, f_guess)
        side = np.where(below, -1.0, 1.0)
        keep = ~done & (hi - lo > 1e-15)
        result[active[~keep & ~done]] = guess[~keep & ~done]
        active, lo, hi, f_lo, f_hi, side = (
            active[keep], lo[keep], hi[keep], f_lo[keep], f_hi[keep], side[keep])
    return result.reshape(shape)
