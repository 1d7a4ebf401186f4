"""
A user's own loss law from an installed package: the example of docs/loss_laws.md, end to end.

``test/data/example_loss_law`` registers ``speed_viscous`` (c̄(V) = c̄0·(1 + k·V)) under the
entry-point group ``tire_shell_ros.loss_laws``. It is installed here as a user would, with pip,
into a temporary target folder (``--target``, no registry needed) put on the child processes'
PYTHONPATH: entry points are found from the dist-info on sys.path. This process never imports
it, so the other tests see the shipped laws only. Each consumer runs in a child: the table
build, ``process``, ``fit`` (recovering k from observations made with a known k) and a live
node on this test's ROS_DOMAIN_ID; a tire file naming a module path is refused.
"""

import csv
import json
import os
import pathlib
import shutil
import subprocess
import sys

from geometry_msgs.msg import WrenchStamped
import pytest
from std_msgs.msg import Float64, Float64MultiArray
import yaml

from node_harness import Peer, start_node, temp_dir
from tire_shell_ros import paths
from tire_shell_ros.outputs import STATE_FIELDS

K_S_M = 0.02                  # the example law's speed coefficient in the observations [s/m]
TIRE = {
    'name': 'speedy',
    'shell': {'density_kg_m3': 1068.6895, 'youngs_modulus_Pa': 17236893.2,
              'structural_radius_m': 0.31369, 'outer_radius_m': 0.33909,
              'thickness_m': 0.0381, 'width_m': 0.117475},
    'foundation': {'KA': 350.0},
    'loss': {'law': 'speed_viscous', 'viscous_c_bar': 0.13, 'structural_g': 0.2,
             'speed_coefficient_s_m': K_S_M},
    'inflation_pressure_Pa': 165474.18,
}
SAMPLE = paths.share_dir() / 'bags' / 'sample_drive'


def write_tire(path, **loss):
    document = json.loads(json.dumps(TIRE))
    document['loss'].update(loss)
    path.write_text(yaml.safe_dump(document, sort_keys=False))
    return path


@pytest.fixture(scope='module')
def plugin(tmp_path_factory):
    """Install the example package into a target folder; return the children's environment."""
    root = tmp_path_factory.mktemp('plugin')
    source = root / 'example_loss_law'
    shutil.copytree(pathlib.Path(__file__).parent / 'data' / 'example_loss_law', source)
    site = root / 'site'
    done = subprocess.run([sys.executable, '-m', 'pip', 'install', '--quiet', '--no-deps',
                           '--no-build-isolation', '--no-index', '--target', str(site),
                           str(source)], capture_output=True, text=True, check=False)
    assert done.returncode == 0, done.stdout + done.stderr
    assert list(site.glob('*.dist-info/entry_points.txt'))
    env = dict(os.environ)
    env['PYTHONPATH'] = os.pathsep.join([str(site)] + [p for p in [env.get('PYTHONPATH')] if p])
    return {'env': env, 'root': root, 'tire': write_tire(root / 'speedy.yaml')}


def child(code, env, *args):
    """Run Python ``code`` in a child with ``env``; return its last stdout line as JSON."""
    done = subprocess.run([sys.executable, '-c', code, *map(str, args)], capture_output=True,
                          text=True, env=env, check=False, timeout=600)
    assert done.returncode == 0, done.stdout + done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


def tire_shell(env, *args):
    return subprocess.run([str(pathlib.Path(sys.executable).parent / 'tire-shell'),
                           *map(str, args)], capture_output=True, text=True, env=env,
                          check=False, timeout=600)


SOLVE = """
import json, sys
import numpy as np
from tire_shell_ros.model import registered_names, solve
from tire_shell_ros.tire_file import load_tire
tire = load_tire(sys.argv[1])
omega, H, p = (np.array(json.loads(a), dtype=float) for a in sys.argv[2:5])
law = solve(tire, omega, H, p)
visc = solve(tire, omega, H, p, loss='viscous')
print(json.dumps({'names': registered_names(), 'law': tire.loss_law,
                  'drag': law.drag_N.tolist(), 'viscous_drag': visc.drag_N.tolist(),
                  'load': law.load_N.tolist(), 'flags': law.flags.tolist()}))
"""


