"""
``tire_shell_wheels``: several ``tire_shell_node`` wheels in one process, on one executor.

What a component container does for C++ nodes: each wheel is its own ``TireShellNode``, in
namespace ``/<wheel>`` with the name ``tire_shell_node``, so its topics, its parameters (the
``/**`` and ``/<wheel>/tire_shell_node`` sections of the same params file), its diagnostics
status and its recording are exactly those of a wheel started on its own. One process instead
of four spares three Python interpreters and three DDS participants: on two cores that is
what lets four wheels take 1 kHz each.

    tire_shell_wheels --wheels fl,fr,rl,rr --ros-args --params-file config/params.yaml

Global ROS arguments apply to every wheel in the process: ``-r __ns:=...`` would put them all
in one namespace, so it is refused; give the wheels with ``--wheels`` instead.
"""

import argparse
import sys

from rclpy.exceptions import InvalidNamespaceException

from tire_shell_ros.node.runner import run_nodes, split_ros_args, StartupError
from tire_shell_ros.node.tire_shell_node import TireShellNode

PROGRAM = 'tire_shell_wheels'
DEFAULT_WHEELS = ('fl', 'fr', 'rl', 'rr')


def parse_wheels(text):
    """Return the wheel namespaces of a comma (or space) separated list, checked."""
    wheels = [w.strip().strip('/') for w in text.replace(',', ' ').split()]
    if not wheels or any(not w for w in wheels):
        raise argparse.ArgumentTypeError(f'no wheel names in {text!r}: give e.g. fl,fr,rl,rr')
    duplicated = sorted({w for w in wheels if wheels.count(w) > 1})
    if duplicated:
        raise argparse.ArgumentTypeError(f'wheel given twice: {", ".join(duplicated)}')
    return tuple(wheels)


def main(args=None):
    """Entry point of the ``tire_shell_wheels`` console script (``--ros-args`` welcome)."""
    argv = list(sys.argv if args is None else args)
    own_args, ros_args = split_ros_args(argv)
    parser = argparse.ArgumentParser(
        prog=PROGRAM, description='Run several tire_shell_node wheels in one process.',
        epilog='ROS arguments (--ros-args --params-file FILE ...) apply to every wheel.')
    parser.add_argument('--wheels', type=parse_wheels, default=DEFAULT_WHEELS,
                        help='wheel namespaces, comma separated (default: fl,fr,rl,rr)')
    options = parser.parse_args(own_args)
    if any(token.startswith('__ns:=') or ':__ns:=' in token for token in ros_args):
        print(f'{PROGRAM}: -r __ns:= would put every wheel of this process in one namespace; '
              'name the wheels with --wheels instead', file=sys.stderr)
        return 2

    def create(nodes):
        for wheel in options.wheels:
            try:
                node = TireShellNode(namespace=f'/{wheel}')
            except InvalidNamespaceException as exc:
                raise StartupError(f'wheel {wheel!r} is not a valid namespace: {exc}') from None
            nodes.append(node)

    return run_nodes(create, ros_args, label=PROGRAM)


if __name__ == '__main__':
    sys.exit(main())
