"""
``tire-shell``: one command, one sub-module per verb (argument parsing only).

Each verb module defines ``add_arguments(parser)`` and ``run(args) -> int``. Verbs are imported
only when chosen, so ``tire-shell solve`` never pays for matplotlib or mcap.
"""

import argparse
import importlib
import os
import sys

from tire_shell_ros.cli.errors import CliError

# verb -> (module under tire_shell_ros.cli, one-line help)
VERBS = {
    'solve': ('solve', 'solve the shell model directly at operating points'),
    'lookup': ('lookup', 'evaluate a lookup table at operating points'),
    'build-table': ('build_table', 'precompute a lookup table for a tire'),
    'figures': ('figures', "regenerate the report's Figures 5-15 as PNG + CSV"),
    'calibrate': ('calibrate', 'fit KA (and the loss coefficient) to measurements'),
    'fit': ('fit', 'fit tire-file constants to observations (weighted least squares)'),
    'claims': ('claims', "the report's checkable claims against both constant sets"),
    'info': ('bag_info', 'topics, types, counts and duration of a bag'),
    'process': ('bag_process', 'run the model over recorded bags, offline'),
    'export': ('export', 'write the tire_state outputs of a bag as a Parquet or CSV table'),
    'bag': ('bag_tools', 'bag maintenance (repair)'),
    'plot': ('bag_plot', 'plot load, drag, patch edges and speed of a bag'),
    'demo': ('demo', 'build the default table, replay the sample bag, record, plot'),
    'sim': ('sim', 'a MuJoCo vehicle on four tire nodes, in lockstep on /clock'),
}


def build_parser(argv):
    """Build the top-level parser; only the chosen verb's module is imported."""
    parser = argparse.ArgumentParser(
        prog='tire-shell',
        description='Rolling tire state from the elastically supported cylindrical shell.')
    sub = parser.add_subparsers(dest='verb', metavar='VERB')
    sub.required = True
    chosen = next((a for a in argv if not a.startswith('-')), None)
    for verb, (module_name, help_text) in VERBS.items():
        verb_parser = sub.add_parser(verb, help=help_text, description=help_text)
        if verb == chosen:
            module = importlib.import_module('tire_shell_ros.cli.' + module_name)
            module.add_arguments(verb_parser)
            verb_parser.set_defaults(_run=module.run)
    return parser


def main(argv=None):
    """Entry point of the ``tire-shell`` console script."""
    if argv is None:
        argv = sys.argv[1:]
    try:
        from rclpy.utilities import remove_ros_args
        argv = remove_ros_args(['tire-shell'] + list(argv))[1:]
    except ImportError:  # the model verbs work without ROS installed
        pass
    parser = build_parser(argv)
    args = parser.parse_args(argv)
    try:
        return int(args._run(args) or 0)
    except CliError as exc:
        print(f'tire-shell {args.verb}: error: {exc}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f'tire-shell {args.verb}: interrupted', file=sys.stderr)
        return 130
    except BrokenPipeError:
        # `tire-shell info BAG | head`: the reader left; say nothing more, as Unix tools do.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141


if __name__ == '__main__':
    sys.exit(main())
