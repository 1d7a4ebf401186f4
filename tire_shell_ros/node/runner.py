"""
The process runner every executable uses: rclpy start-up, signals, executor, spin, clean-up.

One place decides how a tire_shell process starts and stops:

- SIGINT and SIGTERM ask the process to stop (a ``StopRequest``); nothing is raised into the
  code that runs, so a stop lands between two callbacks (or two takes, or two publishes) and
  the nodes and their bags are finished before rclpy shuts down. rclpy is started without
  its own signal handlers, which would raise KeyboardInterrupt in the middle of a callback;
- a start-up problem the user can fix (``StartupError``, or the caller's own exception types)
  is one line on stderr and exit code 2, no traceback;
- the executor is named by the caller, or by the first node's ``executor`` parameter;
- the cyclic garbage collector is settled once start-up is done.

``run_nodes`` is the whole life of a process of nodes (``tire_shell_node``,
``tire_shell_wheels``, ``tire_shell_monitor``); ``run`` is the same around a loop of the
caller's own (``tire_shell_record`` takes messages from a wait set, ``tire_shell_play``
publishes on a schedule).
"""

import contextlib
import gc
import os
import signal
import sys
import threading

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future

# The longest an executor waits before the spin loop looks at the stop request again [s]; a
# backstop only: a stop request wakes the executor at once.
SIGNAL_CHECK_S = 0.5
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
_END_WATCH = b'\0'   # no signal has number 0: tells the signal watcher to end


class StartupError(Exception):
    """A start-up problem the user can fix (bad parameter, unusable table): no traceback."""


class StopRequest:
    """
    Whether the process was asked to stop, and ways to notice it without polling.

    ``set()`` (from any thread, or the signal watcher of ``stop_on_signals``) completes
    ``future`` (what the events executor spins until), wakes whatever waits in ``wait`` and
    calls each function given to ``add_waker`` (the trigger of a guard condition that the
    single-threaded executor, or record's wait set, waits on). ``is_set()`` is true from the
    moment a signal's Python handler has run, before the watcher thread gets to it.
    """

    def __init__(self):
        self.future = Future()
        self._event = threading.Event()
        self._signalled = False
        self._lock = threading.Lock()
        self._wakers = []

    def set(self):
        """Ask to stop (idempotent, thread-safe; a signal handler calls ``note_signal``)."""
        with self._lock:
            if self._event.is_set():
                return
            self._event.set()
            wakers = list(self._wakers)
        self.future.set_result(True)
        for wake in wakers:
            wake()

    def note_signal(self, _signum=None, _frame=None):
        """Note a stop signal (the Python signal handler: one store, no lock, nothing raised)."""
        self._signalled = True

    def is_set(self):
        """Return True once a stop was asked for."""
        return self._signalled or self._event.is_set()

    def wait(self, timeout_s):
        """Wait up to ``timeout_s`` [s] for a stop; return True if one was asked for."""
        return self._event.wait(timeout_s) or self._signalled

    def add_waker(self, wake):
        """Call ``wake()`` when a stop is asked for (at once if it already was)."""
        with self._lock:
            if not self._event.is_set():
                self._wakers.append(wake)
                return
        wake()

    def remove_waker(self, wake):
        """Stop calling ``wake`` (before what it wakes goes away)."""
        with self._lock:
            if wake in self._wakers:
                self._wakers.remove(wake)


