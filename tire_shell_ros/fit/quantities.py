"""
The value of an observed quantity at an operating point: what a fit compares with a number.

Part of ``tire_shell_ros.fit`` (the layer after ``table``): pure math on ``model.solve``, no
files. Quantities and their units (an observation's ``sigma`` is in the same unit):

- every field of ``model.solve`` but ``flags``: the keys of ``tire-shell solve --json``, in
  ``model.FIELD_UNITS`` (``load_N`` [N], ``max_pressure_Pa`` [Pa], ``wavenumber_aft`` [1/rad],
  ...);
- ``patch_length_rad``: θF + θA [rad], the patch's angular length;
- ``crossover_speed_mps`` [m/s]: the first speed above 0 where ``of`` of the second tire
  crosses the first tire's (Figs. 5, 6, 8, 12 compare two tires so);
- ``peak_speed_mps`` [m/s]: the speed where ``of`` of one tire is largest (Fig. 10's b_A).

The speed quantities scan a grid of speeds from just above rest to the tires' largest valid
speed (``validity.max_speed_mps``), not to the critical speed: with damping the model is solved
past it, and with the printed constants the belted tire's load crosses the bias ply's past its
own critical speed (Fig. 6). The grid only brackets; the answer is a root of a smooth function
found to ~1e-10 m/s, so it changes smoothly with the tire's constants and a least-squares fit
can differentiate it. A quantity that does not exist (no crossing in the range, a peak at the
scan's end, a point without contact) raises ``QuantityUnavailable`` saying why.
"""

import dataclasses
import math

import numpy as np
from scipy.optimize import brentq, minimize_scalar

from tire_shell_ros.model import FIELD_UNITS, flag_names, SOLUTION_FIELDS, solve
from tire_shell_ros.model.groups import deflection_from_theta0

PATCH_LENGTH = 'patch_length_rad'
CROSSOVER = 'crossover_speed_mps'
PEAK = 'peak_speed_mps'
FIELD_QUANTITIES = tuple(name for name in SOLUTION_FIELDS if name != 'flags')
# Quantities at one operating point; the speed quantities take one of them as ``of``.
POINT_QUANTITIES = FIELD_QUANTITIES + (PATCH_LENGTH,)
SPEED_QUANTITIES = (CROSSOVER, PEAK)
QUANTITIES = POINT_QUANTITIES + SPEED_QUANTITIES
QUANTITY_UNITS = {**{name: FIELD_UNITS[name] for name in FIELD_QUANTITIES},
                  PATCH_LENGTH: 'rad', CROSSOVER: 'm/s', PEAK: 'm/s'}
# How many tires each quantity compares.
TIRE_COUNT = {**dict.fromkeys(POINT_QUANTITIES, 1), CROSSOVER: 2, PEAK: 1}

# The speed scan: points of the bracketing grid; where it starts (a fraction of its top, "just
# above 0": the report's curves start at rest, where the two tires of Fig. 6 differ); the step
# of the central difference whose zero is a peak, as a fraction of the top speed (its bias is
# O(step²), its round-off ~1e-13/step: both far below 1e-6 of the peak's speed).
SCAN_POINTS = 300
SCAN_START_FRACTION = 1e-4
PEAK_STEP_FRACTION = 1e-4
# Absolute tolerance of the refined speeds [m/s].
XTOL_MPS = 1e-10


class QuantityUnavailable(ValueError):
    """The quantity does not exist for these constants (no crossover in range, ...): why."""


@dataclasses.dataclass(frozen=True)
class OperatingPoint:
    """
    Where a quantity is taken; unset entries follow each tire.

    Attributes
    ----------
    speed_mps, omega_rad_s : float or None
        Forward speed V [m/s] or wheel speed Ω [rad/s] (V = Ω·a0); at most one. Neither for
        the speed quantities, which find a speed.
    theta0, deflection_m : float or None
        Half-angle θ0 of the flattened arc [rad] (each tire's H = a0·(1 - cos θ0)) or the
        deflection H [m] (the same for every tire); exactly one.
    pressure_Pa : float or None
        Inflation pressure [Pa]; None: each tire's own.
    loss : str or None
        Loss law, passed to ``model.solve`` as it is (which says if it knows it); None: the
        model's default, the law the tire file names (viscous when it names none).

    """

    speed_mps: float | None = None
    omega_rad_s: float | None = None
    theta0: float | None = None
    deflection_m: float | None = None
    pressure_Pa: float | None = None
    loss: str | None = None

    def solve_options(self):
        """Return the keyword arguments of ``model.solve`` this point sets (its loss law)."""
        return {} if self.loss is None else {'loss': self.loss}

    def omega_for(self, tire):
        """Wheel speed Ω [rad/s] of this point for a tire (None for a speed scan)."""
        if self.speed_mps is not None:
            return self.speed_mps / tire.outer_radius_m
        return self.omega_rad_s

    def deflection_for(self, tire):
        """Deflection H [m] of this point for a tire (Fig. 4)."""
        if self.deflection_m is not None:
            return self.deflection_m
        return float(deflection_from_theta0(tire, self.theta0))

    def pressure_for(self, tire):
        """Inflation pressure [Pa] of this point for a tire."""
        if self.pressure_Pa is not None:
            return self.pressure_Pa
        return tire.inflation_pressure_Pa


