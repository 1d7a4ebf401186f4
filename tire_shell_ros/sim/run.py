"""
One simulator run: the vehicle, the wheels and the recorder started, the lockstep, the summary.

``run_sim`` is the whole run for both front ends (``tire-shell sim``, ``tire_shell_sim``); it
needs rclpy started (``node.runner.run`` does that, with the stop signals). In order:

1. the vehicle file, its tire, the lookup table the wheels will serve (built once and cached,
   as the nodes' default), the scenario's road, the MuJoCo model and its initial state;
2. the wheels (``children``), and the recorder with ``record``;
3. the simulator's node and its ``Lockstep``; a wait until the graph is connected, then step
   0 is published again every ``WARM_UP_PERIOD_S`` until every wheel has answered it (a
   subscription can match a moment after the publisher sees it: a single early message may
   be lost, and there is no way to tell but its answer);
4. the steps, each: kinematics, publish, wait for the wrenches, apply them, ``mj_step``;
5. the children stopped (wheels first, ``RECORD_GRACE_S`` after the last step when recording,
   so the recorder takes the last messages), the summary.

Coupling ``force``: a wheel with H < 0 is off the road. The node refuses a negative deflection
(ERROR, no output), so the simulator, which knows H itself, does not wait for that wheel: it
publishes the true H (the node's ERROR is the truth, and the bag shows it), applies no force
and counts the step in ``airborne_steps``. Coupling ``estimate``: MuJoCo's contact carries the
car; its normal force per wheel is the wheel's ``wheel_load`` (0 off the road, which the node
answers with a zero wrench); only the node's drag is applied.
"""

import json
import os
import pathlib
import shutil
import tempfile
import time

import numpy as np
import rclpy

from tire_shell_ros import output_policy, paths
from tire_shell_ros.node.runner import run
from tire_shell_ros.ros.children import Child, use_local_graph
from tire_shell_ros.sim import scenarios
from tire_shell_ros.sim.children import (
    recorder_command,
    wheel_commands,
    write_wheel_params,
)
from tire_shell_ros.sim.lockstep import Lockstep
from tire_shell_ros.sim.vehicle import Vehicle, VehicleModelError
from tire_shell_ros.sim.vehicle_file import load_vehicle, VehicleFileError
from tire_shell_ros.table import default_table, TableError
from tire_shell_ros.tire_file import load_tire, TireFileError

WARM_UP_PERIOD_S = 0.25
# Recording: how long the nodes stay up after the last step [s], so that what they published
# after the wrench that ended the run (tire_state, patch_edges, /diagnostics) reaches the
# recorder before they are stopped (a node's writer can lose what it has not sent yet).
RECORD_GRACE_S = 0.3
# The most steps whose timings are kept for the summary's percentiles.
MAX_TIMED_STEPS = 2_000_000
GRAVITY_MPS2 = 9.80665


class SimError(Exception):
    """A run that cannot go on: the message says what and where the logs are."""


def process_cpu_s(pid):
    """Return the CPU time [s] a running process has used (Linux /proc; None if unreadable)."""
    try:
        fields = pathlib.Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')
    except (OSError, IndexError, ValueError):
        return None


def _percentiles_ms(values_ns):
    if not len(values_ns):
        return {'p50': None, 'p99': None, 'max': None}
    p50, p99 = np.percentile(values_ns, [50, 99]) * 1e-6
    return {'p50': round(float(p50), 4), 'p99': round(float(p99), 4),
            'max': round(float(np.max(values_ns)) * 1e-6, 4)}


