"""
``tire-shell claims``: the report's checkable claims against both constant sets.

Writes docs/claims.md (``-o``) or prints it; ``--json`` prints the claims as JSON. ``--refit``
first fits the report's observations one shell constant at a time and writes the fit record
and the ``*_report_fit`` tires into ``--config DIR`` (``tire_shell_ros.claims``).
"""

import json
import os
import pathlib

from tire_shell_ros import paths
from tire_shell_ros.cli.errors import CliError
from tire_shell_ros.fit.observations import ObservationError
from tire_shell_ros.fit.output import OutputError
from tire_shell_ros.fit.solver import FitError
from tire_shell_ros.quoting import quote_path
from tire_shell_ros.tire_file import TireFileError


def add_arguments(parser):
    """Add the verb's options."""
    parser.add_argument('-o', '--out', metavar='FILE',
                        help='write the Markdown page here (e.g. docs/claims.md); default: '
                             'print it')
    parser.add_argument('--json', action='store_true',
                        help='print the claims, verdicts and fits as JSON instead')
    parser.add_argument('--config', metavar='DIR',
                        help='config directory with observations/report.yaml, the fit record '
                             'and tires/ (default: the installed one)')
    parser.add_argument('--refit', action='store_true',
                        help='fit h, E and a (each with g) first; write the fit record and '
                             'the best fit as tires/*_report_fit.yaml into --config DIR')
    parser.add_argument('--overwrite', action='store_true',
                        help='replace FILE even if tire-shell claims did not write it')


def _refuse_foreign(path, overwrite):
    """Refuse to replace a file this verb did not write, unless ``--overwrite``."""
    from tire_shell_ros.claims.page import GENERATED_MARK

    if overwrite or not os.path.lexists(path):
        return
    try:
        with open(path, encoding='utf-8', errors='replace') as handle:
            head = handle.read(4096)
    except OSError as exc:
        raise CliError(f'cannot read {quote_path(path)}: {exc.strerror or exc}')
    if GENERATED_MARK not in head:
        raise CliError(f'{quote_path(path)} exists and was not written by tire-shell claims; '
                       'pass --overwrite to replace it')


def run(args):
    """Refit if asked, compute every claim, write or print the page."""
    from tire_shell_ros.claims import fits, page, quoted

    if args.refit and args.config is None:
        raise CliError('--refit writes into the config directory: name it with --config DIR '
                       "(the source tree's config/)")
    config_dir = pathlib.Path(args.config) if args.config else paths.config_dir()
    if args.out:
        _refuse_foreign(args.out, args.overwrite)
    try:
        if args.refit:
            observation_set = quoted.load_report(config_dir)
            record = fits.refit(observation_set, config_dir, progress=print)
            print(f'best: {record["best"]}; wrote '
                  + ', '.join(str(config_dir / 'tires' / name)
                              for name in record['tires'].values())
                  + f' and {config_dir / "observations" / fits.RECORD_NAME}', flush=True)
        report = page.build(config_dir)
    except (ObservationError, TireFileError, OutputError, fits.RecordError) as exc:
        raise CliError(str(exc))
    except FitError as exc:
        raise CliError(f'{quoted.report_observation_path(config_dir)}: {exc}')
    except OSError as exc:
        raise CliError(f'{quote_path(exc.filename or config_dir)}: {exc.strerror or exc}')
    if args.json:
        print(json.dumps(page.as_json(report), indent=2))
        return 0
    text = page.markdown(report)
    if not args.out:
        print(text, end='')
        return 0
    try:
        pathlib.Path(args.out).write_text(text, encoding='utf-8')
    except OSError as exc:
        raise CliError(f'cannot write {quote_path(args.out)}: {exc.strerror or exc}')
    print(f'wrote {args.out} ({len(report.claims())} claims)')
    return 0
