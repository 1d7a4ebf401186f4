"""
Bounded weighted least squares of tire-file constants against observations.

Part of ``tire_shell_ros.fit`` (after ``table``): scipy's ``least_squares`` (method ``trf``,
bounded) over the free values of an ``observations.ObservationSet``; one free value is set in
every tire file that shares it, so several tires are fitted jointly.

Residuals are normalized, r_i = (fitted_i - value_i) / sigma_i, with sigma_i the observation's
one-standard-deviation uncertainty in its quantity's unit; the cost is ½·Σ r_i². The solver
works in scaled variables u_j = x_j / s_j, s_j the start value's magnitude (the bounds' width,
or 1, for a start at 0), which is ``x_scale`` from the start and keeps JᵀJ well conditioned.

Uncertainty convention: cov(x) = S·(JᵀJ)⁻¹·S, J the Jacobian of the normalized residuals in u
at the solution and S = diag(s). The sigmas are taken as the observations' absolute
uncertainties, so there is no extra scaling by the reduced chi-square 2·cost/(m - n); multiply
``std`` by its square root to treat them as relative weights instead. ``std`` is the square
root of cov's diagonal, ``correlation`` cov_ij / (std_i·std_j). A direction the observations do
not constrain (a singular JᵀJ: E and h from static pressures alone enter only as E·h³) gets
singular values clipped to 1e-12 of the largest, so its std is huge and its correlation ±1.

A quantity that cannot be computed at some trial constants (no crossover in range, ...) gets
the residual ``UNAVAILABLE_RESIDUAL``: a step into such a region raises the cost and is
refused, and one still unavailable at the end is named in the warnings.
"""

import dataclasses
import inspect

import numpy as np
from scipy.optimize import least_squares

from tire_shell_ros.fit import quantities as q
from tire_shell_ros.tire_file import TireFileError

# The normalized residual of an observation the model cannot compute at the trial constants.
UNAVAILABLE_RESIDUAL = 1.0e3
# Free values more correlated than this are reported as not told apart.
CORRELATION_WARNING = 0.95
# An observation this many sigmas off at the best fit is named in the warnings.
RESIDUAL_WARNING_SIGMAS = 3.0
# Singular values of J below this fraction of the largest are clipped (see the docstring).
SINGULAR_CLIP = 1.0e-12
# Below this fraction of the largest, a singular value is finite-difference noise (round-off
# ~1e-13 over DIFF_STEP): the observations do not determine that direction. (E and h from
# static pressures alone give 4e-11.)
RANK_RTOL = 1.0e-7
# Relative finite-difference step of the Jacobian: the quantities are smooth to ~1e-11 (edges
# to 1e-13 rad, refined speeds to 1e-12 m/s), so 1e-6 keeps round-off below 1e-5 of a column.
DIFF_STEP = 1.0e-6
# Termination tolerances of least_squares (relative: cost, step and scaled gradient).
FTOL = XTOL = GTOL = 1.0e-10
# The evaluation budget per free value (least_squares' own default is 100).
MAX_EVALUATIONS_PER_FREE = 100


class FitError(ValueError):
    """A fit that cannot start (no observation computable, ...), with the reason."""


@dataclasses.dataclass
class Residual:
    """One observation against the fitted model (``fitted`` None: not computable)."""

    observation: object
    fitted: float | None
    normalized: float | None
    reason: str = ''

    def as_dict(self):
        """Return the JSON record: index, quantity, value, fitted, normalized (and context)."""
        o = self.observation
        return {'index': o.index, 'quantity': o.quantity, 'of': o.of, 'tires': list(o.aliases),
                'value': o.value, 'sigma': o.sigma, 'unit': o.unit, 'fitted': self.fitted,
                'normalized': self.normalized, 'source': o.source}


@dataclasses.dataclass
class FitResult:
    """
    A finished fit.

    ``labels``, ``x``, ``std_x`` and ``correlation`` are per free value (``free`` order);
    ``parameters`` and ``std`` the same per tire alias ({alias: {key: value}}); ``tires`` the
    fitted ``Tire`` of every alias.
    """

    observation_set: object
    labels: tuple
    x: np.ndarray
    std_x: np.ndarray
    correlation: np.ndarray
    parameters: dict
    std: dict
    residuals: list
    cost: float
    warnings: list
    tires: dict
    iterations: int
    evaluations: int
    message: str

    def as_json(self):
        """Return the ``tire-shell fit --json`` object (DESIGN.md's keys, then context)."""
        return {
            'parameters': self.parameters,
            'std': self.std,
            'correlation': {'keys': list(self.labels),
                            'matrix': [[float(c) for c in row] for row in self.correlation]},
            'residuals': [r.as_dict() for r in self.residuals],
            'cost': self.cost,
            'warnings': list(self.warnings),
            'iterations': self.iterations,
            'evaluations': self.evaluations,
            'message': self.message,
        }


