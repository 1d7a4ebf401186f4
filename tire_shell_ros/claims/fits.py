"""
The report's observations fitted with one shell constant free at a time, compared.

Part of ``tire_shell_ros.claims``. Each candidate frees one shell constant shared by both tires
(h, E or a) beside the observation file's own structural g, and is fitted by
``fit.solver.fit``; the lowest cost is the one shipped as the ``*_report_fit`` tires (written
by ``fit.output``). The comparison is kept in a record, config/observations/report_fits.json,
so the claims page is regenerated without refitting; the record names the SHA-256 of the
observation file it was fitted to, and a page is refused from a stale record.
"""

import dataclasses
import hashlib
import json
import pathlib

from tire_shell_ros.fit import solver
from tire_shell_ros.fit.observations import FreeConstant
from tire_shell_ros.fit.output import write_fitted_tires

RECORD_NAME = 'report_fits.json'
RECORD_FORMAT = 1
# The key the observation file frees beside the shell constant (section VII: one g for both).
LOSS_KEY = 'loss.structural_g'
# The candidates, in the page's order: (key, symbol, lower, upper) in the key's SI unit. The
# bounds are physically plausible ranges around the printed values: h 1-2 in, E 1000-5000 psi,
# a from 11 in to just below a0 = 13.35 in (a tire file needs a0 > a).
CANDIDATES = (
    ('shell.thickness_m', 'h', 0.0254, 0.0508),
    ('shell.youngs_modulus_Pa', 'E', 6894757.0, 34473786.0),
    ('shell.structural_radius_m', 'a', 0.2794, 0.339),
)


class RecordError(ValueError):
    """The fit record is missing, unreadable or stale; the message says what to run."""


def file_sha256(path):
    """Return the SHA-256 hex digest of a file's bytes."""
    return hashlib.sha256(pathlib.Path(path).read_bytes()).hexdigest()


def candidate_set(observation_set, key, lower, upper):
    """
    Return the observation set with ``key`` (shared by all its tires) and g free.

    The observation file's own entry for ``LOSS_KEY`` is kept (its bounds); the shell
    constant starts at the tires' value, which must be the same in every tire.
    """
    aliases = tuple(observation_set.tires)
    starts = {observation_set.tires[alias].value(key) for alias in aliases}
    if len(starts) != 1:
        raise ValueError(f'{key} differs between the tires: {sorted(starts)}')
    (start,) = starts
    loss = [entry for entry in observation_set.free if entry.key == LOSS_KEY]
    shell = FreeConstant(index=0, key=key, aliases=aliases, lower=lower, upper=upper,
                         start=start, label=key)
    free = (shell,) + tuple(dataclasses.replace(entry, index=1) for entry in loss)
    return dataclasses.replace(observation_set, free=free)


def summary(result, symbol):
    """Return the record of one candidate fit (JSON-ready)."""
    return {
        'symbol': symbol,
        'free': list(result.labels),
        'x': [float(v) for v in result.x],
        'std': [float(v) for v in result.std_x],
        'start': [float(entry.start) for entry in result.observation_set.free],
        'bounds': [[float(entry.lower), float(entry.upper)]
                   for entry in result.observation_set.free],
        'cost': float(result.cost),
        'correlation': [[float(c) for c in row] for row in result.correlation],
        'residuals': [None if r.normalized is None else float(r.normalized)
                      for r in result.residuals],
        'fitted': [None if r.fitted is None else float(r.fitted) for r in result.residuals],
        'warnings': list(result.warnings),
        'evaluations': int(result.evaluations),
    }


def fit_candidates(observation_set, progress=None):
    """
    Fit every candidate; return ([FitResult], [record], index of the lowest cost).

    Parameters
    ----------
    observation_set : ObservationSet
        The report's observation file.
    progress : callable, optional
        ``progress(text)``: one line per iteration of each fit.

    """
    results, records = [], []
    for key, symbol, lower, upper in CANDIDATES:
        candidate = candidate_set(observation_set, key, lower, upper)

        def step(iteration, cost, values, symbol=symbol):
            if progress is not None:
                shown = ', '.join(f'{k} = {v:.6g}' for k, v in values.items())
                progress(f'fit {symbol}: iteration {iteration}, cost {cost:.6g}; {shown}')

        result = solver.fit(candidate, progress=step)
        results.append(result)
        records.append(summary(result, symbol))
    best = min(range(len(records)), key=lambda k: records[k]['cost'])
    return results, records, best


def refit(observation_set, config_dir, progress=None):
    """
    Fit the candidates, write the record and the best fit's tires into ``config_dir``.

    The tires go to ``config_dir/tires`` (replacing the ``*_<name>.yaml`` there), the record to
    ``config_dir/observations/report_fits.json``. Returns the record.
    """
    results, records, best = fit_candidates(observation_set, progress)
    config_dir = pathlib.Path(config_dir)
    written = write_fitted_tires(results[best], config_dir / 'tires', overwrite=True)
    record = {
        'format': RECORD_FORMAT,
        'observations': pathlib.Path(observation_set.path).name,
        'observations_sha256': file_sha256(observation_set.path),
        'best': records[best]['symbol'],
        'fits': records,
        'tires': {alias: path.name for alias, path in written.items()},
    }
    path = config_dir / 'observations' / RECORD_NAME
    path.write_text(json.dumps(record, indent=1, sort_keys=True) + '\n')
    return record


def load_record(config_dir, observation_set):
    """
    Read the fit record beside the report's observation file and check it is current.

    Raises
    ------
    RecordError
        No record, not JSON, another format, or fitted to other observations.

    """
    path = pathlib.Path(config_dir) / 'observations' / RECORD_NAME
    try:
        record = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise RecordError(f'{path}: cannot read the fit record ({exc}); run '
                          '`tire-shell claims --refit CONFIG_DIR`') from None
    if not isinstance(record, dict) or record.get('format') != RECORD_FORMAT:
        raise RecordError(f'{path}: not a fit record of format {RECORD_FORMAT}')
    if record.get('observations_sha256') != file_sha256(observation_set.path):
        raise RecordError(f'{path}: fitted to another version of '
                          f'{pathlib.Path(observation_set.path).name}; run '
                          '`tire-shell claims --refit CONFIG_DIR`')
    return record


def best_fit(record):
    """Return the record's lowest-cost fit."""
    return next(fit for fit in record['fits'] if fit['symbol'] == record['best'])
