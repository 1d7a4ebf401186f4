"""
``tire-shell sim`` with the real engine and the real nodes, each run in child processes.

The wheels run as the launch file's default runs them (one ``tire_shell_wheels`` process), the
simulator in lockstep with them on /clock. What the runs must show: the settled car's wheel
loads are its weight's shares and its deflections the table inverse's; a coast-down's
deceleration is the tires' drag over the mass and its speed follows the table's drag alone; a
wheels process killed mid-run is waited for (WARN, missed wrenches), started again and taken
up; the recorded bag reads back in rosbags. Short runs at 500 Hz: what these check does not
depend on the rate (the bench measures 1 kHz).
"""

import json
import pathlib
import signal
import subprocess
import time

import numpy as np
import psutil
import pytest
from rosbags.rosbag2 import Reader
from rosbags.typesys import get_typestore, Stores

from tire_shell_ros.bag import BagReader
from tire_shell_ros.node.parameters import SPEC_BY_NAME
from tire_shell_ros.table import default_table

G = 9.80665
RATE = '500'
WHEELS = ('fl', 'fr', 'rl', 'rr')


@pytest.fixture(scope='module')
def table():
    return default_table('bias_ply_7.50x14', 'viscous')


def sim_command(venv_bin, *args):
    return [str(venv_bin / 'tire-shell'), 'sim', '--rate', RATE, '--json', *args]


def run_sim(venv_bin, ros_env, *args, timeout=240):
    """Run ``tire-shell sim ... --json``; return (summary, stderr)."""
    done = subprocess.run(sim_command(venv_bin, *args), capture_output=True, text=True,
                          env=ros_env, timeout=timeout)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    return json.loads(done.stdout), done.stderr


def read_trace(path):
    data = np.genfromtxt(path, delimiter=',', names=True)
    assert data.size > 10
    return data


def shares(summary, drag_N=0.0):
    """
    Return the wheel loads [N] that carry the weight: moments about the centre of mass.

    ``drag_N``, the tires' total drag, acts at the wheel centres, below the centre of mass:
    decelerating, it moves load from the rear wheels to the front ones.
    """
    com_x, _com_y, com_z = summary['centre_of_mass_m']
    front_x, _y, front_z = summary['wheel_centres_m']['fl']
    rear_x, _y, rear_z = summary['wheel_centres_m']['rl']
    weight = summary['vehicle_mass_kg'] * G
    transfer = drag_N * (com_z - (front_z + rear_z) / 2)
    front = (weight * (com_x - rear_x) + transfer) / (front_x - rear_x) / 2
    rear = (weight * (front_x - com_x) - transfer) / (front_x - rear_x) / 2
    return {'fl': front, 'fr': front, 'rl': rear, 'rr': rear}


def test_settle_carries_the_weight_in_its_shares_and_records_a_bag(
        venv_bin, ros_env, tmp_path, table):
    bag = tmp_path / 'settle'
    summary, stderr = run_sim(venv_bin, ros_env, '--scenario', 'settle', '--duration', '4',
                              '--record', str(bag), '--audit')
    assert summary['steps'] == 2000 and summary['sim_time_s'] == pytest.approx(4.0)
    assert summary['missed_wrenches'] == 0, stderr
    assert summary['vehicle_mass_kg'] == pytest.approx(1550.0)
    # Every answer is the table at its own step's inputs, or (a one-step lag of the vertical
    # input, DDS not ordering two topics) at the step before's; the count is reported.
    audit = summary['audit']
    assert audit['checked'] == 4 * 2000 and audit['unexplained'] == 0, audit
    expected = shares(summary)
    assert sum(expected.values()) == pytest.approx(summary['weight_N'])
    for wheel in WHEELS:
        result = summary['wheels'][wheel]
        assert result['load_N'] == pytest.approx(expected[wheel], rel=0.005), (wheel, result)
        # The deflection the car settled at is the table inverse's of the load it carries,
        # and of its share of the weight.
        inverse = table.deflection_for_load(result['load_N'], result['omega_rad_s'])
        assert result['deflection_m'] == pytest.approx(float(inverse), abs=1e-9)
        of_share = table.deflection_for_load(expected[wheel], result['omega_rad_s'])
        assert result['deflection_m'] == pytest.approx(float(of_share), rel=0.005)
    assert summary['bag'] == str(bag.resolve())
    check_bag_in_rosbags(bag, summary)


