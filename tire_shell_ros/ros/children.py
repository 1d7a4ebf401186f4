"""
Child processes of the demo and the simulator: loopback DDS, one log file each, a clean stop.

Every child gets ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and the caller's environment, so
its ROS_DOMAIN_ID is the caller's (the README's scripts set 42; unset, it is ROS's own 0 for
the children and the caller's own rclpy probes alike), with unbuffered output appended to
``<log_dir>/<name>.log``. ``use_local_graph`` puts the caller on the same loopback graph;
``Child.start`` starts the same command again, as a launch file's ``respawn=True`` does. The
ros layer: the demo (here) and the simulator (above) share it.
"""

import os
import pathlib
import signal
import subprocess

# How long a child gets to exit after SIGINT before it is killed [s].
STOP_TIMEOUT_S = 20.0


def use_local_graph():
    """Put this process on its children's graph: loopback discovery unless told otherwise."""
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')


def child_env():
    """Return the children's environment: loopback DDS, the caller's domain, unbuffered."""
    env = dict(os.environ)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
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