@contextlib.contextmanager
def stop_on_signals(stop):
    """
    Make SIGINT and SIGTERM set ``stop`` while the block runs; restore the handlers after.

    CPython runs a signal's Python handler in the main thread between two bytecodes: inside a
    callback, or inside ``BagWriter.write``. The handler here only notes the signal. The C-level
    handler also writes the signal's number into a pipe (``signal.set_wakeup_fd``) that a
    watcher thread reads, and that thread calls ``stop.set()``. Completing the future takes the
    future's lock, which the main thread may hold just when a handler runs (a handler that
    completed it could deadlock); and the thread wakes an executor blocked in C, where no
    Python handler runs until it returns. Must be entered in the main thread.
    """
    read_fd, write_fd = os.pipe()
    os.set_blocking(write_fd, False)
    watcher = threading.Thread(target=_watch_signals, args=(read_fd, stop),
                               name='stop_on_signals', daemon=True)
    previous = {sig: signal.signal(sig, stop.note_signal) for sig in STOP_SIGNALS}
    previous_fd = signal.set_wakeup_fd(write_fd, warn_on_full_buffer=False)
    watcher.start()
    try:
        yield stop
    finally:
        signal.set_wakeup_fd(previous_fd)
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        os.write(write_fd, _END_WATCH)
        watcher.join()
        os.close(read_fd)
        os.close(write_fd)


def _watch_signals(read_fd, stop):
    """Read signal numbers from the wakeup pipe; a stop signal sets ``stop``; 0 ends."""
    wanted = {int(sig) for sig in STOP_SIGNALS}
    while True:
        numbers = os.read(read_fd, 64)
        if any(number in wanted for number in numbers):
            stop.set()
        if _END_WATCH[0] in numbers or not numbers:
            return


def split_ros_args(argv):
    """
    Split a command line into the program's own arguments and rclpy's.

    Parameters
    ----------
    argv : list of str
        The whole command line, program name first.

    Returns
    -------
    own : list of str
        ``argv[1:]`` without the ``--ros-args ... [--]`` blocks: what argparse parses. Unlike
        rclpy's ``remove_ros_args`` it keeps bare ``OLD:=NEW`` tokens (the deprecated remap
        syntax), which are the values of ``tire_shell_play --remap OLD:=NEW``.
    ros : list of str
        ``argv[0]`` and those blocks, markers included: what ``rclpy.init`` reads.

    """
    argv = list(argv)
    own, ros = [], argv[:1]
    inside = False
    for token in argv[1:]:
        if token == '--ros-args':
            inside = True
        elif inside and token == '--':
            inside = False
        elif not inside:
            own.append(token)
            continue
        ros.append(token)
    return own, ros


def make_executor(name):
    """Return the executor ``name`` ('single_threaded' or 'events') for the default context."""
    if name == 'events':
        from rclpy.experimental import EventsExecutor
        return EventsExecutor()
    return SingleThreadedExecutor()


def spin(executor, stop):
    """
    Spin until ``stop`` is set or the context shuts down.

    ``EventsExecutor.spin()`` in rclpy 7.1.6 never runs a callback here and ignores SIGINT.
    ``spin_until_future_complete`` works, and keeps the dispatch loop in C++ (a ``spin_once``
    loop returns to Python for every message: a quarter more CPU per message); completing
    ``stop.future`` ends it. The single-threaded executor's ``spin_once``, woken with no work,
    waits again (and its ``spin_once_until_future_complete`` adds a done callback to the
    future at every call, one per message), so a stop triggers a guard condition of the first
    node instead: its callback is work, and ``spin_once`` returns. The timeout is a backstop.
    """
    context = rclpy.get_default_context()   # make_executor's
    if not isinstance(executor, SingleThreadedExecutor):
        while rclpy.ok(context=context) and not stop.is_set():
            executor.spin_until_future_complete(stop.future, timeout_sec=SIGNAL_CHECK_S)
        return
    node = executor.get_nodes()[0]
    guard = node.create_guard_condition(_no_work)
    stop.add_waker(guard.trigger)
    try:
        while rclpy.ok(context=context) and not stop.is_set():
            executor.spin_once(timeout_sec=SIGNAL_CHECK_S)
    finally:
        stop.remove_waker(guard.trigger)
        node.destroy_guard_condition(guard)


def _no_work():
    """Guard condition callback: being called is the point (``spin_once`` returns)."""


