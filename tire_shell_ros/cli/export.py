"""
``tire-shell export BAG --table parquet|csv``: a bag's ``tire_state`` outputs as one table.

For a bag ``tire-shell process`` wrote, or one a node recorded live (``record: true``) or
``tire_shell_record`` took from the graph. Columns, row order and file settings are
``bag.tire_table``'s (docs/bags.md). The default FILE is ``<bag name>.<format>`` in the current
folder (the bag's folder name, or the ``.mcap`` file's stem): the bag's own place may be
read-only, and a table beside a bag folder would look like one of its files.
"""

import json
import pathlib
import time

from tire_shell_ros.bag.errors import BagError
from tire_shell_ros.bag.tire_table import (
    check_target,
    default_table_path,
    read_columns,
    TABLE_FORMATS,
    TableExistsError,
    write_columns,
)
from tire_shell_ros.cli.errors import CliError
from tire_shell_ros.quoting import quote_path


def add_arguments(parser):
    """Declare the verb's arguments."""
    parser.add_argument('bag', help='bag folder (rosbag2 layout) or .mcap file')
    parser.add_argument('--table', choices=TABLE_FORMATS, default=None,
                        help="table format (default: FILE's suffix if it is one, else parquet)")
    parser.add_argument('-o', '--out', metavar='FILE', default=None,
                        help='table file to write (default: <bag name>.<format> here)')
    parser.add_argument('--overwrite', action='store_true', help='replace an existing FILE')
    parser.add_argument('--json', action='store_true', help='print one JSON object')


def table_format(requested, out):
    """Return the format: the one asked for, else FILE's suffix if it names one, else parquet."""
    if requested:
        return requested
    suffix = pathlib.Path(out).suffix.lstrip('.').lower() if out else ''
    return suffix if suffix in TABLE_FORMATS else TABLE_FORMATS[0]


def run(args):
    """Read the bag's tire_state messages, write the table, report."""
    fmt = table_format(args.table, args.out)
    out = pathlib.Path(args.out) if args.out else default_table_path(args.bag, fmt)
    start = time.perf_counter()
    try:
        check_target(out, fmt, args.overwrite, args.bag)    # refused before the bag is read
        columns = read_columns(args.bag)
        write_columns(columns, out, fmt, overwrite=args.overwrite)
    except TableExistsError:
        raise CliError(f'{quote_path(out)} exists; use --overwrite to replace it') from None
    except (BagError, OSError) as exc:
        raise CliError(str(exc)) from None
    wheels = {}
    for wheel in columns['wheel'].tolist():
        wheels[wheel] = wheels.get(wheel, 0) + 1
    summary = {'bag': str(args.bag), 'table': str(out), 'format': fmt,
               'rows': len(columns['stamp_ns']), 'wheels': wheels,
               'seconds': time.perf_counter() - start}
    if args.json:
        print(json.dumps(summary, indent=2))
        return 0
    counts = ', '.join(f'{wheel} {count}' for wheel, count in wheels.items()) or 'none'
    print(f"export: wrote {summary['rows']} rows ({counts}) to {out} "
          f"in {summary['seconds']:.2f} s")
    return 0