def check_bag_in_rosbags(bag, summary):
    """Read the bag back in rosbags: every topic of the graph, the lockstep's stamps."""
    store = get_typestore(Stores.ROS2_JAZZY)
    counts, clock_ns, joint_ns, wrench_ns, speeds = {}, [], [], {w: [] for w in WHEELS}, []
    with Reader(bag) as reader:
        for connection, _timestamp, raw in reader.messages():
            msg = store.deserialize_cdr(raw, connection.msgtype)
            counts[connection.topic] = counts.get(connection.topic, 0) + 1
            if connection.topic == '/clock':
                clock_ns.append(msg.clock.sec * 10**9 + msg.clock.nanosec)
            elif connection.topic == '/joint_states':
                joint_ns.append(msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec)
                assert list(msg.name) == [f'{w}_wheel_joint' for w in WHEELS]
            elif connection.topic.endswith('/tire_wrench'):
                stamp = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
                wrench_ns[connection.topic.split('/')[1]].append(stamp)
            elif connection.topic == '/odom':
                speeds.append(msg.twist.twist.linear.x)
    published = summary['steps_published']
    for topic in ['/clock', '/joint_states', '/odom'] + [f'/{w}/deflection' for w in WHEELS]:
        assert counts.get(topic) == published, (topic, counts)
    for topic in ('tire_state', 'patch_edges'):
        for wheel in WHEELS:
            assert counts.get(f'/{wheel}/{topic}', 0) >= summary['steps'], counts
    assert counts.get('/diagnostics', 0) > 0
    steps = sorted(set(clock_ns))
    assert len(steps) == summary['steps'] and steps[1] - steps[0] == 2_000_000
    assert sorted(set(joint_ns)) == steps
    for wheel in WHEELS:
        assert sorted(set(wrench_ns[wheel])) == steps   # every step answered, stamped t_k
    assert max(abs(v) for v in speeds) < 0.05            # at rest
    with BagReader(bag) as reader:                        # and in the package's own reader
        assert reader.topics['/odom'].message_count == published


def integrate_table_drag(table, summary, t_s, speed0):
    """Return the speed [m/s] at ``t_s`` from the table's drag alone: M dV/dt = -sum drag."""
    mass = summary['vehicle_mass_kg']
    loads = np.array(list(shares(summary).values()))
    a0 = table.a0

    def deceleration(v):
        omega = np.full(4, v / a0)
        deflection = table.deflection_for_load(loads, omega)
        return float(np.sum(table.lookup(omega, deflection)['drag_N'])) / mass

    speeds = [speed0]
    for dt in np.diff(t_s):                               # RK4 at the trace's steps
        v = speeds[-1]
        k1 = deceleration(v)
        k2 = deceleration(v - dt / 2 * k1)
        k3 = deceleration(v - dt / 2 * k2)
        k4 = deceleration(v - dt * k3)
        speeds.append(v - dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4))
    return np.array(speeds)


@pytest.mark.parametrize('speed_kmh', [40, 80, 120])
def test_coastdown_deceleration_is_the_tires_drag_over_the_mass(
        venv_bin, ros_env, tmp_path, table, speed_kmh):
    trace_path = tmp_path / 'trace.csv'
    summary, stderr = run_sim(venv_bin, ros_env, '--scenario', 'coastdown', '--duration', '1.5',
                              '--speed-kmh', str(speed_kmh), '--trace', str(trace_path))
    assert summary['missed_wrenches'] == 0, stderr
    trace = read_trace(trace_path)
    t, speed = trace['t_s'], trace['speed_mps']
    assert speed[0] == pytest.approx(speed_kmh / 3.6, rel=1e-3)
    drag = -sum(trace[f'{w}_force_x_N'] for w in WHEELS)          # force.x = -drag
    assert (drag > 0).all()
    mass = summary['vehicle_mass_kg']
    # Deceleration over half-second windows (the pitch settles within the first).
    for start in (0.0, 0.5, 1.0):
        window = (t >= start) & (t < start + 0.5)
        deceleration = -np.polyfit(t[window], speed[window], 1)[0]
        assert deceleration == pytest.approx(drag[window].mean() / mass, rel=0.02), start
    # The speed trace against the table's drag alone, integrated from the same start.
    reference = integrate_table_drag(table, summary, t, speed[0])
    np.testing.assert_allclose(speed, reference, rtol=0.01)
    # And the speed lost, which 1 % of the speed would hide (it is 0.3-0.6 m/s here).
    lost, lost_reference = speed[0] - speed[-1], reference[0] - reference[-1]
    assert lost == pytest.approx(lost_reference, rel=0.01), (lost, lost_reference)


