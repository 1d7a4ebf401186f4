"""
``tire-shell fit``: constants recovered from the model's own numbers, warnings, bad input.

The synthetic observations are made with ``model.solve`` directly (and crossovers by a dense
scan of it), not with ``fit.quantities``, so the fit is checked against the model, not against
itself.
"""

import contextlib
import io
import json
import math
import re
import subprocess

import numpy as np
import pytest
import yaml

from tire_shell_ros.cli.main import main
from tire_shell_ros.fit import quantities as q
from tire_shell_ros.fit.observations import load_observations
from tire_shell_ros.fit.output import write_fitted_tires
from tire_shell_ros.fit.solver import fit
from tire_shell_ros.model import solve
from tire_shell_ros.model.units import MPH_mps, PSI_Pa
from tire_shell_ros.tire_file import load_tire, tire_to_dict

BIAS, BELTED = 'bias_ply_7.50x14', 'belted_7.50x14'
THETA0 = 0.375
THICKNESS_FACTOR = 0.87
H_BASE_m = 0.0381                       # the shipped tires' h = 1.50 in
DENSE_POINTS = 30001


def deflection(tire, theta0=THETA0):
    return tire.outer_radius_m * (1.0 - math.cos(theta0))


def field(solution, of):
    if of == 'patch_length_rad':
        return solution.theta_fwd + solution.theta_aft
    return getattr(solution, of)


def dense_crossover(tire_a, tire_b, of, pressure_Pa, top_mps=150.0):
    """First sign change of of(b) - of(a) on a dense speed grid, linearly interpolated."""
    speeds = np.linspace(1e-4 * top_mps, top_mps, DENSE_POINTS)
    gap = (field(solve(tire_b, speeds / tire_b.outer_radius_m, deflection(tire_b),
                       pressure_Pa), of)
           - field(solve(tire_a, speeds / tire_a.outer_radius_m, deflection(tire_a),
                         pressure_Pa), of))
    k = int(np.nonzero(np.sign(gap[:-1]) != np.sign(gap[1:]))[0][0])
    return float(speeds[k] - gap[k] * (speeds[k + 1] - speeds[k]) / (gap[k + 1] - gap[k]))


def dense_peak(tire, of, top_mps=150.0):
    """Argmax of ``of`` on a dense speed grid, refined by the parabola through 3 points."""
    speeds = np.linspace(1e-4 * top_mps, top_mps, DENSE_POINTS)
    values = field(solve(tire, speeds / tire.outer_radius_m, deflection(tire)), of)
    k = int(np.nanargmax(values))
    y0, y1, y2 = values[k - 1:k + 2]
    step = speeds[1] - speeds[0]
    return float(speeds[k] + 0.5 * step * (y0 - y2) / (y0 - 2.0 * y1 + y2))


def truth_tires():
    return {alias: load_tire(name).replace(thickness_m=H_BASE_m * THICKNESS_FACTOR)
            for alias, name in (('bias', BIAS), ('belted', BELTED))}


def point_observation(alias, tire, quantity, speed_mps, pressure_Pa, rel_sigma=0.01):
    value = float(getattr(solve(tire, speed_mps / tire.outer_radius_m, deflection(tire),
                                pressure_Pa), quantity))
    return {'tire': alias, 'quantity': quantity, 'speed_mps': speed_mps, 'theta0': THETA0,
            'pressure_Pa': pressure_Pa, 'value': value, 'sigma': rel_sigma * value,
            'source': 'model, h x 0.87'}


