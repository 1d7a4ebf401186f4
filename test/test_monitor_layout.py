"""
The shipped Foxglove layout: every panel placed, every plotted path real on the contract types.

Foxglove resolves a plot path such as ``/fl/tire_state.data[4]`` against the channel's schema;
these tests resolve it against the real message classes of the contract topics, and check that
an index into ``tire_state`` / ``patch_edges`` names the field the series label claims.
"""

import json
import re

from geometry_msgs.msg import WrenchStamped
import pytest
from std_msgs.msg import Float64, Float64MultiArray

from tire_shell_ros import paths
from tire_shell_ros.outputs import PATCH_FIELDS, STATE_FIELDS

WHEELS = ('fl', 'fr', 'rl', 'rr')
# Last topic name -> (message type, labels of Float64MultiArray.data, or None).
CONTRACT = {
    'tire_wrench': (WrenchStamped, None),
    'tire_state': (Float64MultiArray, STATE_FIELDS),
    'patch_edges': (Float64MultiArray, PATCH_FIELDS),
    'wheel_speed': (Float64, None),
    'deflection': (Float64, None),
}
PATH = re.compile(r'^/(?P<ns>\w+)/(?P<name>\w+)\.(?P<fields>[\w.\[\]]+)$')


@pytest.fixture(scope='module')
def layout():
    return json.loads((paths.config_dir() / 'foxglove_layout.json').read_text(encoding='utf-8'))


def leaves(node):
    if isinstance(node, str):
        return [node]
    return leaves(node['first']) + leaves(node['second'])


def plot_series(layout):
    return [(panel_id, series) for panel_id, config in layout['configById'].items()
            if panel_id.startswith('Plot!') for series in config['paths']]


def resolve(message, fields, labels):
    """Walk ``a.b[3].c`` on a message; return (value, label of the last data index or None)."""
    value, label = message, None
    for part in fields.split('.'):
        match = re.fullmatch(r'(\w+)(?:\[(\d+)\])?', part)
        assert match, part
        value = getattr(value, match.group(1))
        if match.group(2) is not None:
            index = int(match.group(2))
            assert labels is not None and index < len(labels), fields
            label = labels[index]
            value = value[index]
    return value, label


def test_every_panel_is_placed_and_configured(layout):
    assert sorted(leaves(layout['layout'])) == sorted(layout['configById'])


def test_every_plot_path_resolves_on_the_contract_types(layout):
    series_list = plot_series(layout)
    assert series_list
    for panel_id, series in series_list:
        match = PATH.match(series['value'])
        assert match, series['value']
        assert match['ns'] in WHEELS
        msg_type, labels = CONTRACT[match['name']]
        message = msg_type()
        if labels is not None:
            message.data = [float(i) for i in range(len(labels))]
        value, label = resolve(message, match['fields'], labels)
        assert isinstance(value, float), (panel_id, series['value'])
        # The label says which wheel and which field: '<wheel> <field>'.
        wheel, field = series['label'].split()
        assert wheel == match['ns']
        if label is not None:
            assert field == label, series
        assert series['timestampMethod'] == 'receiveTime'  # bag log time, or live receive time


def test_load_drag_and_patch_edges_are_plotted_for_every_wheel(layout):
    plotted = {series['value'] for _panel, series in plot_series(layout)}
    drag = STATE_FIELDS.index('drag_N')
    for wheel in WHEELS:
        assert f'/{wheel}/tire_wrench.wrench.force.z' in plotted
        assert f'/{wheel}/tire_state.data[{drag}]' in plotted
        for field in ('x_fwd_m', 'x_aft_m'):
            assert f'/{wheel}/patch_edges.data[{PATCH_FIELDS.index(field)}]' in plotted


def test_diagnostics_panels_read_the_diagnostics_topic(layout):
    panels = {k: v for k, v in layout['configById'].items() if k.startswith('Diagnostic')}
    assert {k.split('!')[0] for k in panels} == {'DiagnosticSummary', 'DiagnosticStatusPanel'}
    assert all(v['topicToRender'] == '/diagnostics' for v in panels.values())
