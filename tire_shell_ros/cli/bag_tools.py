"""``tire-shell bag repair BAG``: finish a bag left behind by a killed recorder."""

import json

from tire_shell_ros.chunk_limit_option import add_max_chunk_argument
from tire_shell_ros.cli.errors import CliError


def add_arguments(parser):
    """Declare the ``bag`` sub-verbs."""
    sub = parser.add_subparsers(dest='bag_command', metavar='COMMAND')
    sub.required = True
    repair = sub.add_parser(
        'repair', help='finish unfinished .mcap files (summary, index) and write metadata.yaml',
        description='Rewrite every unfinished .mcap of a bag as a complete file, replacing it '
                    'atomically; the original is kept as <file>.orig unless --no-keep-original.')
    repair.add_argument('bag', help='bag folder or .mcap file')
    repair.add_argument('--no-keep-original', action='store_true',
                        help='do not keep the unfinished originals as .orig')
    repair.add_argument('--compression', choices=('zstd', 'lz4', 'none'), default='zstd')
    repair.add_argument('--json', action='store_true', help='print the report as JSON')
    add_max_chunk_argument(repair)


def run(args):
    """Run the chosen sub-verb."""
    from tire_shell_ros.bag import BagError
    from tire_shell_ros.bag.repair import repair_bag
    try:
        report = repair_bag(args.bag, keep_original=not args.no_keep_original,
                            compression=args.compression, max_chunk_bytes=args.max_chunk_bytes)
    except BagError as exc:
        raise CliError(str(exc)) from None
    if args.json:
        print(json.dumps(report, indent=2))
        return 0
    if not report['files']:
        print(f'{args.bag}: every file is complete; nothing to repair')
    for item in report['files']:
        topics = ', '.join(f'{t}: {n}' for t, n in sorted(item['topics'].items()))
        print(f"repaired {item['file']} ({item['problem']}): recovered {item['messages']} "
              f"messages ({topics or 'none'})"
              + (f", {item['lost_chunks']} unreadable chunk(s) dropped"
                 if item['lost_chunks'] else '')
              + (f"; original kept as {item['original']}" if item.get('original') else ''))
    if report['metadata']:
        print(f"wrote {report['metadata']}")
    return 0
