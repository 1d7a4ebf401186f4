"""``tire-shell process IN -o OUT``: the node's outputs from a recorded bag, offline."""

import math
import os
import pathlib

from tire_shell_ros.cli.bag_info import add_max_chunk_argument
from tire_shell_ros.cli.errors import CliError
from tire_shell_ros.model import LOSS_LAWS


def add_arguments(parser):
    """Add the verb's options."""
    parser.add_argument('bag', help='input bag folder (rosbag2 layout) or .mcap file')
    parser.add_argument('-o', '--output', required=True, metavar='OUT',
                        help='output bag folder (inputs + every output topic the node publishes)')
    parser.add_argument('--tire', default='bias_ply_7.50x14', metavar='NAME|PATH',
                        help='tire name or YAML path (default %(default)s)')
    parser.add_argument('--loss', choices=LOSS_LAWS, default='viscous', help='loss law')
    parser.add_argument('--table', metavar='FILE',
                        help='lookup table file (default: the cached default table of --tire)')
    parser.add_argument('--topics', nargs='+', metavar='NS',
                        help='wheel namespaces (or their wheel_speed topics) to process; '
                             'default every <ns>/wheel_speed or <ns>/joint_states with a '
                             'sibling <ns>/deflection')
    parser.add_argument('--wheel-joint', default='{wheel}_wheel_joint', metavar='NAME',
                        help='joint whose velocity is the wheel speed in <ns>/joint_states; '
                             '{wheel} is the namespace (default %(default)s: fl_wheel_joint '
                             'in /fl, as config/params.yaml)')
    parser.add_argument('--vertical-input', choices=('deflection', 'load'), default=None,
                        help="the node's vertical_input: each wheel's <ns>/deflection, or its "
                             '<ns>/wheel_load whose deflection is solved (default: what the bag '
                             'has, the deflection if both)')
    parser.add_argument('--pressure', type=float, default=0.0, metavar='PA',
                        help='inflation pressure [Pa] while the bag has no fresh '
                             "<ns>/inflation_pressure (default 0: the tire file's own)")
    parser.add_argument('--stale-timeout', type=float, default=0.5, metavar='S',
                        help='inputs older than this [s] give no output (a stale pressure '
                             'gives way to --pressure, flagged stale_input); default '
                             '%(default)s')
    parser.add_argument('--frame-id', default='',
                        help='tire_wrench frame id (default <wheel>_wheel, e.g. fl_wheel)')
    parser.add_argument('--compression', choices=('zstd', 'lz4', 'none'), default='zstd')
    parser.add_argument('--no-diagnostics', action='store_true',
                        help='do not write /diagnostics')
    parser.add_argument('--overwrite', action='store_true',
                        help='replace OUT if it exists (never the default), once the new bag '
                             'is complete')
    add_max_chunk_argument(parser)


def run(args):
    """Process the bag and print a summary."""
    from tire_shell_ros.bag import BagError
    from tire_shell_ros.bag.process import process_bag, ProcessOptions
    from tire_shell_ros.table import default_table, TableError, TireTable

    source, target = pathlib.Path(args.bag).resolve(), pathlib.Path(args.output).resolve()
    if source == target or target in source.parents:
        # --overwrite empties the output folder first: that would delete the input.
        raise CliError(f'the input {args.bag} is (inside) the output {args.output}: '
                       'write the output bag somewhere else')
    if os.path.lexists(args.output) and not args.overwrite:
        raise CliError(f'{args.output} exists; pass --overwrite to replace it')
    if not args.stale_timeout > 0:
        raise CliError('--stale-timeout must be > 0')
    if not (math.isfinite(args.pressure) and args.pressure >= 0):
        raise CliError("--pressure must be a finite pressure >= 0 Pa (0: the tire file's)")
    try:
        if args.table:
            table = TireTable.load(args.table, loss_law=args.loss)
        else:
            table = default_table(args.tire, args.loss,
                                  progress=lambda m: print(f'process: table: {m}', flush=True))
    except TableError as exc:
        raise CliError(str(exc))
    options = ProcessOptions(inflation_pressure=args.pressure, stale_timeout=args.stale_timeout,
                             frame_id=args.frame_id, compression=args.compression,
                             diagnostics=not args.no_diagnostics, wheel_joint=args.wheel_joint,
                             vertical_input=args.vertical_input or '')
    try:
        summary = process_bag(args.bag, args.output, table, options, wheels=args.topics,
                              overwrite=args.overwrite, max_chunk_bytes=args.max_chunk_bytes,
                              progress=lambda m: print(f'process: {m}', flush=True))
    except BagError as exc:
        raise CliError(str(exc))
    total = summary['messages_in'] + summary['messages_out']
    print(f'process: wrote {args.output}: {summary["messages_out"]} output messages for '
          f'{len(summary["wheels"])} wheel(s) ({", ".join(summary["wheels"])}) in '
          f'{summary["seconds"]:.2f} s, {total / summary["seconds"]:.3g} messages/s '
          f'read+computed+written; table {table.tire.name} {table.loss_law}')
    return 0