def synthetic_document():
    """Max pressures, loads and two load crossovers of both tires with h x 0.87."""
    truth = truth_tires()
    observations = []
    for alias, tire in truth.items():
        for psi in (24.0, 40.0):
            observations.append(point_observation(alias, tire, 'max_pressure_Pa', 0.0,
                                                  psi * PSI_Pa))
        observations.append(point_observation(alias, tire, 'load_N', 20.0, 24.0 * PSI_Pa))
    for psi in (24.0, 40.0):
        speed = dense_crossover(truth['bias'], truth['belted'], 'load_N', psi * PSI_Pa)
        observations.append({'tires': ['bias', 'belted'], 'quantity': 'crossover_speed_mps',
                             'of': 'load_N', 'theta0': THETA0, 'pressure_Pa': psi * PSI_Pa,
                             'value': speed, 'sigma': 0.5, 'source': 'dense scan'})
    return {'name': 'synth', 'tires': {'bias': BIAS, 'belted': BELTED},
            'free': [{'key': 'shell.thickness_m', 'tires': ['bias', 'belted'],
                      'bounds': [0.02, 0.06]}],
            'observations': observations}


def write(path, document):
    path.write_text(yaml.safe_dump(document, sort_keys=False))
    return path


@pytest.fixture(scope='module')
def synthetic(tmp_path_factory):
    folder = tmp_path_factory.mktemp('fit')
    return write(folder / 'synth.yaml', synthetic_document())


def run_in_process(capsys, *args):
    code = main(['fit', *map(str, args)])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


@pytest.fixture(scope='module')
def fitted(synthetic, tmp_path_factory):
    """Return the --json output of the synthetic fit (run in this process) and its folder."""
    out_dir = tmp_path_factory.mktemp('fitted')
    buffer = io.StringIO()
    with contextlib.redirect_stdout(buffer):
        code = main(['fit', str(synthetic), '-o', str(out_dir), '--json'])
    assert code == 0
    return json.loads(buffer.getvalue()), out_dir


def test_the_fit_recovers_the_changed_thickness_with_a_standard_error(fitted):
    result, _out_dir = fitted
    truth = H_BASE_m * THICKNESS_FACTOR
    for alias in ('bias', 'belted'):
        value = result['parameters'][alias]['shell.thickness_m']
        assert abs(value / truth - 1.0) < 1e-3
        se = result['std'][alias]['shell.thickness_m']
        assert 0.0 < se < 0.01 * truth
    assert result['correlation'] == {'keys': ['shell.thickness_m'], 'matrix': [[1.0]]}
    assert [r['index'] for r in result['residuals']] == list(range(8))
    assert all(abs(r['normalized']) < 0.01 for r in result['residuals'])
    assert result['cost'] < 1e-4
    assert result['warnings'] == []


def test_the_standard_error_is_inv_jtj_of_the_sigma_normalized_residuals(fitted, synthetic):
    # Independently: one free value, so se = 1 / sqrt(sum_i (d r_i / d h)^2), r_i = (f - y)/s,
    # with the derivatives by central differences of model.solve and the dense-scan crossover.
    result, _out_dir = fitted
    h = result['parameters']['bias']['shell.thickness_m']
    document = yaml.safe_load(synthetic.read_text())
    step = 1e-5 * h
    sums = 0.0
    for observation in document['observations']:
        values = []
        for trial in (h - step, h + step):
            tires = {alias: load_tire(name).replace(thickness_m=trial)
                     for alias, name in document['tires'].items()}
            if observation['quantity'] == 'crossover_speed_mps':
                values.append(dense_crossover(tires['bias'], tires['belted'], 'load_N',
                                              observation['pressure_Pa']))
            else:
                tire = tires[observation['tire']]
                values.append(float(getattr(solve(
                    tire, observation['speed_mps'] / tire.outer_radius_m, deflection(tire),
                    observation['pressure_Pa']), observation['quantity'])))
        sums += ((values[1] - values[0]) / (2.0 * step) / observation['sigma'])**2
    assert result['std']['bias']['shell.thickness_m'] == pytest.approx(1.0 / math.sqrt(sums),
                                                                       rel=1e-3)


