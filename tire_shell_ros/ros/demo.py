"""
The demo: the sample drive replayed through four nodes, recorded, summarized and plotted.

``run_sim_demo`` is the other demo (``tire-shell demo --sim``): a coast-down of the MuJoCo
car on the four tire nodes (``tire-shell sim``, run as a child process: the simulator sits a
layer above this module), recorded, summarized and plotted (speed, drag and load per wheel).

1. build (or load from the cache) the default lookup table;
2. start the four wheels the way ``launch/tire_shell.launch.py`` does in its default mode (its
   ``process_settings``: one ``tire_shell_wheels`` process), on simulated time;
3. start ``tire_shell_record`` on every input and output topic;
4. replay ``bags/sample_drive`` with ``tire_shell_play --clock``;
5. stop everything with SIGINT (bags are finished on the way out);
6. compare with ``tire-shell process`` of the same bag, print a summary, write a plot.

Every child gets loopback-only DDS and the caller's ROS_DOMAIN_ID, and so does the demo's own
probe of the graph (``ros.children``).
"""

import datetime
import json
import pathlib
import subprocess
import time

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
import numpy as np
import yaml

from tire_shell_ros import paths
from tire_shell_ros.bag.process import process_bag, ProcessOptions
from tire_shell_ros.bag.reader import BagReader
from tire_shell_ros.bag.tire_messages import decode_multiarray
from tire_shell_ros.outputs import STATE_FIELDS
from tire_shell_ros.plots.bag_series import read_bag_series
from tire_shell_ros.plots.render_bag import render_bag
from tire_shell_ros.ros.children import Child, child_env, use_local_graph
from tire_shell_ros.table import default_table

INPUTS = ('wheel_speed', 'deflection')
OUTPUTS = ('tire_wrench', 'patch_edges', 'tire_state')


class DemoError(Exception):
    """A demo step failed (names the step and where its log is)."""


def script(name):
    """Return an installed console script (``paths.console_script``); DemoError if missing."""
    try:
        return paths.console_script(name)
    except FileNotFoundError as exc:
        raise DemoError(str(exc)) from None


def _wait_for_graph(topics, timeout_s, want_subscribers=False):
    """
    Wait until every topic has enough publishers (or subscribers); False on timeout.

    ``topics`` maps a topic to the count it needs (or is a list: one each).
    """
    import rclpy
    needs = topics if isinstance(topics, dict) else dict.fromkeys(topics, 1)
    context = rclpy.Context()
    rclpy.init(context=context, args=[])
    node = rclpy.create_node('tire_shell_demo_probe', context=context)
    count = node.count_subscribers if want_subscribers else node.count_publishers
    try:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if all(count(t) >= n for t, n in needs.items()):
                return True
            time.sleep(0.2)
        return False
    finally:
        node.destroy_node()
        rclpy.shutdown(context=context)


def _state_series(bag):
    """Every ``<ns>/tire_state`` of a bag in one read: {topic: (n, len(STATE_FIELDS)) rows}."""
    with BagReader(bag) as reader:
        topics = [t for t in reader.topics if t.endswith('/tire_state')]
        raw = reader.read_topics(topics)
    return {t: decode_multiarray(datas, where=t)[1] if datas
            else np.zeros((0, len(STATE_FIELDS))) for t, (_times, datas) in raw.items()}


def _compare(live, reference):
    """
    Match each live output to the offline output computed from the same inputs.

    Outputs carry the inputs they used (Ω, H, p0 in tire_state), so a live output and an
    offline one with equal inputs must be equal, bit for bit, if the node and ``process``
    follow the same rules. Live outputs with no offline twin used another deflection than the
    bag's order gives (DDS delivered the two topics in another order).
    """
    keys = [STATE_FIELDS.index(f) for f in ('omega_rad_s', 'deflection_m', 'pressure_Pa')]
    load, drag = STATE_FIELDS.index('load_N'), STATE_FIELDS.index('drag_N')
    offline = {tuple(row[keys]): row for row in reference}
    twins = [(row, offline.get(tuple(row[keys]))) for row in live]
    matched = [(a, b) for a, b in twins if b is not None]
    identical = sum(1 for a, b in matched if np.array_equal(a, b, equal_nan=True))
    return {
        'outputs': len(live), 'offline_outputs': len(reference),
        'matched': len(matched), 'identical': identical,
        'load_N_range': (float(np.min(live[:, load])), float(np.max(live[:, load])))
        if len(live) else (float('nan'), float('nan')),
        'max_drag_N': float(np.max(live[:, drag])) if len(live) else float('nan'),
    }


