"""
The claims table (docs/claims.md): current, and each verdict backed by its own computation.

- The committed page is what ``tire-shell claims`` writes now from the committed observation
  file, fit record and tires (byte for byte).
- Every claim the page marks reproduced, with either constant set, is checked here again by a
  computation of this file (``model.solve`` and ``model.profiles`` directly, on grids of their
  own), not by the claims module's; every claim marked an inconsistency has the computation
  that shows it here. A claim marked so without a check here fails the guard test.
- The verb: --json, a page it did not write is not replaced, a stale fit record is refused.
"""

import json
import shutil

import numpy as np
import pytest
import yaml

from tire_shell_ros.claims import fits, page, record as rec
from tire_shell_ros.cli.main import main
from tire_shell_ros.model import free_wave, profiles, solve
from tire_shell_ros.model.contact_patch import plane_shape
from tire_shell_ros.model.groups import deflection_from_theta0, dimensionless_groups
from tire_shell_ros.model.units import MPH_mps, PSI_Pa
from tire_shell_ros.tire_file import load_tire

THETA0 = 0.375
P24, P40 = 24.0 * PSI_Pa, 40.0 * PSI_Pa
# The speed grid of this file's own crossings and peaks [m/s]: 0.005 m/s steps to 150 m/s.
GRID_MPS = np.linspace(0.005, 150.0, 30000)
# The rolling limit of the structural law (a speed above rest) [rad/s].
ROLLING_RAD_S = 1e-6


@pytest.fixture(scope='module')
def report(source_root):
    return page.build(source_root / 'config')


@pytest.fixture(scope='module')
def pairs(report):
    return {name: (tires['bias'], tires['belted']) for name, tires in report.sets.items()}


@pytest.fixture(scope='module')
def observations(source_root):
    with open(source_root / 'config' / 'observations' / 'report.yaml') as stream:
        return yaml.safe_load(stream)


def at(tire, speed_mph, pressure_Pa=P24, loss='viscous', theta0=THETA0):
    """Solve one tire at speeds [mph] (structural 0 mph: rest) at θ0."""
    omega = np.asarray(speed_mph, dtype=float) * MPH_mps / tire.outer_radius_m
    return solve(tire, omega, float(deflection_from_theta0(tire, theta0)), pressure_Pa,
                 loss=loss)


def first_crossing(x, a, b):
    """First x where b - a changes sign, linearly interpolated."""
    gap = np.asarray(b) - np.asarray(a)
    (i,) = np.flatnonzero(np.sign(gap[:-1]) != np.sign(gap[1:]))[:1]
    return float(x[i] - gap[i] * (x[i + 1] - x[i]) / (gap[i + 1] - gap[i]))


def pressure_profile(tire, speed_mph, loss, n=2001):
    """(x [m], p [Pa]) over the patch from model.profiles, aft edge to forward edge."""
    omega = speed_mph * MPH_mps / tire.outer_radius_m
    sol = at(tire, speed_mph, loss=loss)
    H = float(deflection_from_theta0(tire, THETA0))
    theta = np.concatenate([np.linspace(-float(sol.theta_aft[()]), -1e-12, n),
                            np.linspace(0.0, float(sol.theta_fwd[()]), n)])
    p, x = profiles.contact_pressure(tire, omega, H, P24, theta, loss=loss)
    return x, p


# --- the page is current ----------------------------------------------------------------------

def test_committed_page_is_what_the_code_writes(report, source_root):
    committed = (source_root / 'docs' / 'claims.md').read_text(encoding='utf-8')
    assert page.markdown(report) == committed, (
        'docs/claims.md is not the current output: run `tire-shell claims -o docs/claims.md` '
        '(and `--refit --config config` if report.yaml or the model changed)')


def test_the_shipped_fit_is_the_record_s_best_and_report_yaml_frees_it(report, observations,
                                                                       source_root):
    best = fits.best_fit(report.record)
    assert best['cost'] == min(f['cost'] for f in report.record['fits'])
    assert [entry['key'] for entry in observations['free']] == best['free']
    for tire in report.sets[rec.FITTED].values():
        document = yaml.safe_load((source_root / 'config' / 'tires' /
                                   f'{tire.name}.yaml').read_text())
        assert document['shell']['youngs_modulus_Pa'] == best['x'][0]
        assert document['loss']['structural_g'] == best['x'][1]
        assert 'tire-shell fit' in document['provenance']


