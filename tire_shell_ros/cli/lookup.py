"""``tire-shell lookup``: evaluate a lookup table (a file, or the tire's cached default)."""

import sys
import warnings

from tire_shell_ros.cli import operating_points as op
from tire_shell_ros.cli.errors import CliError
from tire_shell_ros.table import default_table, TableError, TireTable
from tire_shell_ros.tire_file import load_tire, TireFileError

EXTRA_KEYS = ('omega_rad_s', 'speed_mps', 'deflection_m', 'pressure_Pa', 'shear_fwd_N',
              'shear_aft_N', 'decay_d_aft', 'alpha2', 'c_bar')


def add_arguments(parser):
    """Add the verb's options."""
    parser.add_argument('--table', metavar='FILE',
                        help='table file from build-table (default: the cached default table '
                             'of --tire, built on first use)')
    parser.add_argument('--tire', metavar='NAME|PATH', default='bias_ply_7.50x14',
                        help='tire of the default table (default %(default)s); with --table, '
                             'the table must have been built for it if given explicitly')
    parser.add_argument('--loss', default=None, metavar='LAW',
                        help="loss law of the default table (default the tire file's "
                             'loss.law, else viscous); with --table, checked against the file')
    op.add_point_arguments(parser)
    parser.add_argument('--json', action='store_true', help='print JSON (contract keys)')


def _explicit(parser_default, value):
    return value is not None and value != parser_default


def run(args):
    """Load or build the table, look up, print."""
    try:
        if args.table:
            tire = None
            if _explicit('bias_ply_7.50x14', args.tire):
                try:
                    tire = load_tire(args.tire)
                except TireFileError as exc:
                    raise CliError(str(exc))
            table = TireTable.load(args.table, tire=tire, loss_law=args.loss)
        else:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter('always')
                table = default_table(args.tire, args.loss)
            for warning in caught:
                print(f'tire-shell lookup: warning: {warning.message}', flush=True,
                      file=sys.stderr)
    except TableError as exc:
        raise CliError(str(exc))
    omega, deflection, pressure, vector = op.operating_points(args, table.tire)
    result = table.lookup(omega, deflection, pressure)
    op.print_records(op.records(result, EXTRA_KEYS), args.json, vector)
    return 0