def _node_counters(bag):
    """Each node's last /diagnostics counters: {wheel: {node_received, node_published}}."""
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.serialization import deserialize_message
    with BagReader(bag) as reader:
        if '/diagnostics' not in reader.topics:
            return {}
        _times, datas = reader.read_topic('/diagnostics')
    counters = {}
    for data in datas:
        for status in deserialize_message(data, DiagnosticArray).status:
            values = {kv.key: kv.value for kv in status.values}
            wheel = status.name.rpartition(': /')[2].split('/')[0]
            if 'outputs_published' in values:
                counters[wheel] = {
                    'node_received': int(values.get('wheel_speed_received', 0)),
                    'node_published': int(values['outputs_published'])}
    return counters


def run_demo(out_dir, *, tire='bias_ply_7.50x14', loss_law='viscous', rate=2.0,
             bag=None, say=print):
    """
    Run the demo into a new folder under ``out_dir``; return the summary dict.

    Parameters
    ----------
    out_dir : path-like
        Parent folder; each run gets its own time-stamped sub-folder (never overwritten).
    tire, loss_law : str
        What the nodes and the offline comparison use.
    rate : float
        Replay speed factor.
    bag : path-like, optional
        Input bag (default the installed ``bags/sample_drive``).
    say : callable
        Progress output, one line at a time.

    """
    use_local_graph()
    bag = pathlib.Path(bag or paths.share_dir() / 'bags' / 'sample_drive')
    stamp = datetime.datetime.now(datetime.timezone.utc).strftime('%Y%m%dT%H%M%SZ')
    run_dir = pathlib.Path(out_dir) / f'run_{stamp}'
    run_dir.mkdir(parents=True, exist_ok=False)
    summary = {'run_dir': str(run_dir)}

    start = time.perf_counter()
    table = default_table(tire, loss_law, progress=lambda m: say(f'  table: {m}'))
    summary['table_s'] = time.perf_counter() - start
    say(f'1/6 lookup table {tire} {loss_law}: ready in {summary["table_s"]:.2f} s '
        f'({table.path})')

    launch = paths.load_launch_module()
    params_file = paths.config_dir() / 'params.yaml'
    extra = run_dir / 'demo_params.yaml'
    extra.write_text(yaml.safe_dump({'/**': {'ros__parameters': {
        # A deep queue rides out the bursts of a shared 2-core machine: no input is dropped.
        'use_sim_time': True, 'tire': tire, 'loss_law': loss_law, 'qos_depth': 1000,
        'table_path': str(table.path or '')}}}))
    with BagReader(bag) as reader:
        wheels = sorted({t.rpartition('/')[0].strip('/') for t in reader.topics
                         if t.endswith('/wheel_speed')})
        input_count = reader.message_count
    children = []
    try:
        # As the launch file starts them in its default mode (one process for all wheels).
        processes = launch.process_settings(str(params_file), wheels)
        for settings in processes:
            args = launch.command_arguments(settings) + ['--params-file', str(extra)]
            children.append(Child(f'node_{settings["label"]}',
                                  [script(settings['executable'])] + args, run_dir))
        outputs = [f'/{w}/{leaf}' for w in wheels for leaf in OUTPUTS]
        if not _wait_for_graph(outputs, 60.0):
            raise DemoError('the nodes did not come up in 60 s; logs: '
                            + ', '.join(str(c.log_path) for c in children))
        say(f'2/6 started {len(wheels)} tire_shell_node wheels ({", ".join(wheels)}) in '
            f'{len(processes)} process(es), use_sim_time')
        recorded = run_dir / 'replay'
        topics = [f'/{w}/{leaf}' for w in wheels for leaf in INPUTS + OUTPUTS] + [
            '/diagnostics']
        recorder = Child('record', [script('tire_shell_record'), '-o', str(recorded),
                                    '--qos-depth', '2000'] + topics, run_dir)
        children.append(recorder)
        # Inputs need the recorder's subscription besides the node's before the replay starts.
        needs = {t: 2 if t.rpartition('/')[2] in INPUTS else 1 for t in topics}
        if not _wait_for_graph(needs, 60.0, want_subscribers=True):
            raise DemoError(f'the recorder did not subscribe in 60 s: {recorder.log_path}')
        say(f'3/6 recording {len(topics)} topics to {recorded}')
        player = Child('play', [script('tire_shell_play'), str(bag), '--clock',
                                '--rate', f'{rate:g}', '--wait-for-subscribers', '60',
                                # Its own writers must have matched both readers (node and
                                # recorder), not just the first to answer; then a second for
                                # the readers' side of the match.
                                '--min-subscribers', '2', '--delay', '1.0'], run_dir)
        say(f'4/6 replaying {bag.name} ({input_count} messages) at {rate:g}x ...')
        start = time.perf_counter()
        code = player.process.wait()
        summary['replay_s'] = time.perf_counter() - start
        player.stop()
        if code != 0:
            raise DemoError(f'tire_shell_play exited {code}:\n{player.tail()}')
        time.sleep(1.5)     # the last outputs, and a 1 Hz /diagnostics after them, get recorded
    finally:
        for child in reversed(children):
            child.stop()
    say(f'5/6 replay done in {summary["replay_s"]:.1f} s; nodes and recorder stopped')

    offline = run_dir / 'offline'
    shared = yaml.safe_load(params_file.read_text()).get('/**', {}).get('ros__parameters', {})
    process_bag(bag, offline, table, ProcessOptions(
        inflation_pressure=float(shared.get('inflation_pressure', float('nan'))),
        stale_timeout=float(shared.get('stale_timeout', 0.5))))
    per_wheel = {}
    with BagReader(recorded) as reader:
        counts = {t: i.message_count for t, i in reader.topics.items()}
    live, reference = _state_series(recorded), _state_series(offline)
    empty = np.zeros((0, len(STATE_FIELDS)))
    for wheel in wheels:
        topic = f'/{wheel}/tire_state'
        per_wheel[wheel] = _compare(live.get(topic, empty), reference.get(topic, empty))
        per_wheel[wheel]['inputs'] = counts.get(f'/{wheel}/wheel_speed', 0)
    for wheel, counters in _node_counters(recorded).items():
        if wheel in per_wheel:
            per_wheel[wheel].update(counters)
    summary['wheels'] = per_wheel
    plot = run_dir / 'drive.png'
    render_bag(read_bag_series(recorded), plot, title=f'{bag.name} replayed through '
               f'tire_shell_node ({tire}, {loss_law})')
    summary['plot'] = str(plot)
    summary['bag'] = str(recorded)
    say(f'6/6 plot written: {plot}')
    return summary


