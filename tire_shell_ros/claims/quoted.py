"""
The report's quoted numbers: one claim per entry of the report's observation file.

Part of ``tire_shell_ros.claims``. The observation file (config/observations/report.yaml) is
the one place the report's numbers are typed, with their sources and sigmas; this module
evaluates each entry with ``fit.quantities`` for the printed-constant tires (the file's own)
and for the fitted ones (``<tire>_<name>`` beside them), and judges each against its sigma.
"""

import math
import pathlib

from tire_shell_ros.claims import record as rec
from tire_shell_ros.fit import quantities as q
from tire_shell_ros.fit.observations import load_observations
from tire_shell_ros.fit.solver import predict
from tire_shell_ros.model.units import LBF_N, MPH_mps, PSI_Pa
from tire_shell_ros.tire_file import load_tire

REPORT_OBSERVATIONS = 'report.yaml'
# Aliases of the report's observation file, as the claims table names the tires.
TIRE_WORDS = {'bias': 'bias ply', 'belted': 'belted'}
# Words for the quantities the report quotes.
QUANTITY_WORDS = {'load_N': 'load', 'patch_length_rad': 'patch length θF + θA',
                  'max_pressure_Pa': 'maximum contact pressure',
                  'wavenumber_aft': 'aft wave number b_A', 'drag_N': 'drag'}


def report_observation_path(config_dir):
    """Return the report's observation file under a config directory."""
    return pathlib.Path(config_dir) / 'observations' / REPORT_OBSERVATIONS


def fitted_tire_name(observation_set, alias):
    """Name of the fitted tire of an alias: ``<base tire name>_<name>`` (the fit's output)."""
    return f'{observation_set.tires[alias].tire.name}_{observation_set.name}'


def constant_sets(observation_set, tires_dir):
    """
    Return {constant set: {alias: Tire}}: the file's tires and the fitted tires beside them.

    Parameters
    ----------
    observation_set : ObservationSet
        The loaded report observation file.
    tires_dir : path-like
        Where the fitted tires are (``<base>_<name>.yaml``).

    Raises
    ------
    TireFileError
        A fitted tire is missing or unreadable (run ``tire-shell claims --refit``).

    """
    printed = {alias: doc.tire for alias, doc in observation_set.tires.items()}
    fitted = {alias: load_tire(pathlib.Path(tires_dir)
                               / f'{fitted_tire_name(observation_set, alias)}.yaml')
              for alias in observation_set.tires}
    return {rec.PRINTED: printed, rec.FITTED: fitted}


def _display(value, unit):
    """Return (text, value in the report's unit) of a quantity's value."""
    if unit == 'm/s':
        return rec.mph(value), value / MPH_mps
    if unit == 'Pa':
        return rec.psi(value), value / PSI_Pa
    if unit == 'N':
        return f'{value / LBF_N:.0f} lbf', value / LBF_N
    return f'{value:.3f} {unit}', value


def _condition(observation):
    point = observation.point
    parts = [point.loss]
    if point.pressure_Pa is not None:
        parts.append(f'{point.pressure_Pa / PSI_Pa:g} psi')
    if point.speed_mps is not None:
        parts.append('at rest' if point.speed_mps == 0.0 else
                     f'{point.speed_mps / MPH_mps:g} mph')
    if point.theta0 is not None:
        parts.append(f'θ0 = {point.theta0:g}')
    return ', '.join(parts)


def describe(observation):
    """Return the claim's words for an observation: what is compared, where."""
    tires = [TIRE_WORDS.get(a, a) for a in observation.aliases]
    if observation.quantity == q.CROSSOVER:
        of = QUANTITY_WORDS.get(observation.of, observation.of)
        what = f"speed where the {tires[1]} tire's {of} crosses the {tires[0]} tire's"
    elif observation.quantity == q.PEAK:
        of = QUANTITY_WORDS.get(observation.of, observation.of)
        what = f"speed where the {tires[0]} tire's {of} peaks"
    else:
        what = f'{QUANTITY_WORDS.get(observation.quantity, observation.quantity)} of the ' \
               f'{tires[0]} tire'
    return f'{what} ({_condition(observation)})'


def finding(observation, tires):
    """Return the ``Finding`` of one observation with one constant set ({alias: Tire})."""
    value, reason = predict(observation, tires)
    if value is None:
        return rec.Finding(text=f'none ({reason})', verdict=rec.NOT_REPRODUCED,
                           numbers={'value': None})
    normalized = (value - observation.value) / observation.sigma
    text, _shown = _display(value, observation.unit)
    off = value / observation.value - 1.0 if observation.value else math.nan
    within = abs(normalized) <= rec.REPRODUCED_WITHIN_SIGMA
    text += f' ({rec.percent(off, 1)}, {rec.sigmas(normalized)})'
    return rec.Finding(text=text, verdict=rec.REPRODUCED if within else rec.OFF,
                       numbers={'value': value, 'unit': observation.unit,
                                'normalized': normalized, 'relative': off})


def quoted_claims(observation_set, sets):
    """
    Return one ``Claim`` per observation, keyed ``quoted_<index>``.

    Parameters
    ----------
    observation_set : ObservationSet
        The report's observation file.
    sets : dict
        {constant set: {alias: Tire}} from ``constant_sets``.

    """
    claims = []
    for observation in observation_set.observations:
        value_text, _shown = _display(observation.value, observation.unit)
        sigma_text, _s = _display(observation.sigma, observation.unit)
        claims.append(rec.Claim(
            key=f'quoted_{observation.index}', source=observation.source,
            claim=describe(observation), report=f'{value_text} ± {sigma_text}',
            findings={name: finding(observation, tires) for name, tires in sets.items()},
            note=f'config/observations/{REPORT_OBSERVATIONS}, observations[{observation.index}]'))
    return claims


def load_report(config_dir):
    """Return the report's ``ObservationSet`` from a config directory."""
    return load_observations(report_observation_path(config_dir))