class Trace:
    """Every step's values, written as CSV (``trace``) in blocks as the run goes."""

    BLOCK = 10_000

    def __init__(self, path, wheels, vertical_name):
        self.path = pathlib.Path(path)
        self.wheels = wheels
        columns = ['t_s', 'x_m', 'speed_mps', 'com_speed_mps']
        for w in wheels:
            columns += [f'{w}_{vertical_name}', f'{w}_omega_rad_s', f'{w}_force_x_N',
                        f'{w}_force_z_N', f'{w}_answered']
        self.rows = np.zeros((self.BLOCK, len(columns)))
        self.count = 0
        self._file = open(self.path, 'w')
        self._file.write(','.join(columns) + '\n')

    def add(self, t_s, x_m, speed, com_speed, vertical, omega, fx, fz, answered):
        """Add one step's row."""
        row = self.rows[self.count]
        row[:4] = t_s, x_m, speed, com_speed
        per_wheel = row[4:].reshape(len(self.wheels), 5)
        per_wheel[:, 0], per_wheel[:, 1] = vertical, omega
        per_wheel[:, 2], per_wheel[:, 3], per_wheel[:, 4] = fx, fz, answered
        self.count += 1
        if self.count == self.BLOCK:
            self.flush()

    def flush(self):
        """Write the rows held so far."""
        np.savetxt(self._file, self.rows[:self.count], delimiter=',', fmt='%.10g')
        self.count = 0

    def close(self):
        """Write the rest and close the file (idempotent)."""
        if not self._file.closed:
            self.flush()
            self._file.close()


class Audit:
    """
    Each wrench checked against the lookup table at its step's inputs, and at the step before.

    The node looks the table up at (Ω, H, p0) as received; the same lookup here, at the inputs
    this step published, must give its load bit for bit. One that equals the lookup at the
    previous step's H instead is an answer computed before this step's deflection arrived
    (DDS does not order two topics): a one-step lag of the vertical input.
    """

    def __init__(self, table, pressure_Pa, n):
        self.table = table
        self.pressure_Pa = float(pressure_Pa)
        self.previous = [None] * n
        self.checked = 0
        self.lagged = 0
        self.other = 0

    def check(self, k, omega, deflection, force_z):
        """Check wheel ``k``'s answer ``force_z`` [N] to (``omega``, ``deflection``)."""
        lookup = self.table.lookup
        expected = float(lookup(float(omega), float(deflection), self.pressure_Pa)['load_N'])
        self.checked += 1
        if force_z != expected:
            previous = self.previous[k]
            if previous is not None and force_z == float(
                    lookup(float(omega), previous, self.pressure_Pa)['load_N']):
                self.lagged += 1
            else:
                self.other += 1
        self.previous[k] = float(deflection)

    def summary(self):
        return {'checked': self.checked, 'lagged_inputs': self.lagged,
                'unexplained': self.other}


