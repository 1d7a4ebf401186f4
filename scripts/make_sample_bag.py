#!/usr/bin/env python3
"""
Regenerate bags/sample_drive/ (the committed sample input bag), deterministically.

python scripts/make_sample_bag.py [--output bags/sample_drive] [--rate 200] [--overwrite]
"""

import argparse
import pathlib
import sys

from tire_shell_ros.bag import BagError
from tire_shell_ros.bag.sample_drive import write_sample_drive

ROOT = pathlib.Path(__file__).resolve().parent.parent


def main(argv=None):
    """Write the sample drive bag."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--output', default=str(ROOT / 'bags' / 'sample_drive'))
    parser.add_argument('--rate', type=float, default=200.0, help='samples per second [Hz]')
    parser.add_argument('--duration', type=float, default=60.0, help='drive length [s]')
    parser.add_argument('--seed', type=int, default=7)
    parser.add_argument('--overwrite', action='store_true', help='replace an existing bag')
    args = parser.parse_args(argv)
    try:
        count = write_sample_drive(args.output, duration_s=args.duration, rate_hz=args.rate,
                                   seed=args.seed, overwrite=args.overwrite)
    except BagError as exc:
        print(f'make_sample_bag: error: {exc}', file=sys.stderr)
        return 2
    print(f'wrote {count} messages to {args.output}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
