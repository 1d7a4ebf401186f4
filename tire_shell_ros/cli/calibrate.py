"""
``tire-shell calibrate``: a tire YAML fitted to a user's measurements (section IV).

The one-measurement closed form of the report: KA from one static patch length (Eq. 23 at the
measured edge, section IV), and the loss coefficient from one drag. ``tire-shell fit``
generalizes it: any tire-file constants, any number of observations of any quantity, several
tires at once, by weighted least squares with standard errors (docs/fit.md).
"""

import math
import pathlib

from tire_shell_ros.cli.errors import CliError
from tire_shell_ros.model import LOSS_LAWS
from tire_shell_ros.model.calibrate import CalibrationError, KA_from_patch_length, loss_from_drag
from tire_shell_ros.tire_file import load_tire, save_tire, TireFileError


def add_arguments(parser):
    """Add the verb's options."""
    parser.description = (
        "KA from one static patch length and the loss coefficient from one drag: the "
        "report's one-measurement closed form (section IV). `tire-shell fit` generalizes it "
        "to any constants, many observations and several tires (weighted least squares).")
    parser.add_argument('--tire', default='bias_ply_7.50x14', metavar='NAME|PATH',
                        help='tire whose shell constants are kept (default bias_ply_7.50x14)')
    parser.add_argument('--deflection', type=float, required=True, metavar='M',
                        help='static deflection of the patch measurement [m]')
    parser.add_argument('--patch-length', type=float, required=True, metavar='M',
                        help='measured static contact patch length [m]')
    parser.add_argument('--drag', type=float, metavar='N',
                        help='measured rolling drag [N] (also fits the loss coefficient)')
    parser.add_argument('--drag-omega', type=float, metavar='RAD_S',
                        help='wheel speed of the drag measurement [rad/s]')
    parser.add_argument('--drag-deflection', type=float, metavar='M',
                        help='deflection of the drag measurement [m] (default --deflection)')
    parser.add_argument('--pressure', type=float, metavar='PA',
                        help="inflation pressure [Pa] (default: the base tire's)")
    parser.add_argument('--loss', choices=LOSS_LAWS, default='viscous',
                        help='loss law whose coefficient --drag fits')
    parser.add_argument('--name', help='name of the new tire (default: the output file stem)')
    parser.add_argument('-o', '--out', required=True, help='tire YAML to write')
    parser.add_argument('--force', action='store_true', help='replace an existing --out file')


def _check_numbers(args):
    """Refuse NaN and infinities up front: the fit would carry them into the tire file."""
    for option in ('deflection', 'patch_length', 'drag', 'drag_omega', 'drag_deflection',
                   'pressure'):
        value = getattr(args, option)
        if value is not None and not math.isfinite(value):
            raise CliError(f'--{option.replace("_", "-")} must be a finite number, got {value}')
    if args.pressure is not None and not args.pressure > 0.0:
        raise CliError(f'--pressure must be > 0 Pa, got {args.pressure:g}')


def run(args):
    """Calibrate and write the YAML."""
    _check_numbers(args)
    try:
        base = load_tire(args.tire)
        changes = {}
        if args.pressure is not None:
            changes['inflation_pressure_Pa'] = args.pressure
        tire = base.replace(**changes)
        KA = KA_from_patch_length(tire, args.deflection, args.patch_length)
        tire = tire.replace(KA=KA)
        notes = [f'KA = {KA:.6g} from a {args.patch_length} m static patch at '
                 f'{args.deflection} m deflection']
        if args.drag is not None:
            if args.drag_omega is None:
                raise CliError('--drag needs --drag-omega (the speed it was measured at)')
            coefficient = loss_from_drag(tire, args.drag, args.drag_omega,
                                         args.drag_deflection or args.deflection,
                                         tire.inflation_pressure_Pa, args.loss)
            attr = 'viscous_c_bar' if args.loss == 'viscous' else 'structural_g'
            tire = tire.replace(**{attr: coefficient})
            notes.append(f'{attr} = {coefficient:.6g} from {args.drag} N drag at '
                         f'{args.drag_omega} rad/s')
        tire = tire.replace(name=args.name or pathlib.Path(args.out).stem)
        save_tire(tire, args.out, description=f'calibrated from {base.name}',
                  provenance='; '.join(notes), overwrite=args.force)
    except (CalibrationError, TireFileError) as exc:
        raise CliError(str(exc))
    for note in notes:
        print(note)
    print(f'wrote {args.out}')
    return 0