def scales(free):
    """Return s_j of the scaled variables u = x / s (start magnitude, else bounds' width, 1)."""
    out = []
    for entry in free:
        width = entry.upper - entry.lower
        out.append(abs(entry.start) if entry.start != 0.0
                   else (width if np.isfinite(width) else 1.0))
    return np.array(out)


def tires_at(observation_set, x, names=None):
    """
    Return {alias: Tire} with the free values ``x`` set in each alias's tire file.

    Parameters
    ----------
    observation_set : ObservationSet
        The tire files and free entries.
    x : array_like
        One value per free entry, in its key's unit.
    names : dict, optional
        {alias: name} to give the tires (the fitted tires' names).

    Raises
    ------
    TireFileError
        A combination of values that makes no tire (say a0 <= a).

    """
    values = {alias: {} for alias in observation_set.tires}
    for entry, value in zip(observation_set.free, x):
        for alias in entry.aliases:
            values[alias][entry.key] = float(value)
    names = names or {}
    return {alias: document.tire_with(values[alias], name=names.get(alias))
            for alias, document in observation_set.tires.items()}


def predict(observation, tires):
    """Return (value, reason): the observation's quantity with ``tires``, or (None, why)."""
    try:
        value = q.quantity_value(observation.quantity,
                                 [tires[alias] for alias in observation.aliases],
                                 observation.point, of=observation.of)
    except q.QuantityUnavailable as exc:
        return None, str(exc)
    return value, ''


def residual_vector(observation_set, x):
    """Return the normalized residuals at free values ``x`` (``UNAVAILABLE_RESIDUAL`` if none)."""
    try:
        tires = tires_at(observation_set, x)
    except TireFileError:
        return np.full(len(observation_set.observations), UNAVAILABLE_RESIDUAL)
    out = []
    for observation in observation_set.observations:
        value, _reason = predict(observation, tires)
        out.append(UNAVAILABLE_RESIDUAL if value is None
                   else (value - observation.value) / observation.sigma)
    return np.array(out)


def covariance(jacobian_u, s):
    """
    Return cov(x) = S·(JᵀJ)⁻¹·S and the rank J has, from the SVD of J (in scaled variables).

    Singular values below ``SINGULAR_CLIP`` of the largest are clipped to it; those below
    ``RANK_RTOL`` of it do not count in the rank.
    """
    n = len(s)
    if jacobian_u.size == 0 or not np.all(np.isfinite(jacobian_u)):
        return np.full((n, n), np.inf), 0
    _u, singular, vt = np.linalg.svd(jacobian_u, full_matrices=True)
    full = np.zeros(n)
    full[:singular.size] = singular
    top = full.max()
    if not top > 0.0:
        return np.full((n, n), np.inf), 0
    floor = SINGULAR_CLIP * top
    rank = int(np.sum(full > RANK_RTOL * top))
    clipped = np.maximum(full, floor)
    cov_u = (vt.T / clipped**2) @ vt
    return cov_u * np.outer(s, s), rank


def _correlation(cov):
    std = np.sqrt(np.diag(cov))
    with np.errstate(invalid='ignore', divide='ignore'):
        corr = cov / np.outer(std, std)
    corr = np.clip(np.nan_to_num(corr, nan=0.0), -1.0, 1.0)
    np.fill_diagonal(corr, 1.0)
    return std, corr


