"""
Launch four ``tire_shell_node`` wheels (fl, fr, rl, rr), one namespace each, one params file.

    ros2 launch tire_shell_ros tire_shell.launch.py params_file:=/path/to/params.yaml

Every wheel reads the same file: ``/**`` sets what they share, ``/<wheel>/tire_shell_node``
sections set what differs (frame_id, wheel_joint). ``wheel_node_settings`` describes the same
four nodes without importing ``launch``, so Python tools (test/node_harness.py,
bench/bench_node.py) start them exactly as this file does.
"""

PACKAGE = 'tire_shell_ros'
EXECUTABLE = 'tire_shell_node'
NODE_NAME = 'tire_shell_node'
WHEELS = ('fl', 'fr', 'rl', 'rr')


def wheel_node_settings(params_file, wheels=WHEELS):
    """
    Return one plain dict per wheel node: what ``launch_ros.actions.Node`` is given below.

    Parameters
    ----------
    params_file : str or launch substitution
        The parameters file every wheel reads.
    wheels : sequence of str
        Wheel namespaces.

    """
    return [{'namespace': wheel, 'name': NODE_NAME, 'executable': EXECUTABLE,
             'params_files': [params_file], 'remappings': []} for wheel in wheels]


def ros_arguments(settings):
    """Return the ``--ros-args`` a launch_ros Node passes for one ``wheel_node_settings`` entry."""
    args = ['--ros-args', '-r', f'__node:={settings["name"]}',
            '-r', f'__ns:=/{settings["namespace"]}']
    for path in settings['params_files']:
        args += ['--params-file', str(path)]
    for source, target in settings['remappings']:
        args += ['-r', f'{source}:={target}']
    return args


def generate_launch_description():
    """Declare ``params_file`` (default: the installed config/params.yaml); start 4 wheels."""
    from launch.actions import DeclareLaunchArgument
    from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
    from launch_ros.actions import Node
    from launch_ros.substitutions import FindPackageShare

    from launch import LaunchDescription

    params_file = LaunchConfiguration('params_file')
    actions = [DeclareLaunchArgument(
        'params_file',
        default_value=PathJoinSubstitution([FindPackageShare(PACKAGE), 'config', 'params.yaml']),
        description='Parameters file for all four wheels (/** and /<wheel>/tire_shell_node).')]
    for settings in wheel_node_settings(params_file):
        actions.append(Node(
            package=PACKAGE, executable=settings['executable'], name=settings['name'],
            namespace=settings['namespace'], parameters=settings['params_files'],
            remappings=settings['remappings'], output='screen', emulate_tty=True))
    return LaunchDescription(actions)