class SimRun:
    """
    The pieces of one run, set up by ``prepare`` and stepped by ``run``.

    Parameters
    ----------
    options : options.SimOptions
        Checked values.
    say : callable
        Progress, one line at a time.

    """

    def __init__(self, options, say=print):
        self.options = options
        self.say = say
        self.spec = load_vehicle(options.vehicle)
        self.tire = load_tire(self.spec.tire)
        self.table = default_table(self.spec.tire, options.loss_law)
        self.pressure_Pa = output_policy.fallback_pressure_Pa(0.0, self.tire)
        self.dt_ns = int(round(1e9 / options.step_rate))
        self.steps = max(1, int(round(options.duration * 1e9 / self.dt_ns)))
        self.coupling = options.coupling
        self.scenario = scenarios.make_scenario(options.scenario, options.duration,
                                                options.start_speed_kmh)
        self.vehicle = Vehicle(self.spec, tire_radius_m=self.tire.outer_radius_m,
                               step_s=self.dt_ns * 1e-9, road=self.scenario.road,
                               contact=self.coupling == 'estimate')
        self.pre_roll_steps = scenarios.start(
            self.vehicle, self.scenario,
            None if self.coupling == 'estimate' else self._table_load)
        self.wheels = self.spec.wheel_names
        self.joints = tuple(w.joint for w in self.spec.wheels)
        self.children = []
        self.wheel_children = []
        self.given_up = set()
        self.recorder = None
        self.log_dir = None

    def _table_load(self, omega, deflection):
        """Return the table's load [N] per wheel (the pre-roll of coupling force)."""
        return np.asarray(self.table.lookup(omega, deflection, self.pressure_Pa)['load_N'])

    # -------------------------------------------------------------- children
    def start_children(self):
        """Start the wheels (unless ``start_wheels`` is false) and the recorder."""
        options = self.options
        self.log_dir = pathlib.Path(tempfile.mkdtemp(prefix='tire_shell_sim_'))
        if options.start_wheels:
            params = pathlib.Path(options.params_file or paths.config_dir() / 'params.yaml')
            if not params.is_file():
                raise SimError(f'params_file {params} does not exist')
            extra = write_wheel_params(
                self.log_dir / 'sim_params.yaml', wheels=self.wheels, joints=self.joints,
                tire=self.spec.tire, loss_law=options.loss_law,
                table_path=self.table.path, coupling=self.coupling)
            for label, command in wheel_commands(params, extra, self.wheels):
                child = Child(label, command, self.log_dir)
                self.children.append(child)
                self.wheel_children.append(child)
        if options.record:
            bag = pathlib.Path(options.record)
            if bag.exists():
                raise SimError(f'record: {bag} exists; a bag is never overwritten')
            self.recorder = Child('record', recorder_command(bag), self.log_dir)
            self.children.append(self.recorder)

    def stop_children(self):
        """Stop the wheels, then the recorder (it takes what it has queued on the way out)."""
        if self.recorder is not None and self.recorder.poll() is None:
            time.sleep(RECORD_GRACE_S)
        codes = {}
        for child in self.wheel_children + ([self.recorder] if self.recorder else []):
            codes[child.name] = child.stop()
        return codes

    def _check_children(self, starting):
        """
        Respawn a wheels process that exited (at start-up: refuse to go on).

        With ``respawn`` false it is reported once and left down: its wheels miss every step
        from then on, their last wrenches held, and the run still ends.
        """
        for child in self.wheel_children:
            if child in self.given_up:
                continue
            code = child.poll()
            if code is None:
                continue
            if starting:
                raise SimError(f'{child.name} exited with code {code}; its log '
                               f'{child.log_path}:\n{child.tail()}')
            if not self.options.respawn:
                self.node.get_logger().error(
                    f'{child.name} exited with code {code} at t = {self.t_ns * 1e-9:.3f} s; '
                    'not started again (respawn false): its wheels miss every step from now')
                self.given_up.add(child)
                continue
            self.node.get_logger().warning(
                f'{child.name} exited with code {code} at t = {self.t_ns * 1e-9:.3f} s; '
                'starting it again (respawn)')
            child.start()
            self.restarts += 1
        if self.recorder is not None and self.recorder.poll() is not None:
            raise SimError(f'the recorder exited with code {self.recorder.poll()}; its log '
                           f'{self.recorder.log_path}:\n{self.recorder.tail()}')

    def _cpu_s(self):
        """Return the CPU time [s] so far of this process and each wheels process (or None)."""
        times = {'simulator': time.process_time()}
        for child in self.wheel_children:
            times[child.name] = process_cpu_s(child.pid)
        return times

    # ------------------------------------------------------------------ graph
    def _graph_ready(self):
        n = len(self.wheels)
        recording = 1 if self.recorder is not None else 0
        counts = self.lockstep.subscriber_counts()
        need = {'/clock': n + recording, '/joint_states': n + recording,
                '/odom': recording}
        for wheel in self.wheels:
            need[f'/{wheel}/{self.lockstep.vertical_leaf}'] = 1 + recording
        missing = [t for t, k in need.items() if counts[t] < k]
        if any(c < 1 for c in self.lockstep.wrench_publisher_counts()):
            missing.append('tire_wrench publishers')
        if recording:
            missing += [f'/{w}/tire_wrench (recorder)' for w in self.wheels
                        if self.node.count_subscribers(f'/{w}/tire_wrench') < 2]
        return missing

    def _wait_for_graph(self, stop):
        deadline = time.monotonic() + self.options.startup_timeout
        while not stop.is_set():
            self._check_children(starting=True)
            missing = self._graph_ready()
            if not missing:
                return
            if time.monotonic() > deadline:
                raise SimError(
                    f'the graph did not connect in {self.options.startup_timeout:g} s: waiting '
                    f'for {", ".join(missing)}; logs in {self.log_dir}')
            stop.wait(0.05)

    # -------------------------------------------------------------- stepping
    def _inputs(self):
        """Return this step's deflections, vertical inputs, wheel speeds, wheels to wait for."""
        vehicle = self.vehicle
        deflection, omega = vehicle.wheel_kinematics()
        if self.coupling == 'estimate':
            vertical = vehicle.contact_loads()
            asked = [True] * vehicle.n
        else:
            vertical = deflection
            asked = [bool(h >= 0.0) for h in deflection]
        return deflection, vertical, omega, asked

    def _publish(self, vertical, omega):
        vehicle = self.vehicle
        position, quaternion = vehicle.chassis_pose()
        twist = vehicle.chassis_twist()
        pose = (*position, quaternion[1], quaternion[2], quaternion[3], quaternion[0])
        self.lockstep.publish_step(self.t_ns, vertical, vehicle.angles_rad, omega, pose,
                                   (*twist[3:], *twist[:3]))
        self.published += 1

    def _warm_up(self, stop):
        """Publish step 0 until every wheel answers it (the graph's first messages)."""
        deflection, vertical, omega, asked = self._inputs()
        deadline = time.monotonic() + self.options.startup_timeout
        answered = [not a for a in asked]
        while not stop.is_set() and not all(answered):
            self._check_children(starting=True)
            if time.monotonic() > deadline:
                late = [w for w, a in zip(self.wheels, answered) if not a]
                raise SimError(f'no answer to the first step from {", ".join(late)} in '
                               f'{self.options.startup_timeout:g} s; logs in {self.log_dir}')
            self._publish(vertical, omega)
            got = self.lockstep.wait_for_wrenches(
                self.t_ns, [a and not b for a, b in zip(asked, answered)],
                time.monotonic() + WARM_UP_PERIOD_S, stop)
            answered = [a or b for a, b in zip(answered, got)]
        return deflection, vertical, omega, asked

    def run(self, stop):
        """Run every step (until ``stop``); return the summary dict."""
        options, vehicle, lockstep = self.options, self.vehicle, self.lockstep
        n = vehicle.n
        self.t_ns = 0
        self.published = 0
        self.restarts = 0
        missed = [0] * n
        airborne = [0] * n
        streak = [0] * n
        logger = self.node.get_logger()
        timed = min(self.steps, MAX_TIMED_STEPS)
        timings = np.zeros((timed, 3), dtype=np.int64)   # simulator, publish, wait [ns]
        trace = (Trace(options.trace, self.wheels, lockstep.vertical_leaf) if options.trace
                 else None)
        audit = (Audit(self.table, self.pressure_Pa, n)
                 if options.audit_inputs and self.coupling == 'force' else None)
        fx = np.zeros(n)
        fz = np.zeros(n)
        stop.add_waker(lockstep.wake)
        try:
            deflection, vertical, omega, asked = self._warm_up(stop)
            self.say(f'sim: every wheel answered step 0 ({self.published} publishes); '
                     'stepping')
            answered = list(asked)
            wall_start = time.perf_counter()
            cpu_start = self._cpu_s()
            k = 0
            perf = time.perf_counter_ns
            while k < self.steps and not stop.is_set():
                t0 = perf()
                if k:
                    self._check_children(starting=False)
                    deflection, vertical, omega, asked = self._inputs()
                    t1 = perf()
                    self._publish(vertical, omega)
                    t2 = perf()
                    answered = lockstep.wait_for_wrenches(
                        self.t_ns, asked, time.monotonic() + options.wrench_timeout, stop)
                    t3 = perf()
                else:
                    t1 = t2 = t3 = t0
                for w in range(n):
                    reply = lockstep.replies[w]
                    if not asked[w]:
                        airborne[w] += 1
                        fx[w] = fz[w] = 0.0
                        continue
                    if answered[w]:
                        if streak[w]:
                            logger.info(f'{self.wheels[w]} answers again at t = '
                                        f'{self.t_ns * 1e-9:.3f} s after {streak[w]} missed '
                                        'steps')
                            streak[w] = 0
                        if audit is not None:
                            audit.check(w, omega[w], deflection[w], reply.force_z)
                    else:
                        missed[w] += 1
                        if not streak[w]:
                            logger.warning(
                                f'{self.wheels[w]} did not answer step {k} (t = '
                                f'{self.t_ns * 1e-9:.3f} s) within {options.wrench_timeout:g} s:'
                                ' its last wrench is held, the run goes on')
                        streak[w] += 1
                    fx[w] = reply.force_x
                    fz[w] = reply.force_z if self.coupling == 'force' else 0.0
                if trace is not None:
                    x = float(vehicle.chassis_pose()[0][0])
                    trace.add(self.t_ns * 1e-9, x, vehicle.forward_speed_mps(),
                              vehicle.com_velocity_x(), vertical, omega, fx, fz, answered)
                vehicle.apply_tire_forces(fx, fz)
                vehicle.step(omega)
                k += 1
                self.t_ns = k * self.dt_ns
                if k - 1 < timed:
                    timings[k - 1] = ((t1 - t0) + (perf() - t3), t2 - t1, t3 - t2)
            wall_s = time.perf_counter() - wall_start
            if trace is not None:
                trace.close()
            # A respawned wheels process is another process: its CPU time is not comparable.
            self.cpu_s = {name: (end - start if start is not None and end is not None
                                 and not (self.restarts and name != 'simulator') else None)
                          for (name, start), end in zip(cpu_start.items(),
                                                        self._cpu_s().values())}
        finally:
            stop.remove_waker(lockstep.wake)
            if trace is not None:
                trace.close()
        return self._summary(k, wall_s, timings[:min(k, timed)], missed, airborne, audit,
                             trace, fx, fz, omega, deflection, vertical, stop.is_set())

    # --------------------------------------------------------------- summary
    def _summary(self, steps, wall_s, timings, missed, airborne, audit, trace, fx, fz, omega,
                 deflection, vertical, interrupted):
        vehicle, options = self.vehicle, self.options
        sim_s = steps * self.dt_ns * 1e-9
        replies = self.lockstep.replies
        wheels = {}
        for w, name in enumerate(self.wheels):
            wheels[name] = {
                'omega_rad_s': float(omega[w]),
                'load_N': float(replies[w].force_z), 'drag_N': float(-replies[w].force_x),
                'applied_force_x_N': float(fx[w]), 'applied_force_z_N': float(fz[w]),
                'wrenches': replies[w].count, 'missed_wrenches': missed[w],
                'airborne_steps': airborne[w]}
            # The vertical input of the last step: what the tire was asked.
            if self.coupling == 'estimate':
                wheels[name]['wheel_load_N'] = float(vertical[w])
            else:
                wheels[name]['deflection_m'] = float(deflection[w])
        com = vehicle.centre_of_mass()
        centres = vehicle.wheel_centres()
        round_trip = timings.sum(axis=1) if len(timings) else timings
        summary = {
            'scenario': self.scenario.name, 'coupling': self.coupling,
            'vehicle': self.spec.name, 'tire': self.tire.name, 'loss_law': options.loss_law,
            'vehicle_mass_kg': vehicle.total_mass_kg,
            'weight_N': vehicle.total_mass_kg * GRAVITY_MPS2,
            'step_rate_hz': 1e9 / self.dt_ns, 'steps': steps, 'sim_time_s': sim_s,
            'wall_time_s': wall_s,
            'cpu_time_s': self.cpu_s,
            'real_time_factor': sim_s / wall_s if wall_s > 0 else None,
            'missed_wrenches': int(sum(missed)), 'airborne_steps': int(sum(airborne)),
            'late_wrenches': self.lockstep.late_wrenches,
            'wheel_restarts': self.restarts, 'interrupted': interrupted,
            'bag': str(pathlib.Path(options.record).resolve()) if options.record else None,
            'trace': str(pathlib.Path(options.trace).resolve()) if trace is not None else None,
            'log_dir': str(self.log_dir),
            'start_speed_mps': self.scenario.speed_mps,
            'final_speed_mps': vehicle.forward_speed_mps(),
            'final_com_speed_mps': vehicle.com_velocity_x(),
            'centre_of_mass_m': [float(c) for c in com],
            'wheel_centres_m': {name: [float(c) for c in centres[w]]
                                for w, name in enumerate(self.wheels)},
            'pre_roll_steps': self.pre_roll_steps,
            'steps_published': self.published,
            'timing_ms': {'round_trip': _percentiles_ms(round_trip),
                          'simulator': _percentiles_ms(timings[:, 0]),
                          'publish': _percentiles_ms(timings[:, 1]),
                          'wait_for_wrenches': _percentiles_ms(timings[:, 2])},
            'wheels': wheels,
        }
        if audit is not None:
            summary['audit'] = audit.summary()
        return summary


