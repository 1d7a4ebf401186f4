"""
Start ``tire_shell_node`` in child processes and talk to it with real rclpy from this one.

Used by test/test_node*.py and bench/bench_node.py. Every child gets loopback-only DDS and this
process's ROS_DOMAIN_ID. ``launch_wheels`` starts the four wheels the way
launch/tire_shell.launch.py does (its ``wheel_node_settings`` and ``ros_arguments``), because
the ``launch`` package itself is not installable here.
"""

import os
import pathlib
import signal
import subprocess
import tempfile
import time

from rcl_interfaces.srv import SetParameters
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
import yaml

from tire_shell_ros import paths

LAUNCH_FILE = 'tire_shell.launch.py'


def ros_env(extra=None):
    """Return a child environment: loopback DDS, this process's ROS_DOMAIN_ID (42 if unset)."""
    env = dict(os.environ)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['ROS_DOMAIN_ID'] = os.environ.get('ROS_DOMAIN_ID', '42')
    env['PYTHONUNBUFFERED'] = '1'
    env.update(extra or {})
    return env


def node_script(name='tire_shell_node'):
    """Return the installed console script ``name`` (``paths.console_script``)."""
    return paths.console_script(name)


def write_params_file(directory, params, node='/**'):
    """Write ``{node: {ros__parameters: params}}`` as YAML in ``directory``; return its path."""
    path = pathlib.Path(directory) / f'params_{len(list(pathlib.Path(directory).iterdir()))}.yaml'
    path.write_text(yaml.safe_dump({node: {'ros__parameters': dict(params)}}))
    return path


class NodeProcess:
    """
    One ``tire_shell_node`` child process.

    Parameters
    ----------
    ros_args : list of str
        Everything after ``--ros-args``.
    log_path : path-like
        Where stdout and stderr go.
    env : dict, optional
        Extra environment variables.
    preexec_fn : callable, optional
        Run in the child before exec (e.g. resource limits).
    executable : str
        Console script to run (``tire_shell_wheels`` for several wheels in one process).
    arguments : list of str
        Its arguments before ``--ros-args``.

    """

    def __init__(self, ros_args, log_path, env=None, preexec_fn=None, cwd=None,
                 executable='tire_shell_node', arguments=()):
        self.log_path = pathlib.Path(log_path)
        self._log = open(self.log_path, 'wb')
        self.command = [node_script(executable), *arguments, '--ros-args', *ros_args]
        self.process = subprocess.Popen(self.command, stdout=self._log, stderr=subprocess.STDOUT,
                                        env=ros_env(env), preexec_fn=preexec_fn, cwd=cwd)

    @property
    def pid(self):
        """The child's process id."""
        return self.process.pid

    def poll(self):
        """Return the exit code, or None while it runs."""
        return self.process.poll()

    def wait(self, timeout=30.0):
        """Wait for the child to exit; return its exit code."""
        code = self.process.wait(timeout=timeout)
        self._log.close()
        return code

    def stop(self, sig=signal.SIGINT, timeout=20.0):
        """Send ``sig`` (SIGINT: as Ctrl-C), wait, SIGKILL if it hangs; return the exit code."""
        if self.process.poll() is None:
            self.process.send_signal(sig)
            try:
                self.process.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait(timeout=10.0)
        self._log.close()
        return self.process.returncode

    def output(self):
        """Return what the child printed so far."""
        if not self._log.closed:
            self._log.flush()
        return self.log_path.read_text(errors='replace')


def start_node(log_dir, namespace=None, params=None, params_files=(), remaps=(), extra=(),
               env=None, preexec_fn=None, cwd=None):
    """Start one node: ``params`` (dict) go through a YAML file so their types are kept."""
    args = []
    if namespace:
        args += ['-r', f'__ns:={namespace}']
    for source, target in remaps:
        args += ['-r', f'{source}:={target}']
    for path in params_files:
        args += ['--params-file', str(path)]
    if params:
        args += ['--params-file', str(write_params_file(log_dir, params))]
    args += list(extra)
    label = (namespace or 'root').strip('/').replace('/', '_') or 'root'
    log = pathlib.Path(log_dir) / f'node_{label}_{time.monotonic_ns()}.log'
    return NodeProcess(args, log, env=env, preexec_fn=preexec_fn, cwd=cwd)


def launch_file_path():
    """Return the installed launch/tire_shell.launch.py."""
    return paths.share_dir() / 'launch' / LAUNCH_FILE


def load_launch_module():
    """Import the installed launch file as a module (``paths.load_launch_module``)."""
    return paths.load_launch_module()


def launch_wheels(params_file, log_dir, extra_params=None, env=None, wheels=None):
    """
    Start the launch file's four wheels, one process each; return {wheel: NodeProcess}.

    The launch file's ``mode:=per_wheel``. ``extra_params`` (dict) are appended as one more
    ``/**`` params file, as a launch ``parameters=[params_file, {...}]`` would. ``wheels``
    picks a subset of the launch file's.
    """
    return launch_processes(params_file, log_dir, 'per_wheel', extra_params, env, wheels)


