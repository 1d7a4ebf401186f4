"""``tire-shell build-table``: precompute a tire's lookup table and write it to a file."""

import pathlib
import time

from tire_shell_ros.cli.errors import CliError
from tire_shell_ros.cli.loss_option import add_loss_argument, loss_law
from tire_shell_ros.progress import Progress
from tire_shell_ros.quoting import quote_path
from tire_shell_ros.table import build_table, GridSpec, save_table, TableError
from tire_shell_ros.tire_file import load_tire, TireFileError

_DEFAULT = GridSpec()


def add_arguments(parser):
    """Add the verb's options."""
    parser.add_argument('--tire', required=True, metavar='NAME|PATH',
                        help='shipped tire name (bias_ply_7.50x14, belted_7.50x14) or YAML path')
    add_loss_argument(parser)
    parser.add_argument('--out', required=True, metavar='FILE', help='table file to write (.npz)')
    parser.add_argument('--force', action='store_true', help='overwrite an existing FILE')
    parser.add_argument('--quiet', action='store_true',
                        help='no progress (bar or step lines); the result lines still print')
    grid = parser.add_argument_group('grid (defaults: the default table)')
    grid.add_argument('--speed-max', type=float, default=_DEFAULT.speed_max_mps, metavar='M_S',
                      help='highest forward speed [m/s] (default %(default).4g = 200 km/h)')
    grid.add_argument('--n-omega', type=int, default=_DEFAULT.n_omega,
                      help='wheel-speed nodes (default %(default)s)')
    grid.add_argument('--pressure-min', type=float, default=_DEFAULT.pressure_min_Pa,
                      metavar='PA', help='lowest inflation pressure [Pa] (default %(default)g)')
    grid.add_argument('--pressure-max', type=float, default=_DEFAULT.pressure_max_Pa,
                      metavar='PA', help='highest inflation pressure [Pa] (default %(default)g)')
    grid.add_argument('--n-pressure', type=int, default=_DEFAULT.n_pressure,
                      help='pressure nodes (default %(default)s)')
    grid.add_argument('--theta0-max', type=float, default=_DEFAULT.theta0_max, metavar='RAD',
                      help='largest deflection as θ0, H = a0(1 - cos θ0) (default %(default)s)')
    grid.add_argument('--n-contact', type=int, default=_DEFAULT.n_contact,
                      help='deflection nodes above the contact onset (default %(default)s)')


def run(args):
    """Build, save, report."""
    out = pathlib.Path(args.out)
    try:
        exists = out.exists()
    except OSError as exc:  # a name too long for the file system
        raise CliError(f'{quote_path(out)}: {exc.strerror or exc}') from None
    if exists and not args.force:
        raise CliError(f'{quote_path(out)} exists; use --force to overwrite it')
    try:
        tire = load_tire(args.tire)
    except TireFileError as exc:
        raise CliError(str(exc))
    law = loss_law(tire, args.loss, args.tire)
    spec = GridSpec(speed_max_mps=args.speed_max, n_omega=args.n_omega,
                    pressure_min_Pa=args.pressure_min, pressure_max_Pa=args.pressure_max,
                    n_pressure=args.n_pressure, theta0_max=args.theta0_max,
                    n_contact=args.n_contact)
    start = time.perf_counter()
    try:
        # A bar on a terminal, the step lines elsewhere, nothing with --quiet (progress.py).
        with Progress('build-table', quiet=args.quiet) as bar:
            table = build_table(tire, law, spec, progress=bar.note)
            save_table(table, out, overwrite=args.force)
    except TableError as exc:
        raise CliError(str(exc))
    elapsed = time.perf_counter() - start
    print(f'build-table: {table.describe()}')
    print(f'build-table: wrote {out} ({out.stat().st_size / 1e6:.2f} MB) in {elapsed:.2f} s')
    return 0
