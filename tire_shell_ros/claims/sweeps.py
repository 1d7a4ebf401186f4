"""
The speed sweeps the claims are checked on: the figures' own, finer, and cached.

Part of ``tire_shell_ros.claims``. A sweep is ``figures.series.sweep`` (θ0 = 0.375, Ω = V/a0,
the structural law's 0 mph sample at its rolling limit and its state at rest apart) on a grid
of ``SWEEP_POINTS`` speeds over 0-120 mph; each (tire, law, pressure) is solved once per
process. A claim that quotes a crossing interpolates it linearly between grid speeds, as the
figure gallery's captions do.
"""

import functools

import numpy as np

from tire_shell_ros.figures import series
from tire_shell_ros.model import solve
from tire_shell_ros.model.units import MPH_mps, PSI_Pa

# Every 0.1 mph over 0-120 mph (series.MAX_POINTS).
SWEEP_POINTS = series.MAX_POINTS
# The report's computed points for the structural law: "the 20 mile per hour calculated
# point" (section VII): rest, then every 20 mph.
REPORT_STEP_MPH = 20.0


@functools.lru_cache(maxsize=64)
def sweep(tire, loss, pressure_psi):
    """Return (speed_mph, rolling Solution, rest Solution or None), as ``series.sweep``."""
    return series.sweep(tire, loss, pressure_psi, SWEEP_POINTS)


def at_speeds(tire, loss, pressure_psi, speeds_mph):
    """Solve one tire at speeds [mph] (the structural law's 0 is rest, no loss), θ0 = 0.375."""
    omega = series.omega_rad_s(tire, np.asarray(speeds_mph, dtype=float))
    return solve(tire, omega, series.deflection_m(tire), pressure_psi * PSI_Pa, loss=loss)


def report_speeds_mph():
    """Return the report's 20 mph sampling of 0-120 mph: 0, 20, ..., 120 [mph]."""
    return np.arange(0.0, series.SPEED_MAX_MPH + REPORT_STEP_MPH / 2, REPORT_STEP_MPH)


def crossings(speed_mph, first, second):
    """
    Speeds [mph] above rest where ``second`` crosses ``first``, interpolated linearly.

    A crossing is a sign change of second - first between neighbouring grid speeds; the 0 mph
    sample is left out (the viscous drags are both 0 there, and a structural curve's 0 mph
    sample is its rolling limit).
    """
    v = np.asarray(speed_mph)[1:]
    gap = (np.asarray(second) - np.asarray(first))[1:]
    hits = np.flatnonzero(np.sign(gap[:-1]) != np.sign(gap[1:]))
    return [float(v[i] - gap[i] * (v[i + 1] - v[i]) / (gap[i + 1] - gap[i])) for i in hits]


def first_reaching(speed_mph, values, level):
    """First grid speed [mph] where ``values`` reach ``level``, or None."""
    hits = np.flatnonzero(np.asarray(values) >= level)
    return float(np.asarray(speed_mph)[hits[0]]) if hits.size else None


def speed_mps(speed_mph):
    """Convert mph to m/s (the claims' numbers are SI)."""
    return float(speed_mph) * MPH_mps