def solved(plugin, omega, H, p, tire=None):
    return child(SOLVE, plugin['env'], tire or plugin['tire'], json.dumps(list(omega)),
                 json.dumps(list(H)), json.dumps(list(p)))


def test_the_installed_law_is_registered_and_changes_the_drag(plugin):
    out = solved(plugin, [0.0, 50.0, 150.0], [0.02] * 3, [2e5] * 3)
    assert 'speed_viscous' in out['names'] and out['law'] == 'speed_viscous'
    # c̄ grows with V: the same at rest, more drag at speed (c̄ x 2 at V = 50 m/s).
    assert out['drag'][0] == out['viscous_drag'][0] == 0.0
    assert out['drag'][1] > 1.1 * out['viscous_drag'][1]
    assert out['drag'][2] > out['drag'][1]


def test_without_the_package_the_law_is_refused_naming_it_and_the_tire_file(plugin):
    env = {k: v for k, v in plugin['env'].items() if k != 'PYTHONPATH'}
    done = tire_shell(env, 'solve', '--tire', plugin['tire'], '--omega', 30, '--deflection',
                      0.02, '--json')
    assert done.returncode == 2, done.stdout + done.stderr
    assert "'speed_viscous' is not registered" in done.stderr
    assert 'speedy.yaml' in done.stderr and 'Traceback' not in done.stderr


@pytest.mark.parametrize('name, words', [
    ('speed_damping:SpeedViscousLaw', 'looks like a module or file path'),
    ('speed_damping.SpeedViscousLaw', 'looks like a module or file path'),
    ('/tmp/law.py', 'looks like a module or file path'),
    ('no_such_law', 'is not registered'),
])
def test_a_tire_file_naming_code_is_refused_even_with_the_package_installed(plugin, name, words):
    bad = write_tire(plugin['root'] / 'bad.yaml', law=name)
    for verb in (['solve', '--omega', 30, '--deflection', 0.02],
                 ['build-table', '--out', plugin['root'] / 'never.npz']):
        done = tire_shell(plugin['env'], verb[0], '--tire', bad, *verb[1:])
        assert done.returncode == 2, done.stdout + done.stderr
        assert words in done.stderr and 'bad.yaml' in done.stderr and name in done.stderr
        assert 'Traceback' not in done.stderr
    assert not (plugin['root'] / 'never.npz').exists()


def test_wrong_parameters_are_refused_by_the_law(plugin):
    cases = [(write_tire(plugin['root'] / 'big_k.yaml', speed_coefficient_s_m=5.0),
              'loss.speed_coefficient_s_m'),
             (write_tire(plugin['root'] / 'no_c.yaml', viscous_c_bar=0.0),
              'speed_viscous needs loss.viscous_c_bar > 0')]
    for path, words in cases:
        done = tire_shell(plugin['env'], 'solve', '--tire', path, '--omega', 30,
                          '--deflection', 0.02)
        assert done.returncode == 2 and words in done.stderr and path.name in done.stderr, \
            done.stderr


TABLE = """
import json, sys
import numpy as np
from tire_shell_ros.model import solve
from tire_shell_ros.table import cache_path, TireTable
from tire_shell_ros.tire_file import load_tire
tire = load_tire(sys.argv[1])
table = TireTable.load(sys.argv[2], tire=tire)
rng = np.random.default_rng(3)
o = rng.uniform(*table.omega_range, 4000)
h = rng.uniform(0.005, table.deflection_range[1], 4000)
p = rng.uniform(*table.pressure_range, 4000)
ref, got = solve(tire, o, h, p), table.lookup(o, h, p)
other = load_tire(sys.argv[3])
print(json.dumps({'law': table.loss_law, 'loss': table.header['loss'],
                  'tire_law': table.tire.loss_law,
                  'drag_err': float(np.max(np.abs(got['drag_N'] - ref.drag_N)
                                           / np.maximum(5e-3 * np.abs(ref.drag_N), 0.5))),
                  'load_err': float(np.max(np.abs(got['load_N'] - ref.load_N)[ref.load_N > 0]
                                           / (5e-3 * ref.load_N[ref.load_N > 0]))),
                  'no_contact_ok': bool(np.all(got['load_N'][ref.load_N == 0] == 0)),
                  'cache': [str(cache_path(tire)), str(cache_path(other))]}))
"""