def point_values(tire, of, omega_rad_s, point):
    """
    Return (values, flags) of a point quantity at wheel speeds, the rest of ``point`` fixed.

    Parameters
    ----------
    tire : Tire
        Shell constants.
    of : str
        One of ``POINT_QUANTITIES``.
    omega_rad_s : array_like
        Wheel speeds Ω [rad/s]; solved in one vectorized ``model.solve``.
    point : OperatingPoint
        Deflection, pressure and loss law.

    Returns
    -------
    values : ndarray
        In ``QUANTITY_UNITS[of]``; NaN where the model has no value (invalid input, ...).
    flags : ndarray
        The model's flag masks.

    """
    solution = solve(tire, omega_rad_s, point.deflection_for(tire), point.pressure_for(tire),
                     **point.solve_options())
    if of == PATCH_LENGTH:
        values = solution.theta_fwd + solution.theta_aft
    else:
        values = getattr(solution, of)
    return np.asarray(values, dtype=float), solution.flags


def point_value(tire, quantity, point):
    """Return a point quantity at one operating point, or raise ``QuantityUnavailable``."""
    values, flags = point_values(tire, quantity, point.omega_for(tire), point)
    value = float(values)
    if not math.isfinite(value):
        why = ', '.join(flag_names(int(flags))) or 'no value'
        raise QuantityUnavailable(f'{quantity} of {tire.name} is undefined here ({why})')
    return value


def speed_range(tires):
    """Return (lowest, highest) speed [m/s] of the scan: just above 0 to the tires' limit."""
    top = min(float(tire.max_speed_mps) for tire in tires)
    return SCAN_START_FRACTION * top, top


def _speeds_values(tire, of, speeds, point):
    values, _flags = point_values(tire, of, np.asarray(speeds) / tire.outer_radius_m, point)
    return values


def crossover_speed(tire_a, tire_b, of, point):
    """
    First speed above 0 [m/s] where ``of`` of ``tire_b`` crosses ``of`` of ``tire_a``.

    The grid brackets the first sign change of the difference between finite neighbours;
    ``brentq`` refines it to ``XTOL_MPS``.

    Raises
    ------
    QuantityUnavailable
        No crossing in the scanned range.

    """
    low, high = speed_range((tire_a, tire_b))
    speeds = np.linspace(low, high, SCAN_POINTS)
    gap = _speeds_values(tire_b, of, speeds, point) - _speeds_values(tire_a, of, speeds, point)
    sign = np.sign(gap)
    left, right = sign[:-1], sign[1:]
    # A change between finite neighbours; a zero counts on the right only (not at the start).
    change = np.isfinite(gap[:-1]) & np.isfinite(gap[1:]) & (left != 0) & (left != right)
    hits = np.nonzero(change)[0]
    if hits.size == 0:
        raise QuantityUnavailable(
            f'{of} of {tire_b.name} does not cross that of {tire_a.name} between '
            f'{low:.3g} and {high:.4g} m/s')
    k = int(hits[0])
    if right[k] == 0:
        return float(speeds[k + 1])

    def difference(speed):
        return float(_speeds_values(tire_b, of, speed, point)
                     - _speeds_values(tire_a, of, speed, point))

    return float(brentq(difference, speeds[k], speeds[k + 1], xtol=XTOL_MPS))


def peak_speed(tire, of, point):
    """
    Speed [m/s] where ``of`` of one tire is largest over the scanned range.

    The grid's largest value brackets the peak between its neighbours; there the zero of the
    central-difference slope is found with ``brentq`` (a maximum located by comparing values
    is only known to ~sqrt(machine epsilon), too coarse for the fit's finite differences);
    where the slope does not change sign in the bracket (a kink) a bounded scalar maximization
    refines it instead.

    Raises
    ------
    QuantityUnavailable
        The largest value is at an end of the scan (no peak inside it) or there is none.

    """
    low, high = speed_range((tire,))
    speeds = np.linspace(low, high, SCAN_POINTS)
    values = _speeds_values(tire, of, speeds, point)
    finite = np.isfinite(values)
    if not finite.any():
        raise QuantityUnavailable(f'{of} of {tire.name} has no value between {low:.3g} and '
                                  f'{high:.4g} m/s')
    k = int(np.nanargmax(np.where(finite, values, -np.inf)))
    if k == 0 or k == SCAN_POINTS - 1 or not (finite[k - 1] and finite[k + 1]):
        raise QuantityUnavailable(
            f'{of} of {tire.name} has no peak inside {low:.3g}..{high:.4g} m/s: its largest '
            f'value is at {speeds[k]:.4g} m/s, an end of its finite range')
    step = PEAK_STEP_FRACTION * high

    def slope(speed):
        pair = _speeds_values(tire, of, np.array([speed - step, speed + step]), point)
        return float(pair[1] - pair[0]) / (2.0 * step)

    a, b = float(speeds[k - 1]), float(speeds[k + 1])
    slope_a, slope_b = slope(a), slope(b)
    if slope_a > 0.0 > slope_b:
        return float(brentq(slope, a, b, xtol=XTOL_MPS))
    result = minimize_scalar(lambda speed: -float(_speeds_values(tire, of, speed, point)),
                             bounds=(a, b), method='bounded', options={'xatol': XTOL_MPS})
    return float(result.x)


def quantity_value(quantity, tires, point, of=None):
    """
    Return a quantity's value in ``QUANTITY_UNITS[quantity]``.

    Parameters
    ----------
    quantity : str
        One of ``QUANTITIES``.
    tires : sequence of Tire
        ``TIRE_COUNT[quantity]`` tires: one, or (first, second) for ``crossover_speed_mps``.
    point : OperatingPoint
        The operating point (no speed for the speed quantities).
    of : str, optional
        The point quantity a speed quantity is about.

    Raises
    ------
    QuantityUnavailable
        The quantity does not exist here, with the reason.

    """
    if quantity == CROSSOVER:
        return crossover_speed(tires[0], tires[1], of, point)
    if quantity == PEAK:
        return peak_speed(tires[0], of, point)
    return point_value(tires[0], quantity, point)
