"""
Ctrl-C at the worst moment (issue 8), made deterministic, for the runner every executable uses.

Every tire_shell executable runs on ``node/runner.py``: SIGINT and SIGTERM only ask to stop (a
``runner.StopRequest``), and the loops look at that request between two callbacks, takes or
publishes. CPython runs a signal's Python handler between two bytecodes, so under load it
lands anywhere, also inside ``BagWriter.write`` or ``_close_chunk``; a handler that raised
``KeyboardInterrupt`` there left a half-updated writer to finish (2 of 25 live SIGINTs broke a
bag). These tests raise a real SIGINT at every line the writer runs (a trace function calls
``signal.raise_signal`` there) under ``runner.stop_on_signals``, stop as the recorder's take
loop does, finish the bag as ``tire_shell_record`` does and read it back with CRC checks;
raise the signal during start-up, before the take loop runs; force a context shutdown between
two executor waits; and check that a stop wakes an executor that nothing else would wake.
"""

import os
import signal
import sys
import threading
import time

from mcap.reader import make_reader
import pytest
import yaml

from tire_shell_ros.bag import BagError, BagReader, BagWriter, writer as writer_module
from tire_shell_ros.bag.cdr import encode_float64
from tire_shell_ros.node import runner
from tire_shell_ros.ros import record

TOPIC = '/ri/wheel_speed'
PRIMED = 40     # messages written before the interrupt window
IN_WINDOW = 20  # messages written while the interrupt may come (chunk closes included)
CHUNK_SIZE = 600  # small, so chunks close inside the window too
# Generous: reached only when a stop does not wake the executor (the failure looked for).
NOT_WOKEN_S = 60.0


def _interrupt_at_line(k):
    """Return a trace function that raises SIGINT at writer line ``k``."""
    seen = [0]

    def local(_frame, event, _arg):
        if event == 'line':
            seen[0] += 1
            if seen[0] == k:
                signal.raise_signal(signal.SIGINT)
        return local

    def tracer(frame, _event, _arg):
        return local if frame.f_code.co_filename == writer_module.__file__ else None
    return tracer, seen


def _record_with_interrupt(bag, k):
    """Write as Recorder.spin does, SIGINT at line ``k``, finish as tire_shell_record does."""
    writer = BagWriter(bag, chunk_size=CHUNK_SIZE)
    writer.add_topic(TOPIC, 'std_msgs/msg/Float64')
    datas = encode_float64(range(PRIMED + IN_WINDOW))
    for i in range(PRIMED):
        writer.write(TOPIC, datas[i], 1_000_000_000 + i * 1_000_000)
    tracer, seen = _interrupt_at_line(k)
    stop = runner.StopRequest()
    with runner.stop_on_signals(stop):
        sys.settrace(tracer)
        try:
            for i in range(PRIMED, PRIMED + IN_WINDOW):
                if stop.is_set():      # Recorder.spin checks between takes
                    break
                writer.write(TOPIC, datas[i], 1_000_000_000 + i * 1_000_000)
                writer.flush_if_due()
        finally:
            sys.settrace(None)
    interrupted = stop.is_set()
    problems = []
    try:
        writer.finish()          # record.finish_bag: it reports BagError, anything else escapes
    except BagError as exc:
        problems.append(f'finish: {exc}')
    except Exception as exc:  # what would be a traceback in main
        problems.append(f'finish raised {type(exc).__name__}: {exc}')
    return interrupted, seen[0], problems


def _check_bag(bag):
    """Return what is wrong with a bag that should be finished and whole (empty: nothing)."""
    problems = []
    meta_path = bag / 'metadata.yaml'
    if not meta_path.is_file():
        return ['no metadata.yaml']
    meta = yaml.safe_load(meta_path.read_text())['rosbag2_bagfile_information']
    try:
        with BagReader(bag) as reader:
            scanned = sum(1 for _ in reader.messages())
            if reader.unfinished:
                problems.append(f'unfinished: {reader.problems()}')
    except BagError as exc:
        return [f'BagReader: {exc}']
    try:
        with open(bag / f'{bag.name}_0.mcap', 'rb') as stream:
            indexed = sum(1 for _ in make_reader(stream, validate_crcs=True).iter_messages())
    except Exception as exc:  # any mcap error is the finding
        return problems + [f'mcap reader: {type(exc).__name__}: {exc}']
    if not scanned == indexed == meta['message_count']:
        problems.append(f'messages: scanned {scanned}, indexed {indexed}, metadata.yaml '
                        f'{meta["message_count"]}')
    return problems


