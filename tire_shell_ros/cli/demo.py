"""
``tire-shell demo``: the sample drive through four nodes, recorded, summarized, plotted.

``tire-shell demo --sim``: a coast-down of the MuJoCo car on the four nodes instead.
"""

from tire_shell_ros.cli.errors import CliError
from tire_shell_ros.model import LOSS_LAWS


def add_arguments(parser):
    """Add the verb's options."""
    parser.add_argument('--output-dir', default='out/demo', metavar='DIR',
                        help='each run writes a new run_<UTC time> (--sim: sim_<UTC time>) '
                             'folder here '
                             '(default %(default)s)')
    parser.add_argument('--tire', default='bias_ply_7.50x14', metavar='NAME|PATH')
    parser.add_argument('--loss', choices=LOSS_LAWS, default='viscous')
    parser.add_argument('--rate', type=float, default=2.0,
                        help='replay speed factor (default %(default)s)')
    parser.add_argument('--bag', help='input bag (default: the installed bags/sample_drive)')
    parser.add_argument('--sim', action='store_true',
                        help='instead: coast the MuJoCo car down from 120 km/h on the four '
                             'nodes (tire-shell sim), record and plot speed, drag and loads')
    parser.add_argument('--duration', type=float, default=30.0, metavar='S',
                        help='with --sim: simulated seconds (default %(default)s)')


def run(args):
    """Run the demo and print its summary."""
    from tire_shell_ros.bag import BagError
    from tire_shell_ros.ros.demo import DemoError, print_summary, run_demo
    from tire_shell_ros.table import TableError
    if args.sim:
        return _run_sim_demo(args)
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


def _run_sim_demo(args):
    """Run the simulator's coast-down demo and print its summary."""
    from tire_shell_ros.ros.demo import DemoError, print_sim_summary, run_sim_demo
    if not 0.1 <= args.duration <= 3600:
        raise CliError('--duration must be between 0.1 and 3600 s')
    try:
        summary = run_sim_demo(args.output_dir, duration_s=args.duration,
                               say=lambda line: print(line, flush=True))
    except (DemoError, OSError) as exc:
        raise CliError(str(exc))
    print_sim_summary(summary)
    return 0