def test_the_table_is_built_for_the_law_and_keyed_by_its_parameters(plugin):
    out_file = plugin['root'] / 'speedy.npz'
    done = tire_shell(plugin['env'], 'build-table', '--tire', plugin['tire'], '--out', out_file,
                      '--quiet')
    assert done.returncode == 0, done.stdout + done.stderr
    other = write_tire(plugin['root'] / 'speedy_k3.yaml', speed_coefficient_s_m=0.03)
    out = child(TABLE, plugin['env'], plugin['tire'], out_file, other)
    assert out['law'] == out['tire_law'] == 'speed_viscous'
    assert out['loss'] == {'name': 'speed_viscous',
                           'parameters': {'speed_coefficient_s_m': K_S_M}}
    # The accuracy goal of the shipped tables (issue 4), on the plug-in's table.
    assert out['drag_err'] <= 1.0 and out['load_err'] <= 1.0 and out['no_contact_ok'], out
    # Same tire but for the law's parameter: another cache entry.
    assert out['cache'][0] != out['cache'][1]


def test_process_runs_the_law(plugin):
    out = plugin['root'] / 'processed'
    done = tire_shell(plugin['env'], 'process', SAMPLE, '-o', out, '--tire', plugin['tire'],
                      '--table', 'csv', '--quiet', '--json')
    assert done.returncode == 0, done.stdout + done.stderr
    assert json.loads(done.stdout)['loss_law'] == 'speed_viscous'
    with open(f'{out}.csv', newline='') as stream:
        rows = [row for row in csv.DictReader(stream) if row['wheel'] == 'fl']
    a0 = TIRE['shell']['outer_radius_m']
    rows = [r for r in rows if float(r['omega_rad_s']) * a0 > 5.0 and float(r['load_N']) > 0.0]
    rows = rows[::max(1, len(rows) // 40)]
    assert len(rows) > 10
    pick = [[float(r[k]) for r in rows] for k in ('omega_rad_s', 'deflection_m', 'pressure_Pa')]
    ref = solved(plugin, *pick)
    for row, drag, viscous in zip(rows, ref['drag'], ref['viscous_drag']):
        assert float(row['drag_N']) == pytest.approx(drag, rel=5e-3, abs=0.5)
        assert drag > viscous * (1.0 + 0.5 * K_S_M * float(row['omega_rad_s']) * a0)


OBSERVE = """
import json, sys
from tire_shell_ros.model import solve
from tire_shell_ros.model.groups import deflection_from_theta0
from tire_shell_ros.tire_file import load_tire
tire = load_tire(sys.argv[1])
points = [(v, t) for v in (5.0, 15.0, 25.0, 35.0) for t in (0.3, 0.4)]
print(json.dumps([[v, t, float(solve(tire, v / tire.outer_radius_m,
                                     deflection_from_theta0(tire, t)).drag_N)]
                  for v, t in points]))
"""


def test_fit_recovers_the_law_parameter_from_observations(plugin):
    made = child(OBSERVE, plugin['env'], plugin['tire'])
    start = write_tire(plugin['root'] / 'speedy_start.yaml', speed_coefficient_s_m=0.005)
    observations = {
        'name': 'k', 'tires': {'speedy': str(start)},
        'free': [{'key': 'loss.speed_coefficient_s_m', 'tires': ['speedy'],
                  'bounds': [0.0, 0.1]}],
        'observations': [{'tire': 'speedy', 'quantity': 'drag_N', 'speed_mps': v,
                          'theta0': t, 'value': drag, 'sigma': 0.01 * drag,
                          'loss': 'speed_viscous'} for v, t, drag in made],
    }
    path = plugin['root'] / 'observations.yaml'
    path.write_text(yaml.safe_dump(observations, sort_keys=False))
    done = tire_shell(plugin['env'], 'fit', path, '-o', plugin['root'] / 'fitted', '--json')
    assert done.returncode == 0, done.stdout + done.stderr
    result = json.loads(done.stdout)
    # {alias: {dotted key: value}}: the law's parameter fitted like any tire-file constant.
    assert result['parameters']['speedy']['loss.speed_coefficient_s_m'] == pytest.approx(
        K_S_M, rel=1e-6)
    fitted = yaml.safe_load(next((plugin['root'] / 'fitted').glob('*.yaml')).read_text())
    assert fitted['loss']['law'] == 'speed_viscous'
    assert fitted['loss']['speed_coefficient_s_m'] == pytest.approx(K_S_M, rel=1e-6)


NS = '/plug'
NODE = f'{NS}/tire_shell_node'


def test_a_live_node_runs_the_law(plugin):
    log_dir = temp_dir()
    node = start_node(log_dir, namespace=NS, env={'PYTHONPATH': plugin['env']['PYTHONPATH']},
                      params={'tire': str(plugin['tire']), 'table_load_timeout': 300.0})
    peer = Peer()
    speed = peer.publisher(Float64, f'{NS}/wheel_speed')
    deflection = peer.publisher(Float64, f'{NS}/deflection')
    wrenches = peer.collect(WrenchStamped, f'{NS}/tire_wrench')
    states = peer.collect(Float64MultiArray, f'{NS}/tire_state')
    try:
        assert peer.wait_for_graph(publishers=[speed, deflection],
                                   topics=[f'{NS}/tire_wrench'], timeout=120.0), node.output()
        assert peer.publish_until([(deflection, Float64(data=0.02)), (speed, Float64(data=120.0))],
                                  lambda: wrenches and states, 120.0), node.output()
        assert 'speed_viscous' in node.output()
        state = dict(zip(STATE_FIELDS, states[-1].data))
        ref = solved(plugin, [state['omega_rad_s']], [state['deflection_m']],
                     [state['pressure_Pa']])
        assert -wrenches[-1].wrench.force.x == pytest.approx(ref['drag'][0], rel=5e-3)
        assert ref['drag'][0] > 1.5 * ref['viscous_drag'][0]
    finally:
        peer.close()
        code = node.stop()
    assert code == 0, node.output()


def test_a_node_whose_tire_names_code_does_not_start(plugin):
    bad = write_tire(plugin['root'] / 'node_bad.yaml', law='speed_damping:SpeedViscousLaw')
    node = start_node(temp_dir(), namespace='/bad',
                      env={'PYTHONPATH': plugin['env']['PYTHONPATH']},
                      params={'tire': str(bad)})
    code = node.wait(timeout=120.0)
    text = node.output()
    assert code != 0, text
    assert 'speed_damping:SpeedViscousLaw' in text and 'node_bad.yaml' in text
    assert 'module or file path' in text and 'Traceback' not in text


FIGURE = """
import json, sys
from tire_shell_ros.figures import series
from tire_shell_ros.model import solve
from tire_shell_ros.tire_file import load_tire
tire = load_tire(sys.argv[1])
fig = series.loss_law_figure_data([tire], 4)
curve = next(s for s in fig.series if s.name == 'speedy speed_viscous')
omega = curve.x[-1] * series.MPH_mps / tire.outer_radius_m
drag = float(solve(tire, omega, series.deflection_m(tire), 24.0 * series.PSI_Pa).drag_N)
print(json.dumps({'names': [s.name for s in fig.series], 'y': float(curve.y[-1]),
                  'drag_lbf': drag / series.LBF_N}))
"""


def test_the_loss_law_figure_draws_the_tire_files_own_law(plugin):
    out = child(FIGURE, plugin['env'], plugin['tire'])
    assert {'speedy viscous', 'speedy structural', 'speedy combined',
            'speedy speed_viscous'} <= set(out['names'])
    assert out['y'] == pytest.approx(out['drag_lbf'], rel=1e-12)