def fit(observation_set, progress=None):
    """
    Fit the free values of an observation set.

    Parameters
    ----------
    observation_set : ObservationSet
        From ``observations.load_observations``.
    progress : callable, optional
        ``progress(iteration, cost, {label: value})`` once per iteration of the solver (per
        residual evaluation with a scipy whose ``least_squares`` has no ``callback``).

    Returns
    -------
    FitResult

    Raises
    ------
    FitError
        No observation can be computed at the start values.

    """
    free = observation_set.free
    labels = tuple(entry.label for entry in free)
    s = scales(free)
    start = np.array([entry.start for entry in free])
    lower = np.array([entry.lower for entry in free]) / s
    upper = np.array([entry.upper for entry in free]) / s
    first = residual_vector(observation_set, start)
    if np.all(first == UNAVAILABLE_RESIDUAL):
        reasons = _unavailable(observation_set, start)
        raise FitError('no observation can be computed with the start values: '
                       + '; '.join(reasons[:3]))
    counter = {'evaluations': 0}
    has_callback = 'callback' in inspect.signature(least_squares).parameters

    def report(iteration, cost, u):
        if progress is not None:
            progress(iteration, float(cost), dict(zip(labels, (u * s).tolist())))

    def fun(u):
        counter['evaluations'] += 1
        r = residual_vector(observation_set, u * s)
        if not has_callback:
            report(counter['evaluations'], 0.5 * float(r @ r), u)
        return r

    options = {}
    if has_callback:
        def callback(intermediate_result):
            report(intermediate_result.nit, intermediate_result.cost, intermediate_result.x)
        options['callback'] = callback
    result = least_squares(fun, start / s, bounds=(lower, upper), method='trf',
                           x_scale=np.ones(len(free)), diff_step=DIFF_STEP, ftol=FTOL,
                           xtol=XTOL, gtol=GTOL,
                           max_nfev=MAX_EVALUATIONS_PER_FREE * len(free), **options)
    x = result.x * s
    return _finish(observation_set, labels, s, x, result, counter['evaluations'])


def _unavailable(observation_set, x):
    tires = tires_at(observation_set, x)
    out = []
    for observation in observation_set.observations:
        value, reason = predict(observation, tires)
        if value is None:
            out.append(f'{observation.describe()}: {reason}')
    return out


def _finish(observation_set, labels, s, x, result, evaluations):
    free = observation_set.free
    tires = tires_at(observation_set, x)
    residuals = []
    for observation in observation_set.observations:
        value, reason = predict(observation, tires)
        normalized = None if value is None else (value - observation.value) / observation.sigma
        residuals.append(Residual(observation, value, normalized, reason))
    usable = np.array([r.fitted is not None for r in residuals])
    cov, rank = covariance(np.asarray(result.jac)[usable], s)
    std_x, corr = _correlation(cov)
    cost = 0.5 * float(sum(r.normalized**2 for r in residuals if r.normalized is not None))
    parameters = {alias: {} for alias in observation_set.tires}
    std = {alias: {} for alias in observation_set.tires}
    for entry, value, se in zip(free, x, std_x):
        for alias in entry.aliases:
            parameters[alias][entry.key] = float(value)
            std[alias][entry.key] = float(se) if np.isfinite(se) else None
    warnings = _warnings(free, labels, x, corr, rank, result.active_mask, residuals)
    return FitResult(
        observation_set=observation_set, labels=labels, x=x, std_x=std_x, correlation=corr,
        parameters=parameters, std=std, residuals=residuals, cost=cost, warnings=warnings,
        tires=tires, iterations=int(result.njev or 0), evaluations=evaluations,
        message=str(result.message))


def _warnings(free, labels, x, corr, rank, active_mask, residuals):
    """List the warnings: indistinct pairs, values at a bound, observations not reached."""
    out = []
    n = len(free)
    for i in range(n):
        for j in range(i + 1, n):
            if abs(corr[i, j]) > CORRELATION_WARNING:
                out.append(f'{labels[i]} and {labels[j]} are not told apart by these '
                           f'observations: correlation {corr[i, j]:+.4f} (|c| > '
                           f'{CORRELATION_WARNING}); fix one, or add observations that '
                           f'separate them')
    if rank < n:
        out.append(f'the observations determine only {rank} combination(s) of the {n} free '
                   f'values (JᵀJ is singular): their standard errors are not meaningful')
    far = [r for r in residuals
           if r.normalized is not None and abs(r.normalized) > RESIDUAL_WARNING_SIGMAS]
    far_text = ', '.join(f'{r.observation.describe()} at {r.normalized:+.2f} sigma'
                         for r in far)
    at_bound = [(entry, value, side) for entry, value, side in zip(free, x, active_mask)
                if side != 0]
    for entry, value, side in at_bound:
        which = 'lower' if side < 0 else 'upper'
        bound = entry.lower if side < 0 else entry.upper
        text = f'{entry.label} ended at its {which} bound {bound:.6g}'
        if far:
            text += f': no value within the bounds reaches {far_text}'
        else:
            text += ' (its standard error treats it as free)'
        out.append(text)
    if far and not at_bound:
        out.append(f'the best fit leaves {far_text} (more than {RESIDUAL_WARNING_SIGMAS:g} '
                   f'sigma off)')
    for r in residuals:
        if r.fitted is None:
            out.append(f'{r.observation.describe()} cannot be computed with the fitted '
                       f'constants: {r.reason}')
    return out