def test_the_written_tires_load_and_reproduce_the_fitted_values(fitted, synthetic):
    result, out_dir = fitted
    paths = result['files']
    assert sorted(paths) == ['belted', 'bias']
    for alias, base_name in (('bias', BIAS), ('belted', BELTED)):
        path = out_dir / f'{base_name}_synth.yaml'
        assert paths[alias] == str(path)
        tire = load_tire(str(path))
        base = load_tire(base_name)
        assert tire.name == f'{base_name}_synth'
        assert tire.thickness_m == result['parameters'][alias]['shell.thickness_m']
        assert tire.replace(name=base.name, thickness_m=base.thickness_m) == base
        text = path.read_text()
        assert '# b_w = 4.625 in' in text                   # the base file's comments stay
        assert 'fitted (base 0.0381: h = 1.50 in)' in text
        provenance = yaml.safe_load(text)['provenance']
        assert 'synth' in provenance and 'shell.thickness_m' in provenance
        assert 'cost' in provenance
    tires = {'bias': load_tire(paths['bias']), 'belted': load_tire(paths['belted'])}
    for record, observation in zip(result['residuals'],
                                   load_observations(synthetic).observations):
        value = q.quantity_value(observation.quantity,
                                 [tires[a] for a in observation.aliases], observation.point,
                                 of=observation.of)
        assert value == pytest.approx(record['fitted'], rel=1e-12)


def test_a_users_flow_style_tire_file_is_fitted_and_written_loadable(tmp_path):
    base = load_tire(BIAS)
    user = tmp_path / 'mine.yaml'
    user.write_text(json.dumps(tire_to_dict(base.replace(name='mine'))))     # JSON is YAML
    truth = base.replace(thickness_m=0.035)
    document = {'name': 'flow', 'tires': {'mine': str(user)},
                'free': [{'key': 'shell.thickness_m', 'tires': ['mine'], 'bounds': [0.02, 0.06]}],
                'observations': [point_observation('mine', truth, 'max_pressure_Pa', 0.0,
                                                   24 * PSI_Pa)]}
    result = fit(load_observations(write(tmp_path / 'flow.yaml', document)))
    paths = write_fitted_tires(result, tmp_path / 'out')
    tire = load_tire(str(paths['mine']))
    assert paths['mine'].name == 'mine_flow.yaml' and tire.name == 'mine_flow'
    assert tire.thickness_m == result.parameters['mine']['shell.thickness_m']
    assert tire.thickness_m == pytest.approx(0.035, rel=1e-6)
    assert tire.replace(name='mine', thickness_m=base.thickness_m) == base.replace(name='mine')


def test_the_cli_prints_progress_and_tables_and_keeps_existing_files(synthetic, tmp_path,
                                                                      venv_bin):
    def run(*extra):
        return subprocess.run([str(venv_bin / 'tire-shell'), 'fit', str(synthetic), '-o',
                               str(tmp_path), *extra], capture_output=True, text=True,
                              timeout=120)

    done = run()
    assert done.returncode == 0, done.stderr
    assert 'iteration 1: cost' in done.stdout
    assert 'fitted values (synth), +- one standard error:' in done.stdout
    assert 'crossover_speed_mps of load_N' in done.stdout
    first = (tmp_path / f'{BIAS}_synth.yaml').read_text()
    again = run()
    assert again.returncode == 2
    assert f'{tmp_path / (BIAS + "_synth.yaml")} exists' in again.stderr
    assert 'iteration' not in again.stdout                   # refused before fitting
    assert (tmp_path / f'{BIAS}_synth.yaml').read_text() == first
    assert run('--overwrite').returncode == 0


