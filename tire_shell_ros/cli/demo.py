"""``tire-shell demo``: the sample drive through four nodes, recorded, summarized, plotted."""

from tire_shell_ros.cli.errors import CliError
from tire_shell_ros.model import LOSS_LAWS


def add_arguments(parser):
    """Add the verb's options."""
    parser.add_argument('--output-dir', default='out/demo', metavar='DIR',
                        help='each run writes a new run_<UTC time> folder here '
                             '(default %(default)s)')
    parser.add_argument('--tire', default='bias_ply_7.50x14', metavar='NAME|PATH')
    parser.add_argument('--loss', choices=LOSS_LAWS, default='viscous')
    parser.add_argument('--rate', type=float, default=2.0,
                        help='replay speed factor (default %(default)s)')
    parser.add_argument('--bag', help='input bag (default: the installed bags/sample_drive)')


def run(args):
    """Run the demo and print its summary."""
    from tire_shell_ros.bag import BagError
    from tire_shell_ros.ros.demo import DemoError, print_summary, run_demo
    from tire_shell_ros.table import TableError
    if not 0.1 <= args.rate <= 20:
        raise CliError('--rate must be between 0.1 and 20')
    try:
        summary = run_demo(args.output_dir, tire=args.tire, loss_law=args.loss,
                           rate=args.rate, bag=args.bag,
                           say=lambda line: print(line, flush=True))
    except (DemoError, BagError, TableError, OSError) as exc:
        raise CliError(str(exc))
    print_summary(summary)
    return 0