def run_sim(options, stop, say=print, node=None):
    """
    Run the simulation ``options`` asks for; return the summary dict.

    Parameters
    ----------
    options : options.SimOptions
        Checked values (``options.check``).
    stop : node.runner.StopRequest
        Set by SIGINT/SIGTERM: the run ends after the current step, the summary says so.
    say : callable
        Progress lines.
    node : rclpy.node.Node, optional
        The simulator's node (``tire_shell_sim`` passes its own, with the parameters); None:
        one is made and destroyed here. rclpy must be started either way.

    """
    sim = SimRun(options, say)
    say(f'sim: {sim.spec.name} ({sim.vehicle.total_mass_kg:g} kg, tire {sim.tire.name}), '
        f'scenario {sim.scenario.name} at {sim.scenario.speed_mps * 3.6:g} km/h, coupling '
        f'{sim.coupling}, {sim.steps} steps of {sim.dt_ns * 1e-6:g} ms')
    own_node = node is None
    sim.node = node if node is not None else rclpy.create_node(options.node_name)
    lockstep = Lockstep(sim.node, sim.wheels, sim.joints, sim.coupling)
    sim.lockstep = lockstep
    try:
        sim.start_children()
        say(f'sim: started {len(sim.wheel_children)} wheels process(es)'
            + (f' and the recorder ({options.record})' if sim.recorder else '')
            + f'; logs in {sim.log_dir}')
        sim._wait_for_graph(stop)
        with lockstep:
            summary = sim.run(stop)
    finally:
        codes = sim.stop_children()
        lockstep.destroy()
        if own_node:
            sim.node.destroy_node()
    summary['exit_codes'] = codes
    clean = (not any(codes.values()) and not summary['missed_wrenches']
             and not summary['wheel_restarts'] and not summary['interrupted'])
    if clean and sim.log_dir is not None:
        # Nothing to look into: the children's logs go (a run with trouble keeps them).
        shutil.rmtree(sim.log_dir, ignore_errors=True)
        summary['log_dir'] = None
    if options.summary_path:
        pathlib.Path(options.summary_path).write_text(json.dumps(summary, indent=2) + '\n')
    say(f'sim: {summary["steps"]} steps, {summary["sim_time_s"]:.3f} s simulated in '
        f'{summary["wall_time_s"]:.2f} s (real-time factor {summary["real_time_factor"]:.3f}), '
        f'{summary["missed_wrenches"]} missed wrenches')
    return summary