def test_static_pressures_alone_cannot_tell_E_from_h(tmp_path):
    # At rest WA = CWA = 0, PA ∝ 1/(E·h³) and the shell term of the pressure ∝ E·h³.
    truth = load_tire(BIAS).replace(thickness_m=H_BASE_m * THICKNESS_FACTOR)
    observations = [point_observation('bias', truth, 'max_pressure_Pa', 0.0, psi * PSI_Pa)
                    for psi in (24.0, 32.0, 40.0)]
    document = {'name': 'eh', 'tires': {'bias': BIAS},
                'free': [{'key': 'shell.thickness_m', 'tires': ['bias'], 'bounds': [0.02, 0.06]},
                         {'key': 'shell.youngs_modulus_Pa', 'tires': ['bias'],
                          'bounds': [5e6, 5e7]}],
                'observations': observations}
    result = fit(load_observations(write(tmp_path / 'eh.yaml', document)))
    h, E = result.x
    assert E * h**3 == pytest.approx(truth.youngs_modulus_Pa * truth.thickness_m**3, rel=1e-6)
    assert result.correlation[0, 1] < -0.95
    assert any('shell.thickness_m and shell.youngs_modulus_Pa are not told apart' in w
               for w in result.warnings)


def test_a_loss_parameter_is_a_key_like_any_other(tmp_path):
    truth = load_tire(BIAS).replace(viscous_c_bar=0.2)
    document = {'name': 'loss', 'tires': {'bias': BIAS},
                'free': [{'key': 'loss.viscous_c_bar', 'tires': ['bias'], 'bounds': [0.0, 1.0]}],
                'observations': [point_observation('bias', truth, 'drag_N', speed, 24 * PSI_Pa)
                                 for speed in (10.0, 20.0)]}
    result = fit(load_observations(write(tmp_path / 'loss.yaml', document)))
    assert result.parameters['bias']['loss.viscous_c_bar'] == pytest.approx(0.2, rel=1e-6)


def test_unreachable_and_uncomputable_observations_are_named(tmp_path):
    base = load_tire(BIAS)
    reachable = point_observation('bias', base, 'max_pressure_Pa', 0.0, 24 * PSI_Pa)
    too_high = dict(reachable, value=2.0 * reachable['value'], source='too high')
    never = {'tires': ['bias', 'belted'], 'quantity': 'crossover_speed_mps', 'of': 'KA',
             'theta0': THETA0, 'value': 10.0, 'sigma': 1.0, 'source': 'no crossing'}
    document = {'name': 'bad', 'tires': {'bias': BIAS, 'belted': BELTED},
                'free': [{'key': 'shell.thickness_m', 'tires': ['bias'],
                          'bounds': [0.03, 0.04]}],
                'observations': [too_high, never]}
    result = fit(load_observations(write(tmp_path / 'bad.yaml', document)))
    assert result.x[0] == pytest.approx(0.04)
    text = '\n'.join(result.warnings)
    assert ('shell.thickness_m ended at its upper bound 0.04: no value within the bounds '
            'reaches observations[0] (max_pressure_Pa, bias, too high)') in text
    assert 'observations[1] (crossover_speed_mps of KA, bias/belted, no crossing) cannot be ' \
           'computed' in text
    assert result.residuals[1].fitted is None


def test_crossover_and_peak_speeds_match_a_dense_scan():
    bias, belted = load_tire(BIAS), load_tire(BELTED)
    for psi in (24.0, 40.0):
        point = q.OperatingPoint(theta0=THETA0, pressure_Pa=psi * PSI_Pa)
        for of in ('load_N', 'patch_length_rad', 'max_pressure_Pa'):
            assert q.crossover_speed(bias, belted, of, point) == pytest.approx(
                dense_crossover(bias, belted, of, psi * PSI_Pa), abs=1e-4), (psi, of)
    point = q.OperatingPoint(theta0=THETA0)
    for tire in (bias, belted):
        assert q.peak_speed(tire, 'wavenumber_aft', point) == pytest.approx(
            dense_peak(tire, 'wavenumber_aft'), abs=1e-3)