def print_summary(summary, say=print):
    """Print the per-wheel table of a demo summary."""
    say('')
    say(f'{"wheel":<6}{"inputs":>8}{"node in":>9}{"node out":>9}{"outputs":>9}{"offline":>9}'
        f'{"load N (min..max)":>20}{"max drag N":>12}{"matched":>9}{"identical":>11}')
    for wheel, row in summary['wheels'].items():
        low, high = row['load_N_range']
        say(f'{wheel:<6}{row["inputs"]:>8}{row.get("node_received", -1):>9}'
            f'{row.get("node_published", -1):>9}{row["outputs"]:>9}{row["offline_outputs"]:>9}'
            f'{low:>9.0f}..{high:<9.0f}{row["max_drag_N"]:>12.1f}{row["matched"]:>9}'
            f'{row["identical"]:>11}')
    say('inputs, outputs: wheel_speed and tire_state messages recorded live; node in, node out: '
        "the nodes' own counters (/diagnostics); offline: tire-shell process of the same bag")
    say('matched: live outputs whose inputs (Ω, H, p0) an offline output has; identical: of '
        'those, equal in every field')
    say(f'\nrecorded bag: {summary["bag"]}\nplot:         {summary["plot"]}')


# ------------------------------------------------------------------------ the simulator demo
SIM_WHEELS = ('fl', 'fr', 'rl', 'rr')


def render_coastdown(trace_csv, png, title):
    """
    Plot a ``tire-shell sim`` trace: speed, drag per wheel, load per wheel against time.

    Parameters
    ----------
    trace_csv : path-like
        The ``--trace`` CSV of a run (coupling force: the nodes' load and drag are applied).
    png : path-like
        Where the figure goes.
    title : str
        Its title.

    Returns
    -------
    dict
        The plotted series' ends: ``speed_kmh`` (first, last), ``drag_N`` and ``load_N``
        (per wheel, last).

    """
    data = np.genfromtxt(trace_csv, delimiter=',', names=True)
    t = data['t_s']
    figure = Figure(figsize=(8.0, 8.5), layout='constrained')
    FigureCanvasAgg(figure)
    speed_axis, drag_axis, load_axis = figure.subplots(3, 1, sharex=True)
    speed = data['speed_mps'] * 3.6
    speed_axis.plot(t, speed, color='black')
    speed_axis.set_ylabel('speed [km/h]')
    speed_axis.set_title(title, fontsize=10)
    for wheel in SIM_WHEELS:
        # Right wheels dashed: on a straight road they carry what their left twins carry.
        style = '--' if wheel[1:] == 'r' else '-'
        drag_axis.plot(t, -data[f'{wheel}_force_x_N'], style, label=wheel)
        load_axis.plot(t, data[f'{wheel}_force_z_N'], style, label=wheel)
    drag_axis.set_ylabel('drag per wheel [N]\n(-tire_wrench force.x)')
    load_axis.set_ylabel('load per wheel [N]\n(tire_wrench force.z)')
    load_axis.set_xlabel('simulated time [s]')
    for axis in (speed_axis, drag_axis, load_axis):
        axis.grid(True, alpha=0.3)
    drag_axis.legend(ncol=4, fontsize=8)
    figure.savefig(png, dpi=110)
    return {'speed_kmh': (float(speed[0]), float(speed[-1])),
            'drag_N': {w: float(-data[f'{w}_force_x_N'][-1]) for w in SIM_WHEELS},
            'load_N': {w: float(data[f'{w}_force_z_N'][-1]) for w in SIM_WHEELS}}