def startup_errors():
    """Return the exception types a run reports in one line, exit code 2 (no traceback)."""
    return (SimError, VehicleFileError, VehicleModelError, TireFileError, TableError, OSError)


def run_process(options, *, label, report=None, say=print, make_node=None, args=None):
    """
    Run the simulation as a ROS process (``node.runner.run``); return the exit code.

    Parameters
    ----------
    options : options.SimOptions or callable
        Checked values, or ``options(node)`` reading them from the node ``make_node`` made.
    label : str
        Prefix of the one-line errors (``tire-shell sim: error``).
    report : callable, optional
        ``report(summary)``, with the node still alive (print it, log it).
    say : callable
        Progress lines.
    make_node : callable, optional
        ``make_node()`` returns the simulator's node (after rclpy is started).
    args : list of str, optional
        rclpy's command line (``--ros-args ...``).

    Returns
    -------
    int
        0; 130 after a stop signal (the summary still reported); 2 for a start-up error.

    """
    # The graph the simulator makes is this machine's: the wheels and the recorder it starts
    # get loopback-only discovery, and so does it, unless told otherwise.
    use_local_graph()

    def main(stop):
        node = make_node() if make_node is not None else None
        try:
            values = options(node) if callable(options) else options
            summary = run_sim(values, stop, say=say, node=node)
            if report is not None:
                report(summary)
        finally:
            if node is not None:
                node.destroy_node()
        return 130 if summary['interrupted'] else 0

    return run(main, args, label=label, startup_errors=startup_errors())
