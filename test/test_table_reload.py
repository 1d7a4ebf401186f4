"""
Table reloads: the table asked for last serves, whichever load finishes last.

A real ``TireShellNode`` in this process (its own rclpy Context). Its table loader is replaced
by one that waits for the test's word per request, so the test decides the order in which two
reloads in flight finish; the loaded tables are real ones (the two shipped tires).
"""

import threading

import pytest
import rclpy

from tire_shell_ros.node import tire_shell_node
from tire_shell_ros.output_policy import ERROR, OK
from tire_shell_ros.table import default_table


@pytest.fixture(scope='module')
def tables():
    return {name: default_table(name, 'viscous')
            for name in ('bias_ply_7.50x14', 'belted_7.50x14')}


@pytest.fixture
def node():
    context = rclpy.Context()
    rclpy.init(context=context)
    node = tire_shell_node.TireShellNode(context=context, namespace='/reload')
    try:
        yield node
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)


class GatedLoader:
    """Stands in for ``load_table``: each request waits until the test releases its tire."""

    def __init__(self, tables):
        self.tables = tables
        self.gates = {name: threading.Event() for name in tables}
        self.gates['no_such_tire'] = threading.Event()

    def __call__(self, config):
        assert self.gates[config.tire].wait(20.0), f'{config.tire} never released'
        if config.tire not in self.tables:
            raise tire_shell_node.StartupError(f'cannot load the lookup table: {config.tire}')
        return self.tables[config.tire]


def _request(node, tire):
    return node._reload_table_async(node.config.replaced({'tire': tire}))


@pytest.mark.parametrize('first_done', ['first', 'second'])
def test_the_last_request_wins_whichever_load_finishes_last(node, tables, monkeypatch,
                                                             first_done):
    loader = GatedLoader(tables)
    monkeypatch.setattr(tire_shell_node, 'load_table', loader)
    first = _request(node, 'belted_7.50x14')
    second = _request(node, 'bias_ply_7.50x14')
    order = [('belted_7.50x14', first), ('bias_ply_7.50x14', second)]
    if first_done == 'second':
        order.reverse()
    for tire, thread in order:
        loader.gates[tire].set()
        thread.join(20.0)
        assert not thread.is_alive()
    assert node.table is tables['bias_ply_7.50x14']
    assert node.health.level_of('table') == OK


def test_a_failed_earlier_request_does_not_report_over_a_later_success(node, tables,
                                                                       monkeypatch):
    loader = GatedLoader(tables)
    monkeypatch.setattr(tire_shell_node, 'load_table', loader)
    failing = _request(node, 'no_such_tire')
    good = _request(node, 'belted_7.50x14')
    loader.gates['belted_7.50x14'].set()
    good.join(20.0)
    loader.gates['no_such_tire'].set()
    failing.join(20.0)
    assert node.table is tables['belted_7.50x14']
    assert node.health.level_of('table') == OK


def test_the_last_request_failing_keeps_the_serving_table_and_says_so(node, tables,
                                                                      monkeypatch):
    serving = node.table
    loader = GatedLoader(tables)
    monkeypatch.setattr(tire_shell_node, 'load_table', loader)
    good = _request(node, 'belted_7.50x14')
    failing = _request(node, 'no_such_tire')
    loader.gates['no_such_tire'].set()
    failing.join(20.0)
    loader.gates['belted_7.50x14'].set()
    good.join(20.0)
    assert node.table is serving
    assert node.health.level_of('table') == ERROR
    _level, message = node.health.summary()
    assert 'no_such_tire' in message and 'previous table' in message