def _wheels_child(sim_pid):
    for child in psutil.Process(sim_pid).children(recursive=True):
        if any('tire_shell_wheels' in part for part in child.cmdline()):
            return child
    return None


def test_a_wheels_process_killed_mid_run_is_missed_restarted_and_taken_up(
        venv_bin, ros_env, tmp_path):
    trace_path = tmp_path / 'trace.csv'
    command = sim_command(venv_bin, '--scenario', 'coastdown', '--duration', '6',
                          '--wrench-timeout', '0.05', '--trace', str(trace_path))
    err_path = tmp_path / 'stderr.txt'
    with open(err_path, 'w') as err:
        sim = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=err, text=True,
                               env=ros_env)
        try:
            deadline = time.monotonic() + 120
            while 'stepping' not in err_path.read_text() and time.monotonic() < deadline:
                assert sim.poll() is None, err_path.read_text()
                time.sleep(0.05)
            wheels = _wheels_child(sim.pid)
            assert wheels is not None and sim.poll() is None
            wheels.send_signal(signal.SIGKILL)
            out, _ = sim.communicate(timeout=180)            # no deadlock: it finishes
        finally:
            if sim.poll() is None:
                sim.kill()
    stderr = err_path.read_text()
    assert sim.returncode == 0, stderr[-3000:]
    summary = json.loads(out)
    assert summary['steps'] == 3000 and not summary['interrupted']
    assert 'did not answer step' in stderr and 'its last wrench is held' in stderr
    assert 'exited with code -9' in stderr and 'starting it again' in stderr
    assert summary['wheel_restarts'] == 1
    assert summary['missed_wrenches'] > 0
    trace = read_trace(trace_path)
    for wheel in WHEELS:
        answered = trace[f'{wheel}_answered']
        missed = np.nonzero(answered == 0)[0]
        assert missed.size == summary['wheels'][wheel]['missed_wrenches'] > 0
        assert 'answers again' in stderr
        assert answered[missed[-1] + 1:].all() and missed[-1] < answered.size - 100
        # While missed, its last wrench was held: through each outage the force applied is
        # the one of the step before it.
        force_z = trace[f'{wheel}_force_z_N']
        starts = missed[np.diff(missed, prepend=-2) > 1]
        ends = missed[np.diff(missed, append=missed[-1] + 2) > 1]
        for first, last in zip(starts, ends):
            held = force_z[first - 1:last + 1]
            assert np.ptp(held) == 0.0 and held[0] > 0.0, (wheel, first, last)


@pytest.mark.skipif('vertical_input' not in SPEC_BY_NAME,
                    reason="coupling estimate needs the node's vertical_input: load mode "
                           '(parameter vertical_input, wheel_load input)')
def test_estimate_coupling_mujoco_carries_the_car_the_nodes_drag_slows_it(
        venv_bin, ros_env, tmp_path):
    trace_path = tmp_path / 'trace.csv'
    summary, stderr = run_sim(venv_bin, ros_env, '--scenario', 'coastdown', '--coupling',
                              'estimate', '--duration', '1.0', '--trace', str(trace_path))
    assert summary['missed_wrenches'] == 0, stderr
    trace = read_trace(trace_path)
    drag = -sum(trace[f'{w}_force_x_N'] for w in WHEELS)
    expected = shares(summary, drag[-1])
    for wheel in WHEELS:
        load = trace[f'{wheel}_wheel_load']
        # MuJoCo's contact carries the weight in its shares, braking by the tires' drag ...
        assert load[-1] == pytest.approx(expected[wheel], rel=0.005)
        # ... and the node's wrench carries the load it was given (the load mode's inverse).
        force_z = np.array([summary['wheels'][wheel]['load_N']])
        assert force_z[0] == pytest.approx(summary['wheels'][wheel]['wheel_load_N'],
                                           rel=0.001, abs=1.0)
        assert (trace[f'{wheel}_force_z_N'] == 0.0).all()    # not applied: an estimate
    t, speed = trace['t_s'], trace['speed_mps']
    window = t >= 0.5
    deceleration = -np.polyfit(t[window], speed[window], 1)[0]
    assert deceleration == pytest.approx(drag[window].mean() / summary['vehicle_mass_kg'],
                                         rel=0.02)


