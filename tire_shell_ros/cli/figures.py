"""``tire-shell figures``: regenerate the report's Figures 5-15 (and Fig. 16) as images + CSV."""

from tire_shell_ros.cli.errors import CliError
from tire_shell_ros.figures import series
from tire_shell_ros.quoting import quote_path
from tire_shell_ros.tire_file import load_tire, TireFileError

REPORT_TIRES = ('bias_ply_7.50x14', 'belted_7.50x14')
# Constant sets: the printed constants (the default tires) and the constants fitted to the
# report's printed results (config/observations/report.yaml, docs/claims.md).
CONSTANT_SETS = {
    'printed': REPORT_TIRES,
    'report_fit': tuple(name + series.REPORT_FIT_SUFFIX for name in REPORT_TIRES),
}
SET_LABELS = {'report_fit': 'report fit'}


def add_arguments(parser):
    """Add the verb's options."""
    parser.add_argument('-o', '--out-dir', default='figures', metavar='DIR',
                        help='output folder for the images and series.csv (default ./figures)')
    parser.add_argument('--constants', choices=tuple(CONSTANT_SETS), default='printed',
                        help="constant set: the report's printed constants (default) or the "
                             "ones fitted to its printed results (docs/figures/report_fit/)")
    parser.add_argument('--format', choices=('png', 'svg', 'pdf'), default='png',
                        help='image format (default png)')
    parser.add_argument('--points', type=int, default=series.DEFAULT_POINTS, metavar='N',
                        help='speed samples over 0-120 mph (default %(default)s, '
                             f'{series.MIN_POINTS} to {series.MAX_POINTS})')
    parser.add_argument('--dpi', type=float, default=None,
                        help='raster resolution (default 110)')
    parser.add_argument('--quiet', action='store_true',
                        help='no progress bar and no per-file lines')


def run(args):
    """Compute, draw and write the figures: a bar on a terminal, else one line per file."""
    from tire_shell_ros.figures import build
    from tire_shell_ros.progress import Progress

    if args.points < series.MIN_POINTS:
        raise CliError(f'--points must be at least {series.MIN_POINTS}, got {args.points}')
    if args.points > series.MAX_POINTS:
        raise CliError(f'--points must be at most {series.MAX_POINTS} (every 0.1 mph), got '
                       f'{args.points}')
    if args.dpi is not None and not 10.0 <= args.dpi <= 1200.0:
        raise CliError(f'--dpi must be between 10 and 1200, got {args.dpi:g}')
    try:
        tires = [load_tire(name) for name in CONSTANT_SETS[args.constants]]
        note = ''
        if args.constants in SET_LABELS:
            printed = [load_tire(name) for name in CONSTANT_SETS['printed']]
            note = build.constants_note(SET_LABELS[args.constants], tires, printed)
    except TireFileError as exc:
        raise CliError(str(exc))
    with Progress('figures', unit='file', quiet=args.quiet, line_prefix='') as bar:
        def tick(done, total):
            bar.set_total(total)
            bar.update()

        try:
            build.write_figures(args.out_dir, tires, points=args.points, fmt=args.format,
                                dpi=args.dpi, progress=bar.note, tick=tick, note=note)
        except OSError as exc:
            raise CliError(f'cannot write figures to {quote_path(args.out_dir)}: '
                           f'{exc.strerror or exc}')
    return 0