def test_sigint_anywhere_in_a_write_leaves_a_whole_bag(tmp_path):
    """A SIGINT at any line of the writer only asks to stop; the bag stays whole."""
    failures = {}
    k = 0
    while True:
        k += 1
        bag = tmp_path / f'bag_{k}'
        interrupted, lines, problems = _record_with_interrupt(bag, k)
        if not interrupted:
            break               # k is past the last line the window runs
        problems += _check_bag(bag)
        if problems:
            failures[k] = problems
    assert k > 100, f'the window ran only {lines} writer lines'
    assert not failures, (f'{len(failures)} of {k - 1} interrupt points broke the bag, e.g. '
                          + '; '.join(f'line {n}: {p}' for n, p in list(failures.items())[:3]))


def test_the_window_covers_chunk_closes(tmp_path):
    """The window above really reaches _close_chunk and _emit (else it proves little)."""
    reached = set()

    def tracer(frame, event, _arg):
        if frame.f_code.co_filename == writer_module.__file__:
            reached.add(frame.f_code.co_name)
        return None
    writer = BagWriter(tmp_path / 'bag', chunk_size=CHUNK_SIZE)
    writer.add_topic(TOPIC, 'std_msgs/msg/Float64')
    datas = encode_float64(range(PRIMED + IN_WINDOW))
    for i in range(PRIMED):
        writer.write(TOPIC, datas[i], 1_000_000_000 + i * 1_000_000)
    sys.settrace(tracer)
    try:
        for i in range(PRIMED, PRIMED + IN_WINDOW):
            writer.write(TOPIC, datas[i], 1_000_000_000 + i * 1_000_000)
            writer.flush_if_due()
    finally:
        sys.settrace(None)
    writer.finish()
    assert {'write', '_close_chunk', '_emit', 'flush_if_due'} <= reached
    assert _check_bag(tmp_path / 'bag') == []


@pytest.fixture
def restore_signals():
    """Yield the SIGINT/SIGTERM handlers in force; put them back after the test."""
    saved = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    yield saved
    import rclpy
    rclpy.try_shutdown()
    for sig, handler in saved.items():
        signal.signal(sig, handler)


def test_sigint_during_start_up_finishes_the_bag(tmp_path, monkeypatch, restore_signals):
    import rclpy
    real_create_node = rclpy.create_node

    def slow_start(*args, **kwargs):
        # The user presses Ctrl-C while the node is being created (seen live under load).
        signal.raise_signal(signal.SIGINT)
        return real_create_node(*args, **kwargs)
    monkeypatch.setattr(rclpy, 'create_node', slow_start)
    bag = tmp_path / 'started'
    try:
        code = record.main(['tire_shell_record', '-o', str(bag), '/ri/never'])
    except KeyboardInterrupt:
        code = 'KeyboardInterrupt escaped main (a traceback)'
    assert code == 0, code
    assert _check_bag(bag) == []
    # The runner put back the handlers it found.
    assert {sig: signal.getsignal(sig) for sig in restore_signals} == restore_signals


