"""``tire-shell plot BAG -o PNG``: load, drag, patch edges and speed against time."""

import os
import pathlib

from tire_shell_ros.chunk_limit_option import add_max_chunk_argument
from tire_shell_ros.cli.errors import CliError


def add_arguments(parser):
    """Add the verb's options."""
    parser.add_argument('bag', help='bag folder (rosbag2 layout) or .mcap file')
    parser.add_argument('-o', '--output', required=True, metavar='PNG', help='image to write')
    parser.add_argument('--title', default=None, help='figure title (default: the bag name)')
    parser.add_argument('--dpi', type=int, default=110)
    parser.add_argument('--overwrite', action='store_true', help='replace an existing image')
    add_max_chunk_argument(parser)


def run(args):
    """Read the bag and draw it."""
    from tire_shell_ros.bag import BagError
    from tire_shell_ros.bag.folder import replace_file
    from tire_shell_ros.plots.bag_series import read_bag_series
    from tire_shell_ros.plots.render_bag import render_bag

    out = pathlib.Path(args.output)
    if os.path.lexists(out) and not args.overwrite:
        raise CliError(f'{out} exists; pass --overwrite to replace it')
    if out.is_dir():
        raise CliError(f'{out} is a folder; name the image file to write')
    if not 10 <= args.dpi <= 600:
        raise CliError('--dpi must be between 10 and 600')
    try:
        wheels = read_bag_series(args.bag, max_chunk_bytes=args.max_chunk_bytes)
    except BagError as exc:
        raise CliError(str(exc))
    if not wheels:
        raise CliError(f'{args.bag}: no <ns>/wheel_speed, deflection or tire output topics')
    title = args.title or pathlib.Path(args.bag).name
    image_format = out.suffix.lstrip('.').lower() or 'png'
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        # A new file renamed into place: no half-drawn image, never written through a link.
        replace_file(out, lambda stream: render_bag(wheels, stream, title=title, dpi=args.dpi,
                                                    image_format=image_format))
    except OSError as exc:
        raise CliError(f'{out}: cannot write: {exc.strerror or exc}') from None
    except ValueError as exc:    # matplotlib: a format it does not know
        raise CliError(f'{out}: {exc}') from None
    names = ', '.join(w.namespace for w in wheels)
    print(f'plot: wrote {out} ({names})')
    return 0
