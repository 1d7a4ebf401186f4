"""
Benchmark the simulator's lockstep: four wheels at 1 kHz and at 500 Hz simulation steps.

Three rows per step rate, in the same invocation, printed side by side:

- ``mujoco``: the baseline, no DDS: the simulator's own step (wheel kinematics, the four
  forces applied, ``mj_step``) with a constant tire force, in this process;
- ``echo``: ``tire-shell sim --no-wheels`` with four do-nothing rclpy nodes in one process
  (simulated time, the tire nodes' topics, raw CDR in and out: each JointState's stamp goes
  straight back in a wrench): what rclpy and DDS cost the round trip before any tire work;
- ``nodes``: ``tire-shell sim`` with the real wheels (one ``tire_shell_wheels`` process, as
  the launch file starts them).

A round trip is one whole step: the simulator's step, the inputs out (/clock, four
deflections, /joint_states, /odom) and the four wrenches back; the goal is 1 ms at the median
at 1 kHz (real time). The split: ``sim`` is the simulator's own work per step, ``publish``
its seven publishes, ``wait`` from the last publish to the fourth wrench (DDS there and back,
and the wheels' work); ``nodes - echo`` in ``wait`` is what the tire nodes add. CPU per step is
per process (the simulator; the wheels or echo process), from /proc.

    .venv/bin/python bench/bench_sim.py                  # 10 s simulated per row
    .venv/bin/python bench/bench_sim.py --duration 3     # a quick try
"""

import argparse
import json
import os
import signal
import struct
import subprocess
import sys
import tempfile
import time

WHEELS = ('fl', 'fr', 'rl', 'rr')
RATES = (1000.0, 500.0)
GOAL_MS = 1.0


def run_echo(wheels):
    """Four do-nothing wheels in one process: a JointState's stamp straight back as a wrench."""
    from geometry_msgs.msg import WrenchStamped
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64

    from tire_shell_ros.node.runner import run_nodes

    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    # A WrenchStamped with frame 'wheel' and force.z = 3800 N, as CDR; the stamp is patched.
    template = bytearray(b'\x00\x01\x00\x00' + bytes(8) + struct.pack('<I', 6) + b'wheel\x00'
                         + bytes(6) + struct.pack('<6d', 0.0, 0.0, 3800.0, 0.0, 0.0, 0.0))

    class Echo(Node):
        """One do-nothing wheel."""

        def __init__(self, wheel):
            super().__init__('echo_node', namespace=f'/{wheel}')
            self.wrench = bytearray(template)
            self.publisher = self.create_publisher(WrenchStamped, 'tire_wrench', qos)
            self.create_subscription(JointState, '/joint_states', self.on_joint_state, qos,
                                     raw=True)
            self.create_subscription(Float64, 'deflection', self.on_deflection, qos, raw=True)

        def on_joint_state(self, data):
            self.wrench[4:12] = data[4:12]              # header stamp: sec, nanosec
            self.publisher.publish(bytes(self.wrench))

        def on_deflection(self, data):
            pass

    def create(nodes):
        nodes.extend(Echo(wheel) for wheel in wheels)

    return run_nodes(create, ['bench_echo', '--ros-args', '-p', 'use_sim_time:=true'],
                     label='bench_echo', executor='events')


def cpu_s(pid):
    """Return the CPU time [s] of a running process so far (Linux /proc)."""
    from tire_shell_ros.sim.run import process_cpu_s
    return process_cpu_s(pid)


def mujoco_row(rate_hz, duration_s):
    """Run the baseline: the simulator's step with a constant tire force, no DDS."""
    import numpy as np

    from tire_shell_ros.sim import scenarios
    from tire_shell_ros.sim.vehicle import Vehicle
    from tire_shell_ros.sim.vehicle_file import load_vehicle
    from tire_shell_ros.tire_file import load_tire

    spec = load_vehicle()
    vehicle = Vehicle(spec, tire_radius_m=load_tire(spec.tire).outer_radius_m,
                      step_s=1.0 / rate_hz)
    scenarios.start(vehicle, scenarios.make_scenario('settle', duration_s))
    steps = int(duration_s * rate_hz)
    force_z = np.full(4, vehicle.total_mass_kg * 9.80665 / 4)
    force_x = np.zeros(4)
    times = np.empty(steps)
    cpu = time.process_time()
    start = time.perf_counter()
    for k in range(steps):
        t0 = time.perf_counter_ns()
        _deflection, omega = vehicle.wheel_kinematics()
        vehicle.forward_speed_mps()
        vehicle.apply_tire_forces(force_x, force_z)
        vehicle.step(omega)
        times[k] = time.perf_counter_ns() - t0
    wall = time.perf_counter() - start
    return {'row': 'mujoco', 'rate_hz': rate_hz, 'steps': steps,
            'real_time_factor': duration_s / wall,
            'round_trip_ms': float(np.median(times)) * 1e-6,
            'round_trip_p99_ms': float(np.percentile(times, 99)) * 1e-6,
            'sim_ms': float(np.median(times)) * 1e-6, 'publish_ms': 0.0, 'wait_ms': 0.0,
            'sim_cpu_us_per_step': (time.process_time() - cpu) / steps * 1e6,
            'wheels_cpu_us_per_step': None}