def test_node_main_exits_cleanly_when_the_signal_lands_between_two_waits(
        tmp_path, monkeypatch, restore_signals):
    """
    A context shut down between two executor waits is a shutdown, not a fault.

    Seen live (test_reliability_faults, 1 SIGTERM of 4) when rclpy's own handlers shut the
    context down; the runner no longer installs them, but a shutdown from elsewhere (another
    thread, a launch system's context) takes the same path. Here the race is forced.
    """
    import rclpy
    import rclpy.executors

    from tire_shell_ros.node import tire_shell_node

    implementation = rclpy.executors._rclpy
    real_wait_set = implementation.WaitSet
    calls = [0]

    def wait_set_after_a_signal(*args, **kwargs):
        calls[0] += 1
        if calls[0] == 3:
            # What rclpy's SIGINT/SIGTERM handler does, at the worst moment: the executor has
            # checked the context and is about to build its wait set.
            rclpy.try_shutdown()
        return real_wait_set(*args, **kwargs)
    monkeypatch.setattr(implementation, 'WaitSet', wait_set_after_a_signal)
    bag = tmp_path / 'node_bag'
    try:
        code = tire_shell_node.main(['tire_shell_node', '--ros-args', '-r', '__ns:=/race',
                                     '-p', 'record:=true', '-p', f'record_path:={bag}'])
    except Exception as exc:  # escaping main is the bug: a traceback
        code = f'{type(exc).__name__} escaped main: {exc}'
    finally:
        monkeypatch.undo()
    assert _check_bag(bag) == []
    assert code == 0, code


def _blocked_in_executor_wait(thread_id):
    """Tell whether thread ``thread_id`` waits in an executor with no Python frame above it."""
    frame = sys._current_frames().get(thread_id)
    if frame is None:
        return False
    name = frame.f_code.co_name
    # SingleThreadedExecutor waits in its wait set from _wait_for_ready_callbacks; the
    # EventsExecutor in C++ under runner.spin.
    return name == '_wait_for_ready_callbacks' or (
        name == 'spin' and frame.f_code.co_filename == runner.__file__)


@pytest.mark.parametrize('executor', ['single_threaded', 'events'])
def test_a_signal_wakes_an_executor_nothing_else_wakes(monkeypatch, restore_signals, executor):
    """
    No timer, no message, an hour's backstop: a SIGINT alone ends the spin, exit code 0.

    The signal comes once the main thread is blocked in the executor's wait (in C, where no
    Python handler runs): the runner's watcher thread reads it from the wakeup pipe and wakes
    the executor. If nothing wakes it, a shutdown after NOT_WOKEN_S ends the test, failed.
    """
    import rclpy

    monkeypatch.setattr(runner, 'SIGNAL_CHECK_S', 3600.0)
    main_thread = threading.get_ident()
    failures = []

    def interrupt_when_blocked():
        deadline = time.monotonic() + NOT_WOKEN_S
        while not _blocked_in_executor_wait(main_thread):
            if time.monotonic() > deadline:
                failures.append('the main thread was never seen waiting in the executor')
                rclpy.try_shutdown()
                return
            time.sleep(0.01)
        os.kill(os.getpid(), signal.SIGINT)
        if not finished.wait(NOT_WOKEN_S):
            failures.append('the signal did not wake the executor')
            rclpy.try_shutdown()

    finished = threading.Event()
    sender = threading.Thread(target=interrupt_when_blocked, daemon=True)

    def create(nodes):
        nodes.append(rclpy.create_node('ri_idle'))
        sender.start()

    try:
        code = runner.run_nodes(create, ['ri'], label='ri', executor=executor)
    finally:
        finished.set()
        sender.join()
    assert failures == []
    assert code == 0


def test_start_up_error_is_one_line_and_exit_code_2(capsys, restore_signals):
    import rclpy

    def create(nodes):
        nodes.append(rclpy.create_node('ri_failing'))
        raise runner.StartupError('parameter x: bad')

    code = runner.run_nodes(create, ['ri'], label='ri_label')
    assert code == 2
    assert capsys.readouterr().err.splitlines() == ['ri_label: parameter x: bad']
    assert not rclpy.ok()


def test_split_ros_args_keeps_bare_remaps_for_the_program():
    own, ros = runner.split_ros_args([
        'prog', 'bag', '--remap', '/a:=/b', '--ros-args', '-r', '__ns:=/x', '--', '--loop',
        '--ros-args', '-p', 'use_sim_time:=true'])
    assert own == ['bag', '--remap', '/a:=/b', '--loop']
    assert ros == ['prog', '--ros-args', '-r', '__ns:=/x', '--', '--ros-args', '-p',
                   'use_sim_time:=true']
