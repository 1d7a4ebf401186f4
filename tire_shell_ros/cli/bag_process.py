"""
``tire-shell process BAG [BAG ...] -o OUT``: the node's outputs from recorded bags, offline.

One bag: OUT is its output bag, as always. Several (or a folder holding bags, or a glob): OUT
is a folder that receives ``<name>/`` and, with ``--table parquet|csv``, ``<name>.<fmt>`` per
input (``fleet``), run in this process, on a local Dask cluster (``--workers N``) or on an
existing one (``--scheduler ADDRESS``); a summary per bag; exit 1 if a bag failed.
"""

import contextlib
import json
import math
import os
import pathlib
import sys

from tire_shell_ros.chunk_limit_option import add_max_chunk_argument
from tire_shell_ros.cli.errors import CliError
from tire_shell_ros.cli.loss_option import add_loss_argument


def add_arguments(parser):
    """Add the verb's options."""
    parser.add_argument('bag', nargs='+', metavar='BAG',
                        help='input bag folder (rosbag2 layout) or .mcap file; several, a '
                             'folder holding bags, or a quoted glob ("drives/*.mcap")')
    parser.add_argument('-o', '--output', required=True, metavar='OUT',
                        help='output bag folder (inputs + every output topic the node '
                             'publishes); with several bags, a folder of <name>/ bags')
    parser.add_argument('--tire', default='bias_ply_7.50x14', metavar='NAME|PATH',
                        help='tire name or YAML path (default %(default)s)')
    add_loss_argument(parser)
    parser.add_argument('--table', action='append', default=[], metavar='parquet|csv|FILE',
                        help="parquet or csv: also write each bag's tire_state outputs as a "
                             'table, OUT/<name>.<fmt> (one bag: OUT.<fmt> beside OUT); a '
                             'FILE: the lookup table, as --lookup-table (both may be given)')
    parser.add_argument('--lookup-table', metavar='FILE',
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
    parser.add_argument('--workers', type=int, default=1, metavar='N',
                        help='bags at a time: 1 (default) in this process; N > 1 on a local '
                             'Dask cluster of N worker processes on 127.0.0.1')
    parser.add_argument('--scheduler', metavar='ADDRESS',
                        help='run on an existing Dask cluster (dask scheduler, dask worker): '
                             'its scheduler, e.g. tcp://10.0.0.5:8786; every worker must see '
                             'the bags and OUT at the same paths')
    parser.add_argument('--connect-timeout', type=float, default=10.0, metavar='S',
                        help='give up on --scheduler (and on its first worker) after this '
                             '[s]; default %(default)s')
    parser.add_argument('--json', action='store_true',
                        help='print the summary as JSON (lines and progress go to stderr)')
    parser.add_argument('--quiet', action='store_true',
                        help='no progress bar and no step lines, only the summary')
    add_max_chunk_argument(parser)


def _tables(args):
    """Split --table into (output table format or '', lookup table file or None)."""
    from tire_shell_ros.bag.tire_table import TABLE_FORMATS  # pyarrow: not for --help
    formats = [v for v in args.table if v in TABLE_FORMATS]
    files = [v for v in args.table if v not in TABLE_FORMATS]
    files += [args.lookup_table] if args.lookup_table else []
    if len(formats) > 1:
        raise CliError(f'--table {formats[0]} and --table {formats[1]}: one table format')
    if len(files) > 1:
        raise CliError(f'two lookup tables ({files[0]}, {files[1]}): give one')
    return (formats[0] if formats else ''), (files[0] if files else None)


def _check_options(args):
    if not args.stale_timeout > 0:
        raise CliError('--stale-timeout must be > 0')
    if not (math.isfinite(args.pressure) and args.pressure >= 0):
        raise CliError("--pressure must be a finite pressure >= 0 Pa (0: the tire file's)")
    if args.workers < 1:
        raise CliError('--workers must be >= 1')
    if args.scheduler and args.workers != 1:
        raise CliError('--workers starts a local cluster, --scheduler uses an existing one: '
                       'give one of them')
    if not (math.isfinite(args.connect_timeout) and args.connect_timeout > 0):
        raise CliError('--connect-timeout must be > 0')


def run(args):
    """Process the bag(s) and print a summary; 0, or 1 if a bag of several failed."""
    from tire_shell_ros.fleet.inputs import expand, InputError

    _check_options(args)
    table_format, lookup_file = _tables(args)
    try:
        inputs, several = expand(args.bag)
    except InputError as exc:
        raise CliError(str(exc))
    out = pathlib.Path(args.output)
    if several:
        tasks = _fleet_tasks(args, inputs, out, table_format, lookup_file)
    else:
        tasks = [_single_task(args, inputs[0], out, table_format, lookup_file)]
    stream = sys.stderr if args.json else sys.stdout
    if several:
        return _run_fleet(args, tasks, stream)
    return _run_single(args, tasks[0], stream)


def _options(args):
    from tire_shell_ros.bag.process import ProcessOptions
    return ProcessOptions(inflation_pressure=args.pressure, stale_timeout=args.stale_timeout,
                          frame_id=args.frame_id, compression=args.compression,
                          diagnostics=not args.no_diagnostics, wheel_joint=args.wheel_joint,
                          vertical_input=args.vertical_input or '')


def _task(args, item, bag_out, table_out, table_format, lookup_file):
    from tire_shell_ros.fleet.task import BagTask, LookupSpec
    lookup = LookupSpec(tire=args.tire, loss=args.loss,
                        path=os.path.abspath(lookup_file) if lookup_file else '')
    return BagTask(name=item.name, source=item.path, output=os.path.abspath(bag_out),
                   lookup=lookup, options=_options(args),
                   table_output=os.path.abspath(table_out) if table_format else '',
                   table_format=table_format,
                   wheels=tuple(args.topics) if args.topics else None,
                   overwrite=args.overwrite, max_chunk_bytes=args.max_chunk_bytes)


def _single_task(args, item, out, table_format, lookup_file):
    """One bag: OUT is its bag and OUT.<fmt> its table, refused if they exist (as always)."""
    source, target = pathlib.Path(item.path).resolve(), out.resolve()
    if source == target or target in source.parents:
        # --overwrite empties the output folder first: that would delete the input.
        raise CliError(f'the input {args.bag[0]} is (inside) the output {args.output}: '
                       'write the output bag somewhere else')
    if os.path.lexists(args.output) and not args.overwrite:
        raise CliError(f'{args.output} exists; pass --overwrite to replace it')
    table_out = out.with_name(f'{out.name}.{table_format}')
    if table_format and os.path.lexists(table_out) and not args.overwrite:
        raise CliError(f'{table_out} exists; pass --overwrite to replace it')
    return _task(args, item, out, table_out, table_format, lookup_file)


def _fleet_tasks(args, inputs, out, table_format, lookup_file):
    """Several bags: OUT a folder of <name>/ and <name>.<fmt>, refused if it exists."""
    from tire_shell_ros.fleet.inputs import check_outside, InputError
    try:
        check_outside(inputs, out)
    except InputError as exc:
        raise CliError(str(exc))
    if os.path.lexists(out):
        if not args.overwrite:
            raise CliError(f'{args.output} exists; pass --overwrite to replace its bags')
        if not out.is_dir():
            raise CliError(f'{args.output} exists and is not a folder: with several bags OUT '
                           'is a folder of output bags')
    return [_task(args, item, out / item.name, out / f'{item.name}.{table_format}',
                  table_format, lookup_file) for item in inputs]


def _load_table(lookup, note):
    """Load the lookup table here: a bad tire or table stops the run before any bag (exit 2)."""
    from tire_shell_ros.fleet.task import remember_table
    from tire_shell_ros.table import default_table, TableError, TireTable
    try:
        if lookup.path:
            table = TireTable.load(lookup.path, loss_law=lookup.loss)
        else:
            table = default_table(lookup.tire, lookup.loss,
                                  progress=lambda m: note(f'table: {m}'))
    except TableError as exc:
        raise CliError(str(exc))
    remember_table(lookup, table)      # in-process tasks use this one
    return table


@contextlib.contextmanager
def _engine(args, tasks, note):
    """Yield the run's engine; after it, delete what killed attempts of ``tasks`` left."""
    from tire_shell_ros.fleet.engine import EngineError, open_engine
    from tire_shell_ros.fleet.task import remove_leftovers
    try:
        engine = open_engine(args.workers, args.scheduler,
                             connect_timeout_s=args.connect_timeout, note=note)
    except EngineError as exc:
        raise CliError(str(exc))
    over = False
    try:
        with engine:
            yield engine
        over = True
    finally:
        # Once the run is over, or its own workers are stopped (an interrupt), no attempt of
        # it is writing. A task cancelled on an existing cluster may still be running there,
        # and one in this process has removed its staging folder itself: theirs to remove.
        if engine.kind == 'local cluster' or (over and engine.kind == 'scheduler'):
            remove_leftovers(tasks)


def _run_single(args, task, stream):
    """One bag, as process always ran it; exit 2 with the reason if it fails."""
    from tire_shell_ros.progress import Progress
    with Progress('process', quiet=args.quiet, stdout=stream) as bar:
        table = _load_table(task.lookup, bar.note)
        with _engine(args, [task], bar.note) as engine:
            (summary,) = engine.run([task])
        if summary['status'] != 'ok':
            raise CliError(summary['error'])
        total = summary['messages_in'] + summary['messages_out']
        table_text = (f'; {summary["table_rows"]} rows in {summary["table"]}'
                      if summary['table'] else '')
        bar.write(f'process: wrote {args.output}: {summary["messages_out"]} output messages '
                  f'for {len(summary["wheels"])} wheel(s) ({", ".join(summary["wheels"])}) in '
                  f'{summary["seconds"]:.2f} s, {total / summary["seconds"]:.3g} messages/s '
                  f'read+computed+written; table {table.tire.name} {table.loss_law}'
                  f'{table_text}')
    if args.json:
        summary.update(tire=table.tire.name, loss_law=table.loss_law)
        print(json.dumps(summary, indent=2), flush=True)
    return 0


def _run_fleet(args, tasks, stream):
    """Several bags: every bag attempted, a line each as it completes, a summary; 0 or 1."""
    import time

    from tire_shell_ros.progress import Progress
    started = time.perf_counter()
    with Progress('process', quiet=args.quiet, stdout=stream) as steps:
        table = _load_table(tasks[0].lookup, steps.note)
    summaries = {}
    with Progress('process', total=len(tasks), unit='bag', quiet=args.quiet,
                  stdout=stream) as bar:
        # In this process a bag's step lines would interleave with the bag lines: only the
        # bar (or nothing) shows progress within a run of several bags.
        with _engine(args, tasks, None) as engine:
            os.makedirs(args.output, exist_ok=True)     # once the engine is there to fill it
            bar.note(f'{len(tasks)} bags, {engine.kind}, {engine.workers} worker(s)'
                     + (f' at {engine.address}' if engine.address else ''))
            messages = 0
            for summary in engine.run(tasks):
                summaries[summary['name']] = summary
                bar.write(f'process: {bag_line(summary)}')
                messages += summary['messages_in'] + summary['messages_out']
                if bar.shown:      # the messages so far, on the bar (no line for it)
                    bar.note(f'{messages:,} messages read + written')
                bar.update()
    ordered = [summaries[task.name] for task in tasks]
    failed = [s for s in ordered if s['status'] != 'ok']
    seconds = time.perf_counter() - started
    result = {
        'output': os.path.abspath(args.output), 'bags': ordered,
        'ok': len(ordered) - len(failed), 'failed': len(failed),
        'engine': engine.kind, 'workers': engine.workers, 'scheduler': engine.address,
        'tire': table.tire.name, 'loss_law': table.loss_law,
        'messages_in': sum(s['messages_in'] for s in ordered),
        'messages_out': sum(s['messages_out'] for s in ordered),
        'flagged': sum(s['flagged'] for s in ordered), 'seconds': seconds,
    }
    if args.json:
        print(json.dumps(result, indent=2), flush=True)
    else:
        print(summary_table(ordered), flush=True)
        print(f'process: {result["ok"]} of {len(ordered)} bags written to {args.output} in '
              f'{seconds:.2f} s ({engine.kind}, {engine.workers} worker(s))'
              + (f'; {len(failed)} failed: ' + ', '.join(s['name'] for s in failed)
                 if failed else ''), flush=True)
    return 1 if failed else 0


def bag_line(summary):
    """One line on one bag's outcome."""
    if summary['status'] != 'ok':
        return f'{summary["name"]}: failed: {summary["error"]}'
    return (f'{summary["name"]}: {summary["messages_in"]} in, {summary["messages_out"]} out, '
            f'{summary["flagged"]} flagged, {summary["skipped_inputs"]} inputs without output, '
            f'{summary["seconds"]:.2f} s')


def summary_table(summaries):
    """Return the per-bag summary as a text table: inputs, outputs, flagged, errors, time."""
    width = max([len('bag')] + [len(s['name']) for s in summaries])
    lines = [f'{"bag":<{width}}  {"inputs":>9}  {"outputs":>9}  {"flagged":>8}  '
             f'{"no output":>9}  {"seconds":>7}  status']
    for s in summaries:
        if s['status'] == 'ok':
            lines.append(f'{s["name"]:<{width}}  {s["messages_in"]:>9}  {s["messages_out"]:>9}  '
                         f'{s["flagged"]:>8}  {s["skipped_inputs"]:>9}  {s["seconds"]:>7.2f}  ok')
        else:
            lines.append(f'{s["name"]:<{width}}  {"-":>9}  {"-":>9}  {"-":>8}  {"-":>9}  '
                         f'{s["seconds"]:>7.2f}  failed: {s["error"]}')
    return '\n'.join(lines)