# ---------------------------------------------------------------------------- bad input: exit 2
def small_document():
    return {'name': 'small', 'tires': {'bias': BIAS, 'belted': BELTED},
            'free': [{'key': 'shell.thickness_m', 'tires': ['bias', 'belted'],
                      'bounds': [0.02, 0.06]}],
            'observations': [{'tire': 'bias', 'quantity': 'max_pressure_Pa', 'speed_mps': 0.0,
                              'theta0': THETA0, 'value': 2.0e5, 'sigma': 3.0e3}]}


def with_observation(**changes):
    document = small_document()
    document['observations'][0].update(changes)
    for key, value in changes.items():
        if value is None:
            del document['observations'][0][key]
    return document


def with_free(**changes):
    document = small_document()
    document['free'][0].update(changes)
    return document


def crossover(**changes):
    entry = {'tires': ['bias', 'belted'], 'quantity': 'crossover_speed_mps', 'of': 'load_N',
             'theta0': THETA0, 'value': 20.0, 'sigma': 1.0}
    entry.update(changes)
    document = small_document()
    document['observations'] = [{k: v for k, v in entry.items() if v is not None}]
    return document


BAD = {
    'unknown key': (with_free(key='shell.thick'), "free[0].key: unknown key: 'shell.thick'"),
    'key not a number': (with_free(key='name'), "free[0].key: unknown key: 'name' in tire"),
    'unknown quantity': (with_observation(quantity='lod_N'),
                         "observations[0]: unknown quantity 'lod_N'"),
    'outside validity': (with_observation(speed_mps=200.0),
                         'observations[0]: the point (speed_mps 200'),
    'theta0 too large': (with_observation(theta0=1.4), 'outside the validity of tire bias'),
    'bounds exclude the start': (with_free(bounds=[0.05, 0.06]),
                                 'free[0].bounds: [0.05, 0.06] excludes the start value '
                                 'shell.thickness_m = 0.0381'),
    'bound makes no tire': (with_free(bounds=[0.0, 0.06]),
                            'free[0].bounds: bound 0 makes no tire'),
    'bounds reversed': (with_free(bounds=[0.06, 0.02]), 'free[0].bounds: lower 0.06'),
    'sigma zero': (with_observation(sigma=0.0), 'observations[0].sigma: must be > 0'),
    'sigma negative': (with_observation(sigma=-1.0), 'observations[0].sigma: must be > 0'),
    'missing value': (with_observation(value=None), 'observations[0]: missing field value'),
    'missing speed': (with_observation(speed_mps=None),
                      'observations[0]: missing field speed_mps or omega_rad_s'),
    'missing deflection': (with_observation(theta0=None),
                           'observations[0]: missing field theta0 or deflection_m'),
    'both speeds': (with_observation(omega_rad_s=1.0),
                    'observations[0]: give one of speed_mps or omega_rad_s'),
    'unknown field': (with_observation(sigmas=1.0), "observations[0]: unknown field 'sigmas'"),
    'unknown alias': (with_observation(tire='radial'),
                      "observations[0].tire: unknown tire alias 'radial'"),
    'unknown loss law': (with_observation(loss='sticky'), 'observations[0].loss: '),
    'value not a number': (with_observation(value='high'),
                           "observations[0].value: must be a number, got 'high'"),
    'crossover of one tire': (crossover(tires=['bias']),
                              'observations[0]: crossover_speed_mps compares 2 tire(s), got 1'),
    'crossover without of': (crossover(of=None), 'observations[0].of: crossover_speed_mps '
                                                 'needs `of`'),
    'crossover with a speed': (crossover(speed_mps=10.0),
                               'observations[0].speed_mps: crossover_speed_mps finds the speed'),
    'of on a point quantity': (with_observation(of='load_N'),
                               'observations[0].of: only crossover_speed_mps and '
                               'peak_speed_mps take `of`'),
    'nothing computable': (crossover(of='KA'), 'no observation can be computed with the start '
                                               'values: observations[0] (crossover_speed_mps of '
                                               'KA, bias/belted): KA of belted_7.50x14 does not '
                                               'cross'),
    'unknown tire': ({**small_document(), 'tires': {'bias': 'no_such_tire'}},
                     "tires.bias: unknown tire 'no_such_tire'"),
    'no free values': ({**small_document(), 'free': []}, 'free: must be a list of free values'),
    'name with a slash': ({**small_document(), 'name': '../x'},
                          "name: '../x' is not a plain name"),
    'unknown top field': ({**small_document(), 'observation': []},
                          "unknown field 'observation'"),
    'missing observations': ({k: v for k, v in small_document().items()
                              if k != 'observations'}, 'missing field observations'),
}


