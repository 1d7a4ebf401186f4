"""
Launch four ``tire_shell_node`` wheels (fl, fr, rl, rr), one namespace each, one params file.

    ros2 launch tire_shell_ros tire_shell.launch.py params_file:=/path/to/params.yaml
    ros2 launch tire_shell_ros tire_shell.launch.py mode:=per_wheel

Every wheel reads the same file: ``/**`` sets what they share, ``/<wheel>/tire_shell_node``
sections set what differs (frame_id, wheel_joint). ``mode`` says how the wheels are hosted:
``one_process`` (default) runs all four in one ``tire_shell_wheels`` process on one executor,
as a component container would; ``per_wheel`` runs one ``tire_shell_node`` process per wheel.
The nodes (names, namespaces, parameters, topics) are the same either way.

``wheel_node_settings`` (the nodes) and ``process_settings`` (the processes that host them)
describe the same launch without importing ``launch``, so Python tools (test/node_harness.py,
bench/bench_node.py, the demo) start the wheels exactly as this file does:
``[settings['executable']] + command_arguments(settings)`` for each process.
"""

PACKAGE = 'tire_shell_ros'
EXECUTABLE = 'tire_shell_node'
MULTI_EXECUTABLE = 'tire_shell_wheels'
NODE_NAME = 'tire_shell_node'
WHEELS = ('fl', 'fr', 'rl', 'rr')
MODES = ('one_process', 'per_wheel')
# bench/bench_node.py: one process takes 4 x 1 kHz with fewer drops and a shorter tail.
DEFAULT_MODE = 'one_process'


def wheel_node_settings(params_file, wheels=WHEELS):
    """
    Return one plain dict per wheel node, as a ``launch_ros.actions.Node`` of its own gets it.

    In mode ``per_wheel`` these are the processes; in ``one_process`` the same nodes live in
    one ``tire_shell_wheels`` process (``process_settings``).

    Parameters
    ----------
    params_file : str or launch substitution
        The parameters file every wheel reads.
    wheels : sequence of str
        Wheel namespaces.

    """
    return [{'namespace': wheel, 'name': NODE_NAME, 'executable': EXECUTABLE,
             'params_files': [params_file], 'remappings': []} for wheel in wheels]


def process_settings(params_file, wheels=WHEELS, mode=DEFAULT_MODE):
    """
    Return one plain dict per process the launch starts in ``mode``.

    Keys: ``label`` (a name for logs), ``executable``, ``arguments`` (before ``--ros-args``),
    ``name`` and ``namespace`` (None in ``one_process``: a global ``__ns`` remap would apply
    to every wheel in the process), ``params_files``, ``remappings``, ``wheels`` (the wheel
    namespaces it hosts).

    Raises
    ------
    ValueError
        For a mode not in ``MODES``.

    """
    if mode == 'per_wheel':
        return [dict(settings, label=settings['namespace'], arguments=[],
                     wheels=(settings['namespace'],))
                for settings in wheel_node_settings(params_file, wheels)]
    if mode == 'one_process':
        return [{'label': 'wheels', 'executable': MULTI_EXECUTABLE, 'name': None,
                 'namespace': None, 'arguments': ['--wheels', ','.join(wheels)],
                 'params_files': [params_file], 'remappings': [], 'wheels': tuple(wheels)}]
    raise ValueError(f'mode must be one of {", ".join(MODES)}; got {mode!r}')


def ros_arguments(settings):
    """Return the ``--ros-args`` a launch_ros Node passes for one settings entry."""
    args = ['--ros-args']
    if settings.get('name'):
        args += ['-r', f'__node:={settings["name"]}']
    if settings.get('namespace'):
        args += ['-r', f'__ns:=/{settings["namespace"]}']
    for path in settings['params_files']:
        args += ['--params-file', str(path)]
    for source, target in settings['remappings']:
        args += ['-r', f'{source}:={target}']
    return args


def command_arguments(settings):
    """Return everything after the executable for one ``process_settings`` entry."""
    return list(settings.get('arguments', [])) + ros_arguments(settings)


def _nodes(context, params_file, mode):
    """OpaqueFunction body: the launch_ros Node actions of ``process_settings``."""
    from launch_ros.actions import Node

    return [Node(package=PACKAGE, executable=s['executable'], name=s['name'],
                 namespace=s['namespace'], arguments=s['arguments'],
                 parameters=s['params_files'], remappings=s['remappings'],
                 output='screen', emulate_tty=True)
            for s in process_settings(params_file.perform(context),
                                      mode=mode.perform(context))]


def generate_launch_description():
    """Declare ``params_file`` (default: the installed config/params.yaml) and ``mode``."""
    from launch import LaunchDescription
    from launch.actions import DeclareLaunchArgument, OpaqueFunction
    from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
    from launch_ros.substitutions import FindPackageShare

    params_file = LaunchConfiguration('params_file')
    mode = LaunchConfiguration('mode')
    return LaunchDescription([
        DeclareLaunchArgument(
            'params_file',
            default_value=PathJoinSubstitution([FindPackageShare(PACKAGE), 'config',
                                                'params.yaml']),
            description='Parameters file for all four wheels (/** and /<wheel>/tire_shell_node).'),
        DeclareLaunchArgument(
            'mode', default_value=DEFAULT_MODE, choices=list(MODES),
            description='one_process: the four wheels in one tire_shell_wheels process on one '
                        'executor; per_wheel: one tire_shell_node process per wheel.'),
        OpaqueFunction(function=_nodes, args=[params_file, mode]),
    ])
