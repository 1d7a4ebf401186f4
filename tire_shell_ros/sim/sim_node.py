"""
``tire_shell_sim``: the simulator run as a ROS node, its settings as declared parameters.

The same run as ``tire-shell sim`` (``run.run_sim``), for a launch file or ``ros2 run``::

    tire_shell_sim --ros-args -p scenario:=coastdown -p duration:=10.0 -p record:=/tmp/coast

Every setting of ``options.SPECS`` is a read-only parameter with its description and range
(``ros2 param describe``); a bad value at start-up is one line naming the parameter and exit
code 2. The summary goes to the log, and to ``summary_path`` as JSON if it is set; the
process exits when the run is done.
"""

import dataclasses
import json
import sys

from rcl_interfaces.msg import SetParametersResult
from rclpy.exceptions import ParameterException
from rclpy.node import Node

from tire_shell_ros.node.runner import split_ros_args, StartupError
from tire_shell_ros.sim import options as sim_options
from tire_shell_ros.sim.run import run_process

PROGRAM = 'tire_shell_sim'


class SimNode(Node):
    """The simulator's node: declares the run's settings as parameters."""

    def __init__(self):
        super().__init__(PROGRAM)
        self.add_on_set_parameters_callback(self.on_set_parameters)
        try:
            values = {spec.name: self.declare_parameter(spec.name, spec.default,
                                                        spec.descriptor()).value
                      for spec in sim_options.SPECS if spec.name != 'node_name'}
        except ParameterException as exc:
            self.destroy_node()
            raise StartupError(f'bad parameter: {exc}') from None
        try:
            self.options = sim_options.check(sim_options.SimOptions(
                **values, node_name=self.get_name()))
        except ValueError as exc:
            self.destroy_node()
            raise StartupError(f'bad parameter: {exc}') from None

    def on_set_parameters(self, params):
        """Refuse values ``options.check_value`` refuses (only this node's own names)."""
        for param in params:
            if param.name in sim_options.SPEC_BY_NAME:
                reason = sim_options.check_value(param.name, param.value)
                if reason:
                    return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)


def _log_summary(node, summary):
    brief = {k: summary[k] for k in ('scenario', 'coupling', 'vehicle_mass_kg', 'steps',
                                     'sim_time_s', 'wall_time_s', 'real_time_factor',
                                     'missed_wrenches', 'bag')}
    node.get_logger().info('summary: ' + json.dumps(brief))


def main(args=None):
    """Entry point of the ``tire_shell_sim`` console script (``--ros-args`` welcome)."""
    argv = list(sys.argv if args is None else args)
    own, ros_args = split_ros_args(argv)
    if own:
        print(f'{PROGRAM}: error: settings are ROS parameters (--ros-args -p scenario:=settle '
              f'...), not arguments: {" ".join(own)}', file=sys.stderr)
        return 2
    made = []

    def make_node():
        made.append(SimNode())
        return made[-1]

    def options(node):
        return dataclasses.replace(node.options)

    def say(line):
        if made:
            made[-1].get_logger().info(line)

    def report(summary):
        _log_summary(made[-1], summary)

    return run_process(options, label=f'{PROGRAM}: error', report=report, say=say,
                       make_node=make_node, args=ros_args)


if __name__ == '__main__':
    sys.exit(main())