def settle_garbage_collector():
    """
    Keep the cyclic garbage collector out of the 1 kHz path once start-up is done.

    Everything built so far (modules, the table, the nodes) is moved to the permanent
    generation, so no collection walks it again; the hot path allocates no reference cycles,
    so collections after this are rare and short.
    """
    gc.collect()
    gc.freeze()


def run(main, args=None, *, label, startup_errors=()):
    """
    Run ``main(stop)`` as a ROS process: rclpy started, signals handled, shut down after.

    Parameters
    ----------
    main : callable
        ``main(stop)`` does the process's work until ``stop`` (a ``StopRequest``) is set, and
        cleans up what it made (nodes, bags) before it returns; it returns the exit code
        (None: 0). A signal during start-up lets it finish starting; it sees ``stop`` set then.
    args : list of str, optional
        Command line for ``rclpy.init`` (``--ros-args`` welcome; see ``split_ros_args``).
    label : str
        The prefix of the one-line start-up errors (e.g. ``'tire_shell_play: error'``).
    startup_errors : tuple of exception types
        Raised by ``main`` for a problem the user can fix, like ``StartupError`` (always one):
        printed as one line after ``label``, exit code 2.

    Returns
    -------
    int
        ``main``'s exit code, or 2 after a start-up error (one line on stderr, no traceback).

    """
    stop = StopRequest()
    with stop_on_signals(stop):
        try:
            rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
        except Exception as exc:  # rcl's RCLError: e.g. a params file YAML error
            print(f'{label}: cannot start: {exc}', file=sys.stderr)
            return 2
        try:
            return main(stop) or 0
        except ExternalShutdownException:
            return 0
        except _rclpy.RCLError:
            # A context shut down from elsewhere between two executor waits surfaces as "failed
            # to initialize wait set" (ros2/rclpy#398): that is the shutdown, not a fault.
            if rclpy.ok():
                raise
            return 0
        except (StartupError, *startup_errors) as exc:
            print(f'{label}: {exc}', file=sys.stderr)
            return 2
        finally:
            rclpy.try_shutdown()


def _executor_name(nodes):
    """Return the first node's ``executor_name``; warn on each node that asks for another."""
    name = nodes[0].executor_name
    for node in nodes[1:]:
        if node.executor_name != name:
            node.get_logger().warning(
                f'executor {node.executor_name!r} ignored: this process spins all its '
                f"nodes with the first one's ({name!r})")
    return name


def spin_nodes(nodes, stop, executor=None):
    """
    Spin ``nodes`` on one executor until ``stop`` is set or the context shuts down.

    Parameters
    ----------
    nodes : list of rclpy.node.Node
        Every node of the process.
    stop : StopRequest
        ``run``'s.
    executor : str, optional
        ``'single_threaded'`` or ``'events'``; None: the first node's ``executor_name`` (the
        tire node's ``executor`` parameter), which every other node of the process shares.

    """
    spinner = make_executor(executor or _executor_name(nodes))
    for node in nodes:
        spinner.add_node(node)
    settle_garbage_collector()
    spin(spinner, stop)


def run_nodes(create, args=None, *, label, executor=None, startup_errors=()):
    """
    Run a process of nodes: start rclpy, create them, spin them until stopped, destroy them.

    Parameters
    ----------
    create : callable
        ``create(nodes)`` appends each node to the list ``nodes`` as it is created (so the ones
        made before a failure are destroyed too).
    args, label, startup_errors
        As for ``run``.
    executor : str, optional
        As for ``spin_nodes``.

    Returns
    -------
    int
        0, or 2 after a start-up error (one line on stderr, no traceback).

    """
    def main(stop):
        nodes = []
        try:
            create(nodes)
            spin_nodes(nodes, stop, executor)
        finally:
            for node in reversed(nodes):
                node.destroy_node()

    return run(main, args, label=label, startup_errors=startup_errors)