def lockstep_row(row, rate_hz, duration_s, env):
    """Run ``tire-shell sim`` (with the echo wheels or the real ones); return the figures."""
    from tire_shell_ros import paths

    command = [paths.console_script('tire-shell'), 'sim', '--scenario', 'settle', '--duration',
               str(duration_s), '--rate', str(rate_hz), '--json']
    echo = None
    if row == 'echo':
        echo = subprocess.Popen([sys.executable, __file__, '--echo', ','.join(WHEELS)], env=env,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        command.append('--no-wheels')
    try:
        sim = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                               text=True, env=env)
        log = []
        for line in sim.stderr:                  # the echo's CPU from the first step on
            log.append(line)
            if 'stepping' in line:
                break
        echo_start = cpu_s(echo.pid) if echo is not None else None
        out, err = sim.communicate(timeout=600)
        if sim.returncode != 0:
            raise RuntimeError(f'{row} at {rate_hz:g} Hz failed:\n{"".join(log) + err}')
        summary = json.loads(out)
        echo_cpu = cpu_s(echo.pid) - echo_start if echo is not None else None
    finally:
        if echo is not None:
            echo.send_signal(signal.SIGINT)
            echo.wait(20)
    timing = summary['timing_ms']
    steps = summary['steps']
    cpu = summary['cpu_time_s']
    wheels_cpu = next((v for k, v in cpu.items() if k.startswith('wheels')), None)
    if row == 'echo':
        wheels_cpu = echo_cpu
    return {'row': row, 'rate_hz': rate_hz, 'steps': steps,
            'real_time_factor': summary['real_time_factor'],
            'round_trip_ms': timing['round_trip']['p50'],
            'round_trip_p99_ms': timing['round_trip']['p99'],
            'sim_ms': timing['simulator']['p50'], 'publish_ms': timing['publish']['p50'],
            'wait_ms': timing['wait_for_wrenches']['p50'],
            'sim_cpu_us_per_step': cpu['simulator'] / steps * 1e6,
            'wheels_cpu_us_per_step': (wheels_cpu / steps * 1e6 if wheels_cpu is not None
                                       else None),
            'missed_wrenches': summary['missed_wrenches']}


def _us(value):
    return '-' if value is None else f'{value:.0f}'


def print_report(rows):
    """Print every row, and what the nodes add over the echo at each rate."""
    print(f'{"rate":>6} {"row":<7} {"RTF":>6} {"trip p50":>9} {"trip p99":>9} {"sim":>6} '
          f'{"publish":>8} {"wait":>6} {"sim CPU":>8} {"wheels CPU":>11}')
    print(f'{"Hz":>6} {"":<7} {"":>6} {"ms":>9} {"ms":>9} {"ms":>6} {"ms":>8} {"ms":>6} '
          f'{"us/step":>8} {"us/step":>11}')
    for r in rows:
        print(f'{r["rate_hz"]:>6.0f} {r["row"]:<7} {r["real_time_factor"]:>6.2f} '
              f'{r["round_trip_ms"]:>9.3f} {r["round_trip_p99_ms"]:>9.3f} {r["sim_ms"]:>6.3f} '
              f'{r["publish_ms"]:>8.3f} {r["wait_ms"]:>6.3f} {_us(r["sim_cpu_us_per_step"]):>8} '
              f'{_us(r["wheels_cpu_us_per_step"]):>11}')
    for rate in sorted({r['rate_hz'] for r in rows}, reverse=True):
        by = {r['row']: r for r in rows if r['rate_hz'] == rate}
        if {'echo', 'nodes'} <= set(by):
            nodes, echo = by['nodes'], by['echo']
            verdict = 'met' if nodes['round_trip_ms'] <= GOAL_MS else 'not met'
            print(f'{rate:.0f} Hz: round trip {nodes["round_trip_ms"]:.3f} ms at the median '
                  f'(goal {GOAL_MS:g} ms: {verdict}); of it simulator {nodes["sim_ms"]:.3f}, '
                  f'DDS and rclpy (echo publish + wait) '
                  f'{echo["publish_ms"] + echo["wait_ms"]:.3f}, the tire nodes (nodes - echo '
                  f'wait) {nodes["wait_ms"] - echo["wait_ms"]:.3f} ms')


def main(argv=None):
    """Run the benchmark (or, with --echo, its do-nothing wheels)."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    parser.add_argument('--duration', type=float, default=10.0,
                        help='simulated seconds per row (default %(default)s)')
    parser.add_argument('--rates', default=','.join(f'{r:g}' for r in RATES),
                        help='step rates [Hz], comma separated (default %(default)s)')
    parser.add_argument('--rows', default='mujoco,echo,nodes')
    parser.add_argument('--json', default=None, help='also write the rows here')
    parser.add_argument('--echo', default=None, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.echo:
        return run_echo(args.echo.split(','))
    env = dict(os.environ)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env.setdefault('ROS_DOMAIN_ID', '42')
    env.setdefault('TMPDIR', tempfile.gettempdir())
    rows = []
    print(f'bench_sim: {args.duration:g} s simulated per row; load average '
          f'{os.getloadavg()[0]:.2f} on {os.cpu_count()} cores', flush=True)
    for rate in (float(r) for r in args.rates.split(',')):
        for row in args.rows.split(','):
            result = (mujoco_row(rate, args.duration) if row == 'mujoco'
                      else lockstep_row(row, rate, args.duration, env))
            rows.append(result)
            print(f'  {rate:g} Hz {row}: real-time factor {result["real_time_factor"]:.2f}',
                  flush=True)
    print_report(rows)
    if args.json:
        with open(args.json, 'w') as out:
            json.dump(rows, out, indent=2)
    return 0


if __name__ == '__main__':
    sys.exit(main())