@pytest.mark.parametrize('case', sorted(BAD))
def test_bad_input_exits_2_naming_the_file_and_the_entry(case, tmp_path, capsys):
    document, expected = BAD[case]
    path = write(tmp_path / 'obs.yaml', document)
    code, out, err = run_in_process(capsys, path, '-o', tmp_path / 'out')
    assert code == 2
    assert err.startswith(f'tire-shell fit: error: {path}: '), err
    assert expected in err, err
    assert not (tmp_path / 'out').exists()


@pytest.mark.parametrize('text, expected', [
    ('name: [unclosed\n', 'cannot read the observation file: not valid YAML'),
    ('{"name": "j", "tires": {"bias": "bias_ply_7.50x14"}, "free": [{"key": "shell.thick", '
     '"tires": ["bias"], "bounds": [0.02, 0.06]}], "observations": []}',
     "free[0].key: unknown key: 'shell.thick'"),
])
def test_the_installed_script_refuses_bad_files_with_exit_2(text, expected, tmp_path, venv_bin):
    path = tmp_path / 'obs.yaml'
    path.write_text(text)
    done = subprocess.run([str(venv_bin / 'tire-shell'), 'fit', str(path), '-o',
                           str(tmp_path / 'out')], capture_output=True, text=True, timeout=60)
    assert done.returncode == 2
    assert done.stderr.startswith(f'tire-shell fit: error: {path}: ')
    assert expected in done.stderr
    assert 'Traceback' not in done.stderr


# ------------------------------------------------------------------------------- docs/fit.md
def test_the_docs_example_loads_and_its_numbers_are_the_conversions(source_root, tmp_path):
    text = (source_root / 'docs' / 'fit.md').read_text(encoding='utf-8')
    example = re.search(r'```yaml\n(.*?)```', text, flags=re.S).group(1)
    observation_set = load_observations(write(tmp_path / 'report.yaml', yaml.safe_load(example)))
    static_bias, static_belted, crossing = observation_set.observations
    assert static_bias.point.pressure_Pa == pytest.approx(24.0 * PSI_Pa, abs=0.005)
    assert static_bias.value == pytest.approx(28.5 * PSI_Pa, abs=0.5)
    assert static_belted.value == pytest.approx(25.5 * PSI_Pa, abs=0.05)
    assert static_bias.sigma == pytest.approx(0.5 * PSI_Pa, rel=0.01)
    assert crossing.value == pytest.approx(40.0 * MPH_mps, abs=0.005)
    assert crossing.quantity == q.CROSSOVER and crossing.aliases == ('bias', 'belted')


def test_the_docs_list_the_json_keys_the_cli_prints(source_root, fitted):
    text = (source_root / 'docs' / 'fit.md').read_text(encoding='utf-8')
    table = text.split('`--json` prints one object:')[1].split('\n\n')[1]
    documented = set()
    for line in table.splitlines()[2:]:
        documented |= set(re.findall(r'`(\w+)`', line.split('|')[1]))
    result, _out_dir = fitted
    assert documented == set(result)
    residual_line = next(line for line in table.splitlines() if line.startswith('| `residuals`'))
    assert set(re.findall(r'`(\w+)`', residual_line.split('|')[2])) == set(
        result['residuals'][0])