def run_sim_demo(out_dir, *, duration_s=30.0, speed_kmh=120.0, rate_hz=500.0, say=print):
    """
    Coast the MuJoCo car down from ``speed_kmh`` on the tire nodes; record, summarize, plot.

    Parameters
    ----------
    out_dir : path-like
        Parent folder; each run gets its own ``sim_<UTC time>`` folder: ``coastdown`` (the
        bag), ``coastdown.csv`` (every step), ``coastdown.png``, ``summary.json``.
    duration_s, speed_kmh, rate_hz : float
        Simulated time [s], start speed [km/h], steps per second [Hz].
    say : callable
        Progress output, one line at a time.

    Returns
    -------
    dict
        ``tire-shell sim``'s summary, with ``plot`` and ``run_dir`` added.

    """
    stamp = datetime.datetime.now(datetime.timezone.utc).strftime('%Y%m%dT%H%M%SZ')
    run_dir = pathlib.Path(out_dir) / f'sim_{stamp}'
    run_dir.mkdir(parents=True, exist_ok=False)
    trace = run_dir / 'coastdown.csv'
    command = [script('tire-shell'), 'sim', '--scenario', 'coastdown', '--duration',
               f'{duration_s:g}', '--speed-kmh', f'{speed_kmh:g}', '--rate', f'{rate_hz:g}',
               '--record', str(run_dir / 'coastdown'), '--trace', str(trace), '--json']
    say(f'1/3 tire-shell sim: coast-down from {speed_kmh:g} km/h, {duration_s:g} s simulated '
        f'at {rate_hz:g} Hz, the four tire nodes in lockstep, recording ...')
    log_path = run_dir / 'sim.log'
    with open(log_path, 'w') as log:
        done = subprocess.run(command, stdout=subprocess.PIPE, stderr=log, text=True,
                              env=child_env())
    if done.returncode != 0:
        raise DemoError(f'tire-shell sim exited {done.returncode}; its log {log_path}:\n'
                        + '\n'.join(log_path.read_text().splitlines()[-6:]))
    summary = json.loads(done.stdout)
    (run_dir / 'summary.json').write_text(json.dumps(summary, indent=2) + '\n')
    say(f'2/3 {summary["steps"]} steps in {summary["wall_time_s"]:.1f} s (real-time factor '
        f'{summary["real_time_factor"]:.2f}), {summary["missed_wrenches"]} missed wrenches; '
        f'bag {summary["bag"]}')
    png = run_dir / 'coastdown.png'
    ends = render_coastdown(trace, png, (
        f'{summary["vehicle"]} ({summary["vehicle_mass_kg"]:g} kg) on {summary["tire"]} '
        f'({summary["loss_law"]}): coast-down, tire drag only'))
    summary.update(plot=str(png), run_dir=str(run_dir), ends=ends)
    say(f'3/3 plot written: {png}')
    return summary


def print_sim_summary(summary, say=print):
    """Print the coast-down: speeds, deceleration, drag and load per wheel."""
    first, last = summary['ends']['speed_kmh']
    weight = summary['weight_N']
    drag = summary['ends']['drag_N']
    say('')
    say(f'speed {first:.1f} -> {last:.1f} km/h in {summary["sim_time_s"]:g} s: mean '
        f'deceleration {(first - last) / 3.6 / summary["sim_time_s"]:.3f} m/s^2')
    say(f'{"wheel":<6}{"load N":>9}{"drag N":>9}{"drag/load":>11}')
    for wheel, load in summary['ends']['load_N'].items():
        say(f'{wheel:<6}{load:>9.0f}{drag[wheel]:>9.1f}{drag[wheel] / load:>11.4f}')
    say(f'all   {sum(summary["ends"]["load_N"].values()):>9.0f}{sum(drag.values()):>9.1f}'
        f'{sum(drag.values()) / weight:>11.4f}   (weight {weight:.0f} N)')
    say(f'\nrecorded bag: {summary["bag"]}\nplot:         {summary["plot"]}')
