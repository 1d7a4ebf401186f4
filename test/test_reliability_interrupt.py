"""
Ctrl-C at the worst moment for ``tire_shell_record`` (issue 8), made deterministic.

``tire_shell_record`` handles SIGINT/SIGTERM with a Python handler (``record._interrupt``).
CPython runs a handler between two bytecodes, so under load it lands anywhere, also inside
``BagWriter.write`` or ``_close_chunk``. It used to raise ``KeyboardInterrupt`` there and left
a half-updated writer to finish (2 of 25 live SIGINTs broke a bag); now it only sets
``record.STOP``, which the take loop checks between takes. These tests call the handler at
every line the writer runs (a trace function calls ``record._interrupt`` there, which is what a
signal arriving at that line does), stop as the take loop does, finish the bag as ``main``
would and read it back with CRC checks; and raise the signal during start-up, before the take
loop runs. The node's bag is not affected: rclpy's own SIGINT/SIGTERM handlers only shut the
context down and ``destroy_node`` finishes the bag (test_reliability_faults.py); when the
shutdown lands between two executor waits rclpy raises ``RCLError`` instead of
``ExternalShutdownException``, which the node's ``main`` now treats as the shutdown it is.
"""

import signal
import sys

from mcap.reader import make_reader
import pytest
import yaml

from tire_shell_ros.bag import BagError, BagReader, BagWriter, writer as writer_module
from tire_shell_ros.bag.cdr import encode_float64
from tire_shell_ros.ros import record

TOPIC = '/ri/wheel_speed'
PRIMED = 40     # messages written before the interrupt window
IN_WINDOW = 20  # messages written while the interrupt may come (chunk closes included)
CHUNK_SIZE = 600  # small, so chunks close inside the window too


def _interrupt_at_line(k):
    """Return a trace function that calls the recorder's signal handler at writer line ``k``."""
    seen = [0]

    def local(frame, event, _arg):
        if event == 'line':
            seen[0] += 1
            if seen[0] == k:
                record._interrupt(signal.SIGINT, frame)
        return local

    def tracer(frame, _event, _arg):
        return local if frame.f_code.co_filename == writer_module.__file__ else None
    return tracer, seen


def _record_with_interrupt(bag, k):
    """Write as Recorder.spin does, interrupt at line ``k``, finish as main does."""
    writer = BagWriter(bag, chunk_size=CHUNK_SIZE)
    writer.add_topic(TOPIC, 'std_msgs/msg/Float64')
    datas = encode_float64(range(PRIMED + IN_WINDOW))
    for i in range(PRIMED):
        writer.write(TOPIC, datas[i], 1_000_000_000 + i * 1_000_000)
    tracer, seen = _interrupt_at_line(k)
    record.STOP.clear()
    sys.settrace(tracer)
    try:
        for i in range(PRIMED, PRIMED + IN_WINDOW):
            if record.STOP.is_set():      # Recorder.spin checks between takes
                break
            writer.write(TOPIC, datas[i], 1_000_000_000 + i * 1_000_000)
            writer.flush_if_due()
    finally:
        sys.settrace(None)
    interrupted = record.STOP.is_set()
    record.STOP.clear()
    problems = []
    try:
        writer.finish()          # main's finally; it reports BagError, anything else escapes
    except BagError as exc:
        problems.append(f'finish: {exc}')
    except Exception as exc:  # noqa: BLE001 - what would be a traceback in main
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
    except Exception as exc:  # noqa: BLE001 - any mcap error is the finding
        return problems + [f'mcap reader: {type(exc).__name__}: {exc}']
    if not scanned == indexed == meta['message_count']:
        problems.append(f'messages: scanned {scanned}, indexed {indexed}, metadata.yaml '
                        f'{meta["message_count"]}')
    return problems


def test_sigint_anywhere_in_a_write_leaves_a_whole_bag(tmp_path):
    """The handler only sets record.STOP, at any line of the writer; the bag stays whole."""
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
    saved = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    yield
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
    assert code in (0, 130), code
    assert _check_bag(bag) == []


def test_node_main_exits_cleanly_when_the_signal_lands_between_two_waits(
        tmp_path, monkeypatch, restore_signals):
    """Seen live (test_reliability_faults, 1 SIGTERM of 4); here the race is forced."""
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
    except Exception as exc:  # noqa: BLE001 - escaping main is the bug: a traceback
        code = f'{type(exc).__name__} escaped main: {exc}'
    finally:
        monkeypatch.undo()
    assert _check_bag(bag) == []
    assert code == 0, code
