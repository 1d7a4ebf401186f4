"""
The process runner every executable uses: rclpy start-up, signals, executor, spin, clean-up.

One place decides how a tire_shell process starts and stops:

- ``rclpy.init`` without rclpy's signal handlers; SIGINT and SIGTERM complete a future instead
  (``stop_on_signals``), so a stop lands between two callbacks, never inside one, and the
  nodes (and their bags) are finished before rclpy shuts down;
- a start-up problem the user can fix (``StartupError``, or the caller's own exception types)
  is one line on stderr and exit code 2, no traceback;
- the executor is named by the caller, or by the first node's ``executor`` parameter;
- the cyclic garbage collector is settled once start-up is done.
"""

import gc
import signal
import sys

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future

# How long the executor may wait before Python looks at a pending signal again [s].
SIGNAL_CHECK_S = 0.5


class StartupError(Exception):
    """A start-up problem the user can fix (bad parameter, unusable table): no traceback."""


def make_executor(name):
    """Return the executor ``name`` ('single_threaded' or 'events') for the default context."""
    if name == 'events':
        from rclpy.experimental import EventsExecutor
        return EventsExecutor()
    return SingleThreadedExecutor()


def spin(executor, stopped):
    """
    Spin until ``stopped`` is done (see ``stop_on_signals``) or the context shuts down.

    ``EventsExecutor.spin()`` in rclpy 7.1.6 never runs a callback here and ignores SIGINT.
    ``spin_until_future_complete`` works, and keeps the dispatch loop in C++ (a ``spin_once``
    loop returns to Python for every message: a quarter more CPU per message). The timeout
    brings the main thread back to Python at least every ``SIGNAL_CHECK_S``, where a pending
    signal's handler runs even when no message comes.
    """
    context = rclpy.get_default_context()   # make_executor's
    events = not isinstance(executor, SingleThreadedExecutor)
    while rclpy.ok(context=context) and not stopped.done():
        if events:
            executor.spin_until_future_complete(stopped, timeout_sec=SIGNAL_CHECK_S)
        else:
            executor.spin_once(timeout_sec=SIGNAL_CHECK_S)


def stop_on_signals(stopped):
    """
    Make SIGINT and SIGTERM complete ``stopped``, so that spinning ends between callbacks.

    rclpy's own handlers shut the context down from their signal thread, or (SIGINT) raise
    KeyboardInterrupt wherever the main thread is: in the middle of a callback that has
    recorded a wrench but not yet its tire_state. This handler raises nothing; the callback in
    progress runs to its end, then the spin loop returns and the nodes (and their bags) are
    finished before rclpy shuts down. Returns the previous handlers.
    """
    def on_signal(_signum, _frame):
        if not stopped.done():
            stopped.set_result(True)

    return {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}


def settle_garbage_collector():
    """
    Keep the cyclic garbage collector out of the 1 kHz path once start-up is done.

    Everything built so far (modules, the table, the nodes) is moved to the permanent
    generation, so no collection walks it again; the hot path allocates no reference cycles,
    so collections after this are rare and short.
    """
    gc.collect()
    gc.freeze()


def _executor_name(nodes):
    """Return the first node's ``executor_name``; warn on each node that asks for another."""
    name = nodes[0].executor_name
    for node in nodes[1:]:
        if node.executor_name != name:
            node.get_logger().warning(
                f'executor {node.executor_name!r} ignored: this process spins all its '
                f"nodes with the first one's ({name!r})")
    return name


def run_nodes(create, args=None, *, label, executor=None, startup_errors=()):
    """
    Initialize rclpy, create the nodes, spin them on one executor until stopped, clean up.

    Parameters
    ----------
    create : callable
        ``create(nodes)`` appends each node to the list ``nodes`` as it is created (so the ones
        made before a failure are destroyed too).
    args : list of str, optional
        Command line for ``rclpy.init`` (``--ros-args`` welcome).
    label : str
        Program name, the prefix of the one-line start-up errors.
    executor : str, optional
        ``'single_threaded'`` or ``'events'``; None: the first node's ``executor_name`` (the
        tire node's ``executor`` parameter), which every other node of the process shares.
    startup_errors : tuple of exception types
        Raised by ``create`` for a problem the user can fix, like ``StartupError``: printed as
        one line after ``label``, exit code 2.

    Returns
    -------
    int
        0, or 2 after a start-up error (printed as one line, no traceback).

    """
    try:
        # Signals are handled by stop_on_signals, not by rclpy: a stop never cuts a callback in
        # half, and one during start-up lets the nodes finish starting, then stops them.
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except Exception as exc:  # noqa: BLE001 - rcl's RCLError: e.g. a params file YAML error
        print(f'{label}: cannot start: {exc}', file=sys.stderr)
        return 2
    nodes = []
    code = 0
    stopped = Future()
    previous = stop_on_signals(stopped)
    try:
        create(nodes)
        spinner = make_executor(executor or _executor_name(nodes))
        for node in nodes:
            spinner.add_node(node)
        settle_garbage_collector()
        spin(spinner, stopped)
    except ExternalShutdownException:
        pass
    except _rclpy.RCLError:
        # A context shut down from elsewhere between two executor waits surfaces as "failed to
        # initialize wait set" (ros2/rclpy#398): that is the shutdown, not a fault.
        if rclpy.ok():
            raise
    except (StartupError, *startup_errors) as exc:
        print(f'{label}: {exc}', file=sys.stderr)
        code = 2
    finally:
        for node in reversed(nodes):
            node.destroy_node()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        rclpy.try_shutdown()
    return code
