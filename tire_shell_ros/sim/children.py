"""
The simulator's child processes: the wheels (as the launch file starts them) and the recorder.

The wheels run as ``launch/tire_shell.launch.py`` runs them in its default mode (its
``process_settings``: one ``tire_shell_wheels`` process for all wheels), with the package's
parameters file and one more file of the simulator's own settings on top: simulated time,
the JointState wheel speed on ``/joint_states``, the vehicle's tire and joint names, and the
vertical input of the coupling. The recorder is ``tire_shell_record --all``.
Every child is a ``ros.children.Child``: loopback-only DDS, the caller's ROS_DOMAIN_ID, a log
file; a wheels process that exits is started again with the same command (``Child.start``).
"""

import pathlib

import yaml

from tire_shell_ros import paths


def write_wheel_params(path, *, wheels, joints, tire, loss_law, table_path, coupling):
    """
    Write the simulator's settings for the wheels as a parameters file; return its path.

    ``/**`` holds what every wheel shares; ``/<wheel>/tire_shell_node`` its joint name.
    """
    shared = {'use_sim_time': True, 'tire': str(tire), 'loss_law': loss_law,
              'table_path': str(table_path or ''), 'wheel_speed_source': 'joint_state',
              'joint_state_topic': '/joint_states'}
    if coupling == 'estimate':
        shared['vertical_input'] = 'load'
    document = {'/**': {'ros__parameters': shared}}
    for wheel, joint in zip(wheels, joints):
        document[f'/{wheel}/tire_shell_node'] = {'ros__parameters': {'wheel_joint': joint}}
    path = pathlib.Path(path)
    path.write_text(yaml.safe_dump(document, sort_keys=False))
    return path


def wheel_commands(params_file, extra_params_file, wheels):
    """
    Return ``[(label, command), ...]``: the launch file's default processes for ``wheels``.

    The launch file's own ``process_settings`` and ``command_arguments``, with the
    simulator's parameters file after the package's.
    """
    launch = paths.load_launch_module()
    commands = []
    for settings in launch.process_settings(str(params_file), tuple(wheels)):
        command = ([paths.console_script(settings['executable'])]
                   + launch.command_arguments(settings)
                   + ['--params-file', str(extra_params_file)])
        label = settings['label']
        commands.append(('wheels' if label == 'wheels' else f'wheels_{label}', command))
    return commands


def recorder_command(bag_dir):
    """
    ``tire_shell_record`` of every topic into ``bag_dir``.

    Log times are the system clock's, as ``ros2 bag record`` gives them by default; the
    simulated time of each step is in /clock and in every header stamp. (``use_sim_time`` is
    not asked for: ``tire_shell_record`` takes its messages from a wait set of its own, so its
    node's /clock subscription never runs and its ROS time would stay 0.)
    """
    return [paths.console_script('tire_shell_record'), '-o', str(bag_dir), '--all',
            '--qos-depth', '10000']
