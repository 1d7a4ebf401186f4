"""
The ``--max-chunk-bytes`` option of every command that reads bags, parsed in one place.

It lives beside the bag layer, not in it, so that parsing a command line (``tire-shell
info``, ``tire_shell_play``...) imports no bag code; ``DEFAULT_MAX_CHUNK`` is
``bag.limits.MAX_CHUNK_BYTES`` written as the option takes it (test_hostile_bags.py checks that
the two agree).
"""

import argparse
import re

DEFAULT_MAX_CHUNK = '256M'
_UNITS = {'': 1, 'k': 1024, 'm': 1024 ** 2, 'g': 1024 ** 3}


def byte_count(text):
    """Parse ``N``, ``NK``, ``NM`` or ``NG`` (binary: K = 1024 bytes) into bytes, > 0."""
    match = re.fullmatch(r'(\d{1,15})([kmg]?)(i?b)?', text.strip().lower())
    if not match or int(match.group(1)) == 0:
        raise argparse.ArgumentTypeError(
            f'{text!r:.40} is not a size in bytes > 0 (e.g. 268435456, 256M, 1G)')
    return int(match.group(1)) * _UNITS[match.group(2)]


def add_max_chunk_argument(parser):
    """Add ``--max-chunk-bytes``, the bag reader's chunk size limit, to a command reading bags."""
    parser.add_argument(
        '--max-chunk-bytes', type=byte_count, default=byte_count(DEFAULT_MAX_CHUNK),
        metavar='SIZE',
        help='refuse a chunk declaring more uncompressed bytes than this (a decompression '
             f'bomb); raise it only for a trusted bag (default {DEFAULT_MAX_CHUNK}, '
             'K/M/G = 1024^1..3 bytes)')
