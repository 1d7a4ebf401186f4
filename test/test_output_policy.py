"""
One output policy: what ``output_policy`` says holds in every place that says it.

Its scalar checks (the node's) and vectorized checks (``process``'s) agree, and the README's
bad-input table says what ``CONDITIONS`` says.
"""

import math
import re

from hypothesis import given, settings, strategies as st
import numpy as np
import pytest

from tire_shell_ros import output_policy as policy
from tire_shell_ros.model.flags import Flag
from tire_shell_ros.tire_file import load_tire

STALE_S = 0.5
floats = st.one_of(st.floats(allow_nan=True, allow_infinity=True, width=64),
                   st.floats(-0.01, 0.06), st.floats(-150.0, 150.0))
ages = st.sampled_from([0.0, 0.1, 0.49, 0.51, 3.0])
pressures = st.one_of(st.none(), st.tuples(st.one_of(st.floats(width=64),
                                                     st.floats(50_000.0, 400_000.0)), ages))
# omega, deflection (value, age) or none yet, pressure likewise, joint found, solved, flags,
# and whether the speed message / the deflection / the pressure in effect was malformed.
points = st.tuples(floats, st.one_of(st.none(), st.tuples(floats, ages)), pressures,
                   st.booleans(), st.booleans(), st.integers(0, 2047),
                   st.booleans(), st.booleans(), st.booleans())


def _scalar_level(vertical, omega, deflection, pressure, has_joint, solved, flags, s_bad, h_bad,
                  p_bad):
    """Return what the node's evaluation (TireShellNode.evaluate) gives, by the scalar checks."""
    conditions = []
    if s_bad:
        conditions.append('malformed_input')
    elif not has_joint:
        conditions.append('joint_missing')
    else:
        problem = policy.check_input('wheel_speed', omega, 0.0, STALE_S, '/s')
        conditions += [problem[0]] if problem else []
    value, age = deflection if deflection is not None else (None, 0.0)
    problem = policy.check_input(vertical, value, age, STALE_S, '/d',
                                 malformed='bad' if h_bad and deflection is not None else None)
    conditions += [problem[0]] if problem else []
    p_value, p_age = pressure if pressure is not None else (None, 0.0)
    p0, condition, _text, extra = policy.check_pressure(
        p_value, p_age, STALE_S, '/p', 1.0e5,
        malformed='bad' if p_bad and pressure is not None else None)
    conditions += [condition] if condition else []
    estimate = not any(not policy.CONDITIONS[c].published for c in conditions)
    if estimate and not solved:
        conditions.append('no_solution')
    elif estimate:
        if flags & int(Flag.OUT_OF_TABLE):
            conditions.append('out_of_table')
        if flags & int(policy.MODEL_WARN_FLAGS):
            conditions.append('model_flags')
    level = max((policy.level_of(c) for c in conditions), default=policy.OK)
    published = estimate and solved
    return level, published, (int(flags) | extra) if published else None


@settings(max_examples=400, deadline=None)
@given(st.sampled_from(['deflection', 'wheel_load']), st.lists(points, min_size=1, max_size=20))
def test_scalar_and_vectorized_checks_agree(vertical, batch):
    omega = np.array([b[0] for b in batch])
    has_h = np.array([b[1] is not None for b in batch])
    h = np.array([b[1][0] if b[1] is not None else np.nan for b in batch])
    h_stale = np.array([b[1] is not None and b[1][1] > STALE_S for b in batch])
    has_p = np.array([b[2] is not None for b in batch])
    p = np.array([b[2][0] if b[2] is not None else 1.0e5 for b in batch])
    p_stale = has_p & np.array([b[2] is not None and b[2][1] > STALE_S for b in batch])
    has_joint = np.array([b[3] and not b[6] for b in batch])   # a malformed message: no joint
    s_bad, h_bad, p_bad = (np.array([b[k] for b in batch]) for k in (6, 7, 8))
    solved = np.array([b[4] for b in batch])
    flags = np.array([b[5] for b in batch], dtype=np.int64) | np.where(
        p_stale, int(Flag.STALE_INPUT), 0)
    conditions = policy.series_conditions(
        np.where(s_bad, np.nan, omega), h, has_h, h_stale, has_p & ~p_stale, p_stale, p, solved,
        flags, has_joint=has_joint, speed_malformed=s_bad, deflection_malformed=h_bad & has_h,
        pressure_malformed=p_bad & has_p, vertical=vertical)
    levels = policy.levels(conditions)
    published = policy.published_mask(conditions)
    for i, point in enumerate(batch):
        level, out, _flags = _scalar_level(vertical, *point)
        assert (int(levels[i]), bool(published[i])) == (level, out), point


def test_a_published_estimate_is_never_error_but_for_a_failed_reload():
    for condition in policy.CONDITIONS.values():
        if condition.published and condition.level == policy.ERROR:
            assert condition.name == 'table_reload_failed'


def test_a_second_without_dropped_inputs_is_never_error():
    level, message = policy.summary_text(
        {'out_of_table': 3, 'model_flags': 2, 'pressure_stale': 1},
        int(Flag.EDGE_NOT_FOUND | Flag.SHELL_UNSTABLE | Flag.OUT_OF_TABLE))
    assert level == policy.WARN
    assert 'no output' not in message and 'edge_not_found' in message
    assert policy.summary_text({}, 0) == (policy.OK, 'publishing')
    level, message = policy.summary_text({'stale': 4, 'out_of_table': 1}, 0)
    assert level == policy.ERROR and message.startswith('stale: 4 input(s), no output')


def test_the_fallback_pressure_is_the_setting_or_the_tire_files():
    tire = load_tire('belted_7.50x14')
    assert policy.fallback_pressure_Pa(0.0, tire) == tire.inflation_pressure_Pa
    assert policy.fallback_pressure_Pa(math.nan, tire) == tire.inflation_pressure_Pa
    assert policy.fallback_pressure_Pa(2.0e5, tire) == 2.0e5


@pytest.mark.parametrize('namespace, name', [
    ('/fl', 'tire_shell_node: /fl/tire_shell_node'),
    ('fl', 'tire_shell_node: /fl/tire_shell_node'),
    ('', 'tire_shell_node: /tire_shell_node'),
    ('/car/fl', 'tire_shell_node: /car/fl/tire_shell_node'),
])
def test_status_names_are_the_nodes_full_names(namespace, name):
    assert policy.status_name(policy.node_fqn(namespace)) == name


def _bad_input_table(readme):
    section = readme.split('### Bad input: what is published', 1)[1].split('\n#', 1)[0]
    rows = {}
    for line in section.splitlines():
        if not line.startswith('|'):
            continue
        cells = [cell.strip() for cell in line.strip().strip('|').split('|')]
        if len(cells) == 3 and cells[0] not in ('condition', '---'):
            rows[cells[0]] = cells[1]
    return rows


def test_the_readme_table_is_the_policy(source_root):
    rows = _bad_input_table((source_root / 'README.md').read_text(encoding='utf-8'))
    assert len(rows) == len(policy.CONDITIONS), sorted(rows)
    for condition in policy.CONDITIONS.values():
        assert condition.row in rows, condition.row
        level = re.match(r'(OK|WARN|ERROR)', rows[condition.row])
        assert level and level.group(1) == policy.LEVEL_NAMES[condition.level], condition.row
