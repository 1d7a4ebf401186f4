"""``tire-shell info BAG``: topics, types, counts, duration, start/end, size, compression."""

import json

from tire_shell_ros.chunk_limit_option import add_max_chunk_argument
from tire_shell_ros.cli.errors import CliError


def add_arguments(parser):
    """Declare the verb's arguments."""
    parser.add_argument('bag', help='bag folder (rosbag2 layout) or .mcap file')
    parser.add_argument('--json', action='store_true', help='print one JSON object')
    add_max_chunk_argument(parser)


def bag_summary(path, max_chunk_bytes=None):
    """Return the info of a bag as a plain dict (the ``--json`` output)."""
    from tire_shell_ros.bag import BagError, BagReader
    from tire_shell_ros.bag.limits import MAX_CHUNK_BYTES
    try:
        with BagReader(path, max_chunk_bytes=max_chunk_bytes or MAX_CHUNK_BYTES) as reader:
            return {
                'path': str(reader.path),
                'files': [str(p) for p in reader.files],
                'unfinished_files': [str(p) for p in reader.unfinished],
                'problems': {str(k): v for k, v in reader.problems().items()},
                'profile': reader.profile,
                'library': reader.library,
                'size_bytes': reader.size_bytes,
                'compression': reader.compression,
                'message_count': reader.message_count,
                'start_time_ns': reader.start_time_ns,
                'end_time_ns': reader.end_time_ns,
                'duration_ns': reader.duration_ns,
                'duration_s': reader.duration_ns / 1e9,
                'ros_distro': (reader.metadata or {}).get('ros_distro', ''),
                'topics': [
                    {'name': t.name, 'type': t.msg_type, 'message_count': t.message_count,
                     'serialization_format': t.serialization_format,
                     'type_description_hash': t.type_description_hash,
                     'offered_qos_profiles': t.offered_qos_profiles,
                     'frequency_hz': (t.message_count - 1) / (reader.duration_ns / 1e9)
                     if reader.duration_ns and t.message_count > 1 else 0.0}
                    for t in sorted(reader.topics.values(), key=lambda t: t.name)],
            }
    except BagError as exc:
        raise CliError(str(exc)) from None


def _size(n):
    for unit in ('B', 'KiB', 'MiB', 'GiB'):
        if n < 1024 or unit == 'GiB':
            return f'{n:.1f} {unit}' if unit != 'B' else f'{n} B'
        n /= 1024.0


def run(args):
    """Print the summary."""
    info = bag_summary(args.bag, args.max_chunk_bytes)
    if args.json:
        print(json.dumps(info, indent=2))
        return 0
    start, end = info['start_time_ns'], info['end_time_ns']
    lines = [
        f"Files:         {', '.join(info['files'])}",
        f"Bag size:      {_size(info['size_bytes'])}",
        f"Storage:       mcap (profile {info['profile'] or '?'}, {info['library'] or '?'})",
        f"Compression:   {', '.join(info['compression']) or 'none'}",
        f"Duration:      {info['duration_s']:.9f} s",
        f'Start:         {start // 1_000_000_000}.{start % 1_000_000_000:09d} (ns since epoch)',
        f'End:           {end // 1_000_000_000}.{end % 1_000_000_000:09d}',
        f"Messages:      {info['message_count']}",
        'Topic information:',
    ]
    width = max([len(t['name']) for t in info['topics']] + [5])
    for topic in info['topics']:
        lines.append(f"  {topic['name']:<{width}}  {topic['type']:<34} "
                     f"{topic['message_count']:>9} msgs  {topic['frequency_hz']:8.1f} Hz")
    for path, problem in info['problems'].items():
        lines.append(f'UNFINISHED: {path}: {problem} (run `tire-shell bag repair`)')
    print('\n'.join(lines))
    return 0