def test_fitting_report_yaml_again_gives_the_shipped_tires(source_root, report):
    """The one fit of this file: `tire-shell fit report.yaml` reproduces the shipped values."""
    from tire_shell_ros.fit.observations import load_observations
    from tire_shell_ros.fit.solver import fit

    result = fit(load_observations(source_root / 'config' / 'observations' / 'report.yaml'))
    best = fits.best_fit(report.record)
    assert result.x == pytest.approx(best['x'], rel=1e-6)
    assert result.cost == pytest.approx(best['cost'], rel=1e-6)
    assert all(s > 0.0 for s in result.std_x)


# --- the shipped report-fit tires: the numbers ----------------------------------------

@pytest.mark.parametrize('base, report_psi', [('bias_ply_7.50x14', 28.5),
                                              ('belted_7.50x14', 25.5)])
def test_report_fit_static_maximum_pressure_within_5_percent(base, report_psi):
    tire = load_tire(f'{base}_report_fit')
    value_psi = float(at(tire, 0.0).max_pressure_Pa) / PSI_Pa
    assert abs(value_psi / report_psi - 1.0) <= 0.05, value_psi
    printed_psi = float(at(load_tire(base), 0.0).max_pressure_Pa) / PSI_Pa
    assert abs(printed_psi / report_psi - 1.0) > abs(value_psi / report_psi - 1.0)


@pytest.mark.parametrize('pressure_psi, report_mph', [(24.0, 40.0), (40.0, 30.0)])
def test_report_fit_load_crossover_within_10_percent(pressure_psi, report_mph):
    bias, belted = (load_tire(f'{b}_report_fit') for b in ('bias_ply_7.50x14', 'belted_7.50x14'))
    v_mph = GRID_MPS / MPH_mps
    crossing = first_crossing(v_mph, at(bias, v_mph, pressure_psi * PSI_Pa).load_N,
                              at(belted, v_mph, pressure_psi * PSI_Pa).load_N)
    assert abs(crossing / report_mph - 1.0) <= 0.10, crossing


# --- every reproduced claim, computed here ---------------------------------------------------

def _quantity(observation, tires):
    """Return an observation's quantity from solve on this file's grid (not fit.quantities)."""
    names = observation.get('tires') or [observation['tire']]
    loss = observation.get('loss', 'viscous')
    p = observation['pressure_Pa']

    def values(tire, of, speeds_mps):
        sol = at(tire, np.asarray(speeds_mps) / MPH_mps, p, loss, observation['theta0'])
        return sol.theta_fwd + sol.theta_aft if of == 'patch_length_rad' else getattr(sol, of)

    if observation['quantity'] == 'crossover_speed_mps':
        a, b = (tires[n] for n in names)
        return first_crossing(GRID_MPS, values(a, observation['of'], GRID_MPS),
                              values(b, observation['of'], GRID_MPS))
    if observation['quantity'] == 'peak_speed_mps':
        return float(GRID_MPS[np.argmax(values(tires[names[0]], observation['of'], GRID_MPS))])
    return float(values(tires[names[0]], observation['quantity'],
                        [observation['speed_mps']])[0])


def check_quoted(index):
    def check(bias, belted, observations):
        observation = observations['observations'][index]
        value = _quantity(observation, {'bias': bias, 'belted': belted})
        assert abs(value - observation['value']) <= (rec.REPRODUCED_WITHIN_SIGMA
                                                     * observation['sigma']), value
    return check


def check_omega_per_mph(bias, belted, _obs):
    assert {round(MPH_mps / t.outer_radius_m, 2) for t in (bias, belted)} == {1.32}


def check_belted_growth(bias, belted, _obs):
    for p in (P24, P40):
        sol = at(belted, [0.0, 120.0], p)
        d_fwd, d_aft = np.diff(sol.theta_fwd)[0], np.diff(sol.theta_aft)[0]
        assert d_fwd > d_aft > 0.0


def check_pressure_longer(bias, belted, _obs):
    v = np.arange(0.0, 121.0, 5.0)
    for tire in (bias, belted):
        low, high = at(tire, v, P24), at(tire, v, P40)
        gap = (high.theta_fwd + high.theta_aft) - (low.theta_fwd + low.theta_aft)
        assert gap[0] == 0.0 and np.all(gap[1:] > 0.0)


def check_pressure_more_drag(bias, belted, _obs):
    v = np.arange(5.0, 121.0, 5.0)
    for tire in (bias, belted):
        assert np.all(at(tire, v, P40).drag_N > at(tire, v, P24).drag_N)


def check_belted_more_drag(bias, belted, _obs):
    v = np.arange(5.0, 121.0, 5.0)
    for p in (P24, P40):
        assert np.all(at(belted, v, p).drag_N > at(bias, v, p).drag_N)


