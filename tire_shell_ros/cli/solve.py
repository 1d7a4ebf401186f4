"""``tire-shell solve``: the model solved directly (no table) at one or more points."""

from tire_shell_ros.cli import operating_points as op
from tire_shell_ros.cli.errors import CliError
from tire_shell_ros.cli.loss_option import add_loss_argument, loss_law
from tire_shell_ros.model import solve
from tire_shell_ros.tire_file import load_tire, TireFileError

EXTRA_KEYS = ('omega_rad_s', 'speed_mps', 'deflection_m', 'pressure_Pa', 'shear_fwd_N',
              'shear_aft_N', 'decay_d_aft', 'alpha2', 'c_bar')


def add_arguments(parser):
    """Add the verb's options."""
    parser.add_argument('--tire', required=True, metavar='NAME|PATH',
                        help='shipped tire name (bias_ply_7.50x14, belted_7.50x14) or YAML path')
    op.add_point_arguments(parser)
    add_loss_argument(parser)
    parser.add_argument('--include-shear', action='store_true',
                        help='add the edge shear mismatch Q_F, Q_A (Eqs. 49-52) to the load')
    parser.add_argument('--json', action='store_true', help='print JSON (contract keys)')


def run(args):
    """Solve and print."""
    try:
        tire = load_tire(args.tire)
    except TireFileError as exc:
        raise CliError(str(exc))
    law = loss_law(tire, args.loss, args.tire)
    omega, deflection, pressure, vector = op.operating_points(args, tire)
    sol = solve(tire, omega, deflection, pressure, loss=law,
                include_shear=args.include_shear)
    op.print_records(op.records(sol.as_dict(), EXTRA_KEYS), args.json, vector)
    return 0
