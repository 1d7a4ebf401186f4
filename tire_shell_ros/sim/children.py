"""
The simulator's child processes: the wheels (as the launch file starts them) and the recorder.

The wheels run as ``launch/tire_shell.launch.py`` runs them in its default mode (its
``process_settings``: one ``tire_shell_wheels`` process for all wheels), with the package's
parameters file and one more file of the simulator's own settings on top: simulated time,
the JointState wheel speed on ``/joint_states``, the vehicle's tire and joint names, and the
vertical input of the coupling. The recorder is ``tire_shell_record --all``.
Every child gets loopback-only DDS and the caller's ROS_DOMAIN_ID; its output goes to a log
file. A wheels process that exits is started again with the same command (``Child.start``),
as a launch file's ``respawn=True`` does.
"""

import os
import pathlib
import signal
import subprocess

import yaml

from tire_shell_ros import paths

# How long a child gets to exit after SIGINT before it is killed [s].
STOP_TIMEOUT_S = 20.0


def child_env():
    """Return the children's environment: loopback DDS, the caller's domain, unbuffered."""
    env = dict(os.environ)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env.setdefault('ROS_DOMAIN_ID', '0')
    env['PYTHONUNBUFFERED'] = '1'
    return env


class Child:
    """
    One child process whose output goes to ``<log_dir>/<name>.log`` (appended on a respawn).

    Parameters
    ----------
    name : str
        Label (log file name).
    command : list of str
        Executable and arguments.
    log_dir : path-like
        Folder of the log.

    """

    def __init__(self, name, command, log_dir):
        self.name = name
        self.command = list(command)
        self.log_path = pathlib.Path(log_dir) / f'{name}.log'
        self.starts = 0
        self.process = None
        self.start()

    def start(self):
        """Start (or start again) the command."""
        with open(self.log_path, 'ab') as log:
            self.process = subprocess.Popen(self.command, stdout=log, stderr=subprocess.STDOUT,
                                            env=child_env())
        self.starts += 1

    @property
    def pid(self):
        """The running process' id."""
        return self.process.pid

    def poll(self):
        """Return the exit code, or None while it runs."""
        return self.process.poll()

    def stop(self, timeout_s=STOP_TIMEOUT_S):
        """SIGINT (bags are finished on the way out), SIGKILL after ``timeout_s``; exit code."""
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGINT)
            try:
                self.process.wait(timeout_s)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait(5.0)
        return self.process.returncode

    def tail(self, lines=6):
        """Return the last lines of the log."""
        try:
            text = self.log_path.read_text(errors='replace').splitlines()
        except OSError:
            return ''
        return '\n'.join(text[-lines:])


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