def check_under_40_psi(bias, belted, _obs):
    v = np.arange(0.0, 60.5, 0.5)
    for tire in (bias, belted):
        assert np.all(at(tire, v).max_pressure_Pa < 40.0 * PSI_Pa)


def _static_or_100(bias, belted, speed):
    b, r = at(bias, speed), at(belted, speed)
    return ((b.theta_fwd + b.theta_aft, r.theta_fwd + r.theta_aft),
            (b.max_pressure_Pa, r.max_pressure_Pa), (b.load_N, r.load_N))


def check_static(bias, belted, _obs):
    for bias_value, belted_value in _static_or_100(bias, belted, 0.0):
        assert bias_value > belted_value


def check_reversal(bias, belted, _obs):
    for bias_value, belted_value in _static_or_100(bias, belted, 100.0):
        assert bias_value < belted_value


def check_rectangles(bias, belted, _obs):
    for tire in (bias, belted):
        sol = at(tire, 0.0)
        assert sol.theta_fwd == sol.theta_aft
        x, p = pressure_profile(tire, 0.0, 'viscous')
        fill = np.trapezoid(p, x) / (p.max() * (x[-1] - x[0]))
        assert fill >= 0.85


def check_forward(bias, belted, _obs):
    for tire in (bias, belted):
        x, p = pressure_profile(tire, 100.0, 'viscous')
        assert np.trapezoid(x * p, x) > 0.0                   # centre of pressure ahead
        _x, p_rest = pressure_profile(tire, 0.0, 'viscous')
        assert p.max() - P24 > p_rest.max() - P24


def check_d_drops(bias, belted, _obs):
    for tire in (bias, belted):
        small = -np.log(tire.weak_decay_threshold) / np.pi
        d20, d100 = at(tire, [20.0, 100.0]).decay_d
        assert d20 > small > d100


def check_b_fwd_rises(bias, belted, _obs):
    for tire in (bias, belted):
        assert np.all(np.diff(at(tire, np.arange(0.0, 121.0, 1.0)).wavenumber_fwd) > 0.0)


def check_deflection_free(bias, belted, _obs):
    v = np.arange(0.0, 121.0, 10.0)
    for tire in (bias, belted):
        runs = [at(tire, v, p, theta0=t0) for t0 in (0.3, 0.5) for p in (P24, P40)]
        for field in ('decay_d', 'wavenumber_fwd', 'wavenumber_aft'):
            for run in runs[1:]:
                np.testing.assert_array_equal(getattr(run, field), getattr(runs[0], field))


def _structural(tire, speed_mph):
    omega = np.where(np.asarray(speed_mph) > 0.0,
                     np.asarray(speed_mph, dtype=float) * MPH_mps / tire.outer_radius_m,
                     ROLLING_RAD_S)
    return solve(tire, omega, float(deflection_from_theta0(tire, THETA0)), P24,
                 loss='structural')


def check_patch(bias, belted, _obs):
    growth = {}
    for tire in (bias, belted):
        rest, rolling = at(tire, 0.0, loss='structural'), _structural(tire, [0.0, 120.0])
        assert rest.theta_fwd == rest.theta_aft
        assert rolling.theta_fwd[0] > rolling.theta_aft[0]    # moved forward on rolling
        length = rolling.theta_fwd + rolling.theta_aft
        growth[tire.name] = length[1] / length[0] - 1.0
    assert 0.0 < growth[bias.name] < growth[belted.name]


def check_load_rates(bias, belted, _obs):
    gain = {t.name: float(np.diff(_structural(t, [0.0, 120.0]).load_N)[0])
            for t in (bias, belted)}
    assert gain[belted.name] > gain[bias.name] > 0.0


def check_bias_dip(bias, belted, _obs):
    rest, at20, at40 = at(bias, [0.0, 20.0, 40.0], loss='structural').load_N
    assert at20 < rest and at40 > at20


def check_drag_peak(bias, belted, _obs):
    v = np.arange(0.0, 121.0, 20.0)
    for tire in (bias, belted):
        assert v[np.argmax(at(tire, v, loss='structural').drag_N)] == 20.0


def check_pressure_grows(bias, belted, _obs):
    v = np.arange(0.0, 121.0, 1.0)
    gain = {}
    for tire in (bias, belted):
        p_max = _structural(tire, v).max_pressure_Pa
        assert np.all(np.diff(p_max) > 0.0)
        gain[tire.name] = p_max[-1] - p_max[0]
    assert gain[belted.name] > gain[bias.name]