def test_tire_shell_sim_drives_over_potholes_as_a_node_with_parameters(
        venv_bin, ros_env, tmp_path, table):
    """The node front end; the drive's first pothole throws the rear wheels off the road."""
    summary_path, trace_path = tmp_path / 'summary.json', tmp_path / 'trace.csv'
    done = subprocess.run(
        [str(venv_bin / 'tire_shell_sim'), '--ros-args', '-p', 'scenario:=drive',
         '-p', 'duration:=1.5', '-p', 'step_rate:=500.0', '-p', f'summary_path:={summary_path}',
         '-p', f'trace:={trace_path}'],
        capture_output=True, text=True, env=ros_env, timeout=180)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    assert 'summary: {' in done.stderr + done.stdout
    summary = json.loads(summary_path.read_text())
    assert summary['scenario'] == 'drive' and summary['steps'] == 750
    assert summary['start_speed_mps'] == pytest.approx(80 / 3.6)
    # Off the road is not waited for: no wheel missed, none answered, no force applied.
    assert summary['missed_wrenches'] == 0
    trace = read_trace(trace_path)
    for wheel in WHEELS:
        off = trace[f'{wheel}_deflection'] < 0.0
        assert off.sum() == summary['wheels'][wheel]['airborne_steps']
        assert (off.sum() > 0) == (wheel in ('rl', 'rr')), wheel      # the lighter ones
        assert (trace[f'{wheel}_answered'][off] == 0).all()
        assert (trace[f'{wheel}_force_z_N'][off] == 0.0).all()
        assert (trace[f'{wheel}_force_x_N'][off] == 0.0).all()
        assert (trace[f'{wheel}_answered'][~off] == 1).all()
        # On the road, the node's load at the step's inputs (0 below the contact onset).
        expected = table.lookup(trace[f'{wheel}_omega_rad_s'][~off],
                                trace[f'{wheel}_deflection'][~off])['load_N']
        np.testing.assert_allclose(trace[f'{wheel}_force_z_N'][~off], expected, rtol=1e-8)


@pytest.mark.parametrize('arguments, message', [
    (['--duration', '-1'], 'duration must be between'),
    (['--vehicle', 'no_such_car'], 'unknown vehicle'),
    (['--speed-kmh', '-3'], 'speed_kmh must be'),
])
def test_a_bad_option_is_one_line_and_exit_code_2(venv_bin, ros_env, arguments, message):
    done = subprocess.run(sim_command(venv_bin, *arguments), capture_output=True, text=True,
                          env=ros_env, timeout=120)
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('tire-shell sim: error: ')
    assert message in lines[0] and 'Traceback' not in done.stderr


def test_recording_never_overwrites_a_bag(venv_bin, ros_env, tmp_path):
    (tmp_path / 'taken').mkdir()
    done = subprocess.run(sim_command(venv_bin, '--record', str(tmp_path / 'taken')),
                          capture_output=True, text=True, env=ros_env, timeout=120)
    assert done.returncode == 2 and 'never overwritten' in done.stderr
    assert 'Traceback' not in done.stderr


def test_a_bad_node_parameter_is_one_line_and_exit_code_2(venv_bin, ros_env):
    done = subprocess.run([str(venv_bin / 'tire_shell_sim'), '--ros-args', '-p',
                           'coupling:=magnetic'], capture_output=True, text=True, env=ros_env,
                          timeout=120)
    assert done.returncode == 2
    assert 'coupling must be one of force, estimate' in done.stderr
    assert 'Traceback' not in done.stderr
    assert pathlib.Path(venv_bin / 'tire_shell_sim').is_file()


def test_the_sim_demo_coasts_down_records_and_plots(venv_bin, ros_env, tmp_path):
    done = subprocess.run([str(venv_bin / 'tire-shell'), 'demo', '--sim', '--duration', '1',
                           '--output-dir', str(tmp_path)], capture_output=True, text=True,
                          env=ros_env, timeout=240)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    for step in range(1, 4):
        assert f'{step}/3' in done.stdout
    run_dir = next(tmp_path.glob('sim_*'))
    assert (run_dir / 'coastdown.png').read_bytes()[:4] == b'\x89PNG'
    summary = json.loads((run_dir / 'summary.json').read_text())
    assert summary['scenario'] == 'coastdown' and summary['missed_wrenches'] == 0
    with BagReader(run_dir / 'coastdown') as reader:
        assert reader.topics['/odom'].message_count == summary['steps_published']
    rows = [line.split() for line in done.stdout.splitlines() if line[:3] in
            ('fl ', 'fr ', 'rl ', 'rr ')]
    assert len(rows) == 4 and all(0.0 < float(row[3]) < 0.1 for row in rows)  # drag / load