def launch_processes(params_file, log_dir, mode=None, extra_params=None, env=None, wheels=None):
    """
    Start the launch file's wheels in its ``mode``; return {process label: NodeProcess}.

    ``mode`` is ``per_wheel`` (labels: the wheels) or ``one_process`` (one label,
    ``wheels``, for the ``tire_shell_wheels`` process); None: the launch file's default.
    Each process gets ``settings['wheels']`` as attribute ``wheels``.
    """
    module = load_launch_module()
    extra_file = write_params_file(log_dir, extra_params) if extra_params else None
    processes = {}
    for settings in module.process_settings(str(params_file), wheels or module.WHEELS,
                                            mode or module.DEFAULT_MODE):
        args = module.ros_arguments(settings)
        if extra_file is not None:
            args += ['--params-file', str(extra_file)]
        log = pathlib.Path(log_dir) / f'wheel_{settings["label"]}.log'
        process = NodeProcess(args[1:], log, env=env, executable=settings['executable'],
                              arguments=settings['arguments'])
        process.wheels = settings['wheels']
        processes[settings['label']] = process
    return processes


class Peer:
    """
    The test side: an rclpy node in its own context, with publishers, collectors and helpers.

    Parameters
    ----------
    name : str
        Node name.
    args : list of str, optional
        ROS arguments for the context (e.g. ``['--ros-args', '-p', 'use_sim_time:=true']``).

    """

    def __init__(self, name='tire_shell_test_peer', args=None):
        self.context = rclpy.Context()
        rclpy.init(context=self.context, args=args)
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.received = {}
        self._subs = {}
        self._pubs = {}

    def close(self):
        """Destroy the node and shut the context down."""
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)

    def publisher(self, msg_type, topic, qos=10):
        """Return (and cache) a publisher on ``topic``."""
        key = (topic, msg_type)
        if key not in self._pubs:
            self._pubs[key] = self.node.create_publisher(msg_type, topic, qos)
        return self._pubs[key]

    def collect(self, msg_type, topic, qos=10):
        """Subscribe to ``topic``; messages go to ``self.received[topic]`` (a list)."""
        if topic not in self._subs:
            self.received[topic] = []
            self._subs[topic] = self.node.create_subscription(
                msg_type, topic, self.received[topic].append, qos)
        return self.received[topic]

    def spin_for(self, seconds):
        """Process callbacks for ``seconds``."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=min(0.05, max(0.0, end - time.monotonic())))

    def spin_until(self, predicate, timeout=15.0):
        """Process callbacks until ``predicate()`` is true; return whether it became true."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if predicate():
                return True
            self.executor.spin_once(timeout_sec=0.05)
        return bool(predicate())

    def publish_until(self, sends, predicate, timeout=20.0, interval=0.25):
        """
        Call every ``(publisher, msg)`` of ``sends`` each ``interval`` until ``predicate()``.

        Discovery is asymmetric: this side may see a subscriber before the other side has
        matched this publisher, so a single early message can be lost. Repeating until the
        effect is seen makes the tests deterministic without guessing a delay.
        """
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            for publisher, msg in sends:
                publisher.publish(msg)
                self.spin_for(0.02)
            if self.spin_until(predicate, interval):
                return True
        return bool(predicate())

    def wait_for_graph(self, publishers=(), topics=(), timeout=20.0):
        """Wait until each publisher has a subscriber and each collected topic a publisher."""
        def ready():
            return (all(p.get_subscription_count() > 0 for p in publishers)
                    and all(self.node.count_publishers(t) > 0 for t in topics))
        return self.spin_until(ready, timeout)

    def set_parameters(self, node_name, values, timeout=15.0):
        """
        Set parameters on ``node_name`` (full name) with rclpy's SetParameters client.

        Returns the list of ``SetParametersResult`` (one per parameter, in order).
        """
        client = self.node.create_client(SetParameters, f'{node_name}/set_parameters')
        try:
            if not client.wait_for_service(timeout_sec=timeout):
                raise TimeoutError(f'{node_name}/set_parameters is not available')
            request = SetParameters.Request(parameters=[
                Parameter(name, value=value).to_parameter_msg() for name, value in values.items()])
            future = client.call_async(request)
            self.spin_until(future.done, timeout)
            if not future.done():
                raise TimeoutError(f'{node_name}/set_parameters did not answer')
            return future.result().results
        finally:
            self.node.destroy_client(client)


def diagnostic_statuses(arrays, node_name):
    """Return the DiagnosticStatus entries of ``node_name`` (full name) in received arrays."""
    return [status for array in arrays for status in array.status
            if status.name.endswith(node_name)]


def status_level(status):
    """Return a DiagnosticStatus level as an int (rclpy gives one byte)."""
    level = status.level
    return level[0] if isinstance(level, (bytes, bytearray)) else int(level)


def temp_dir(prefix='tire_shell_node_'):
    """Return a new temporary directory path."""
    return pathlib.Path(tempfile.mkdtemp(prefix=prefix))


def status_stamp_ns(arrays, status):
    """Return the header stamp [ns] of the received array that holds ``status``, or None."""
    for array in arrays:
        if any(entry is status for entry in array.status):
            return array.header.stamp.sec * 1_000_000_000 + array.header.stamp.nanosec
    return None