def check_exceeds(bias, belted, _obs):
    xb, pb = pressure_profile(bias, 100.0, 'structural')
    xr, pr = pressure_profile(belted, 100.0, 'structural')
    common = np.linspace(max(xb[0], xr[0]), min(xb[-1], xr[-1]), 1001)
    assert np.mean(np.interp(common, xr, pr) / np.interp(common, xb, pb)) >= 1.10
    assert xr[-1] - xr[0] > xb[-1] - xb[0]
    loads = at(bias, 100.0, loss='structural').load_N, at(belted, 100.0, loss='structural').load_N
    assert loads[1] > loads[0]


REPRODUCED_CHECKS = {
    **{f'quoted_{i}': check_quoted(i) for i in range(11)},
    'omega_per_mph': check_omega_per_mph,
    'fig05_belted_growth': check_belted_growth,
    'fig05_pressure_longer': check_pressure_longer,
    'fig07_pressure_more_drag': check_pressure_more_drag,
    'fig07_belted_more_drag': check_belted_more_drag,
    'fig08_under_40_psi': check_under_40_psi,
    'fig09_static_bias_longer_higher': check_static,
    'fig09_100mph_reversal': check_reversal,
    'fig09_static_rectangles': check_rectangles,
    'fig09_100mph_forward': check_forward,
    'fig10_d_drops': check_d_drops,
    'fig10_b_fwd_rises': check_b_fwd_rises,
    'waves_independent_of_deflection': check_deflection_free,
    'fig11_patch': check_patch,
    'fig12_load_rates': check_load_rates,
    'fig12_bias_dip': check_bias_dip,
    'fig13_drag_peak': check_drag_peak,
    'fig14_pressure_grows': check_pressure_grows,
    'fig15_belted_exceeds': check_exceeds,
}


# --- every inconsistency, its computation here ------------------------------------------------

def check_eq38(bias, belted, _obs):
    """Eq. 38's cubic in d² has three real roots, one positive: none is complex."""
    for tire in (bias, belted):
        for v in np.arange(10.0, 121.0, 10.0):
            g = dimensionless_groups(tire, v * MPH_mps / tire.outer_radius_m, P24)
            WA, CWA = float(g['WA']), float(g['CWA'])
            roots = np.roots([-4.0, -2.0 * (2.0 + WA),
                              1.0 + tire.KA - WA - (2.0 + WA) ** 2 / 4.0, (CWA / 4.0) ** 2])
            assert np.all(np.abs(roots.imag) < 1e-9 * np.abs(roots).max())
            assert sorted(np.sign(roots.real)) == [-1.0, -1.0, 1.0]


def _free_level(tire, datum):
    g = dimensionless_groups(tire, 0.0, P24)
    level = (free_wave.inflated_particular_solution if datum == 'inflated'
             else free_wave.particular_solution)
    return float(level(g['WA'], tire.KA, g['PA']))


def _free_derivatives(tire, datum):
    """Z'' and z''' of the static free shell at the forward edge, by finite differences."""
    sol = at(tire, 0.0)
    edge, d, b = float(sol.theta_fwd), float(sol.decay_d), float(sol.wavenumber_fwd)
    cos0 = np.cos(THETA0)
    z_p = _free_level(tire, datum)
    S, K = free_wave.edge_constants(edge, cos0, d, b, z_p)
    h = 1e-3
    s = np.arange(5) * h                                   # one-sided, from the edge outward
    z = free_wave.free_shape(s, d, b, S, K, z_p)
    z2 = (2 * z[0] - 5 * z[1] + 4 * z[2] - z[3]) / h**2
    z3 = (-5 * z[0] + 18 * z[1] - 24 * z[2] + 14 * z[3] - 3 * z[4]) / (2 * h**3)
    return edge, z2, z3


def check_moment(bias, belted, _obs):
    """At rest the bending moment jumps by more than the patch's own moment at the edge."""
    for tire in (bias, belted):
        edge, free2, _free3 = _free_derivatives(tire, 'inflated')
        z0, _z1, z2, _z3, _z4, _z5 = plane_shape(edge, np.cos(THETA0))
        assert abs((free2 - z2) / (z0 + z2)) > 1.0


def check_shear(bias, belted, _obs):
    """Eq. 46 as printed: static edge shear over half the load; the consistent datum: small."""
    for tire, small in ((bias, 0.01), (belted, 0.06)):
        sol = at(tire, 0.0)
        assert abs(float(sol.shear_fwd_N)) < small * float(sol.load_N)
        edge, _free2, free3 = _free_derivatives(tire, 'printed')
        _z0, _z1, _z2, z3, _z4, _z5 = plane_shape(edge, np.cos(THETA0))
        printed = tire.shear_scale_N * (free3 - z3)
        assert printed < -0.5 * float(sol.load_N)
        _edge, _f2, consistent3 = _free_derivatives(tire, 'inflated')
        assert tire.shear_scale_N * (consistent3 - z3) == pytest.approx(float(sol.shear_fwd_N),
                                                                        rel=1e-3, abs=0.5)


