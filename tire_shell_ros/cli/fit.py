"""
``tire-shell fit OBS.yaml -o DIR``: tire-file constants fitted to observations.

Weighted least squares (``tire_shell_ros.fit``), jointly over the tires of the observation
file; one fitted tire YAML per alias into DIR. ``--json`` prints ``parameters``, ``std``,
``correlation``, ``residuals``, ``cost`` and ``warnings`` (docs/fit.md); without it, a
progress line per iteration and tables of the fitted values and residuals.
"""

import json

from tire_shell_ros.cli.errors import CliError
from tire_shell_ros.fit.observations import load_observations, ObservationError
from tire_shell_ros.fit.output import (
    output_paths,
    OutputError,
    refuse_existing,
    write_fitted_tires,
)
from tire_shell_ros.fit.solver import fit, FitError


def add_arguments(parser):
    """Add the verb's options."""
    parser.add_argument('observations', metavar='OBS.yaml',
                        help='observation file (YAML or JSON): tires, free keys, observations')
    parser.add_argument('-o', '--out', required=True, metavar='DIR',
                        help='folder for the fitted tire files, <base tire>_<name>.yaml')
    parser.add_argument('--json', action='store_true',
                        help='print parameters, std, correlation, residuals, cost, warnings')
    parser.add_argument('--overwrite', action='store_true',
                        help='replace fitted tire files that exist in DIR')


def _progress(iteration, cost, values):
    shown = ', '.join(f'{label} = {value:.8g}' for label, value in values.items())
    print(f'iteration {iteration}: cost {cost:.6g}; {shown}', flush=True)


def run(args):
    """Fit, write the tires, print."""
    try:
        observation_set = load_observations(args.observations)
        if not args.overwrite:
            refuse_existing(output_paths(observation_set, args.out).values())
        result = fit(observation_set, progress=None if args.json else _progress)
        written = write_fitted_tires(result, args.out, overwrite=args.overwrite)
    except (ObservationError, OutputError) as exc:
        raise CliError(str(exc))
    except FitError as exc:
        raise CliError(f'{args.observations}: {exc}')
    if args.json:
        out = result.as_json()
        out['files'] = {alias: str(path) for alias, path in written.items()}
        print(json.dumps(out, indent=2))
        return 0
    print_tables(result)
    for alias, path in written.items():
        print(f'wrote {path} ({alias})')
    return 0


def _number(value, digits=6):
    return '-' if value is None else f'{value:.{digits}g}'


def print_tables(result):
    """Print the fitted values with their standard errors, the residuals and the warnings."""
    print(f'\nfitted values ({result.observation_set.name}), +- one standard error:')
    width = max(len(label) for label in result.labels)
    for entry, value, se in zip(result.observation_set.free, result.x, result.std_x):
        print(f'  {entry.label:<{width}}  {value:.8g} +- {se:.2g}   (start {entry.start:.8g}, '
              f'bounds {entry.lower:g}..{entry.upper:g}; {", ".join(entry.aliases)})')
    print('\nresiduals, normalized = (fitted - value) / sigma:')
    rows = [('#', 'quantity', 'tires', 'value', 'fitted', 'sigma', 'unit', 'normalized',
             'source')]
    for r in result.residuals:
        o = r.observation
        rows.append((str(o.index), o.quantity + (f' of {o.of}' if o.of else ''),
                     '/'.join(o.aliases), _number(o.value), _number(r.fitted),
                     _number(o.sigma, 3), o.unit,
                     '-' if r.normalized is None else f'{r.normalized:+.3f}', o.source))
    widths = [max(len(row[k]) for row in rows) for k in range(len(rows[0]))]
    for row in rows:
        print('  ' + '  '.join(cell.ljust(w) for cell, w in zip(row, widths)).rstrip())
    print(f'\ncost {result.cost:.6g} after {result.iterations} iterations '
          f'({result.evaluations} evaluations): {result.message}')
    if result.warnings:
        print('warnings:')
        for text in result.warnings:
            print(f'  - {text}')