def check_belted_lower(bias, belted, _obs):
    """
    Fig. 13 with one g for both: the belted drag is the larger at low speed.

    It is below the bias ply's at every speed only from a g that makes the structural drag
    more than twice the viscous one (section VII: "approximately the same magnitude").
    """
    v = np.arange(1.0, 121.0, 1.0)

    def lower_everywhere(g):
        b, r = (t.replace(structural_g=g) for t in (bias, belted))
        return bool(np.all(at(r, v, loss='structural').drag_N
                           < at(b, v, loss='structural').drag_N))

    grid = np.arange(0.02, 1.005, 0.02)
    first = next(g for g in grid if lower_everywhere(g))
    b = bias.replace(structural_g=first)
    assert at(b, 20.0, loss='structural').drag_N > 2.0 * at(bias, 20.0).drag_N
    assert not lower_everywhere(bias.structural_g)
    gap = at(belted, v, loss='structural').drag_N - at(bias, v, loss='structural').drag_N
    assert gap[0] > 0.0 > gap[-1]


INCONSISTENCY_CHECKS = {
    'eq38_roots': check_eq38,
    'bending_moment_mismatch': check_moment,
    'static_edge_shear': check_shear,
    'fig13_belted_lower_drag': check_belted_lower,
}


def test_every_reproduced_or_inconsistent_claim_has_its_check_here(report):
    missing = [(claim.key, name) for claim in report.claims() for name in rec.CONSTANT_SETS
               if (claim.verdict(name) == rec.REPRODUCED and claim.key not in REPRODUCED_CHECKS)
               or (claim.verdict(name) == rec.INCONSISTENT
                   and claim.key not in INCONSISTENCY_CHECKS)]
    assert not missing, f'claims without their check in test_claims.py: {missing}'


def _run_checks(report, pairs, observations, key, checks, verdict):
    claim = next((c for c in report.claims() if c.key == key), None)
    assert claim is not None, f'no claim {key} on the page any more: drop its check'
    sets = [name for name in rec.CONSTANT_SETS if claim.verdict(name) == verdict]
    assert sets, f'{key} is {verdict} with no constant set now: drop its check'
    for name in sets:
        checks[key](*pairs[name], observations)


@pytest.mark.parametrize('key', sorted(REPRODUCED_CHECKS))
def test_reproduced_claim(key, report, pairs, observations):
    _run_checks(report, pairs, observations, key, REPRODUCED_CHECKS, rec.REPRODUCED)


@pytest.mark.parametrize('key', sorted(INCONSISTENCY_CHECKS))
def test_inconsistency(key, report, pairs, observations):
    _run_checks(report, pairs, observations, key, INCONSISTENCY_CHECKS, rec.INCONSISTENT)


# --- the verb -------------------------------------------------------------------------------

def test_json_lists_every_claim_with_both_sets(source_root, capsys):
    assert main(['claims', '--config', str(source_root / 'config'), '--json']) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out['constant_sets']) == set(rec.CONSTANT_SETS)
    assert len(out['claims']) > 30
    for claim in out['claims']:
        assert set(claim['findings']) == set(rec.CONSTANT_SETS)
        assert all(f['verdict'] in rec.VERDICTS for f in claim['findings'].values())
    assert out['fits']['best'] in {f['symbol'] for f in out['fits']['fits']}


def test_a_page_it_did_not_write_is_not_replaced(source_root, tmp_path, capsys):
    target = tmp_path / 'notes.md'
    target.write_text('my notes\n')
    assert main(['claims', '--config', str(source_root / 'config'), '-o', str(target)]) == 2
    assert 'not written by tire-shell claims' in capsys.readouterr().err
    assert target.read_text() == 'my notes\n'


def test_a_stale_fit_record_is_refused(source_root, tmp_path, capsys):
    config = tmp_path / 'config'
    shutil.copytree(source_root / 'config' / 'observations', config / 'observations')
    shutil.copytree(source_root / 'config' / 'tires', config / 'tires')
    with open(config / 'observations' / 'report.yaml', 'a') as stream:
        stream.write('# edited\n')
    assert main(['claims', '--config', str(config)]) == 2
    assert 'fitted to another version of report.yaml' in capsys.readouterr().err


def test_refit_needs_a_named_config_dir(capsys):
    assert main(['claims', '--refit']) == 2
    assert '--config DIR' in capsys.readouterr().err
