"""
Table reloads (``node.table_slot.TableSlot``): the table asked for last serves.

The slot's loader is replaced by one that waits for the test's word per request, so the test
decides the order in which reloads in flight finish; the tables are real ones (the two shipped
tires). test_node.py covers the same path through a live node's parameters.
"""

import threading

import pytest

from tire_shell_ros import output_policy as policy
from tire_shell_ros.node.parameters import Config, SPECS
from tire_shell_ros.node.table_slot import TableLoadError, TableSlot
from tire_shell_ros.table import default_table

BIAS, BELTED = 'bias_ply_7.50x14', 'belted_7.50x14'


@pytest.fixture(scope='module')
def tables():
    return {name: default_table(name, 'viscous') for name in (BIAS, BELTED)}


class Status:
    """Collects what the slot reports for the node's 'table' health key."""

    def __init__(self):
        self.condition, self.text = None, ''

    def __call__(self, condition, text):
        self.condition, self.text = condition, text


class GatedLoader:
    """Stands in for ``load_table``: each request waits until the test releases its tire."""

    def __init__(self, tables):
        self.tables = tables
        self.gates = {name: threading.Event() for name in (*tables, 'no_such_tire')}

    def __call__(self, config):
        assert self.gates[config.tire].wait(20.0), f'{config.tire} never released'
        if config.tire not in self.tables:
            raise TableLoadError(f'cannot load the lookup table: {config.tire}')
        return self.tables[config.tire]


def _config(**changes):
    return Config(**{spec.name: spec.default for spec in SPECS}).replaced(changes)


@pytest.fixture
def slot():
    status = Status()
    slot = TableSlot(_config(), status, lambda _text: None)
    slot.status = status
    return slot


def _finish(loader, *requests):
    """Release each (tire, thread) in the order given and wait for its thread."""
    for tire, thread in requests:
        loader.gates[tire].set()
        thread.join(20.0)
        assert not thread.is_alive()


@pytest.mark.parametrize('finish_order', ['as_asked', 'reversed'])
def test_the_last_request_wins_whichever_load_finishes_last(slot, tables, finish_order):
    loader = GatedLoader(tables)
    first = (BELTED, slot.reload(_config(tire=BELTED), loader))
    second = (BIAS, slot.reload(_config(tire=BIAS), loader))
    assert slot.status.condition == 'table_loading'
    _finish(loader, *((first, second) if finish_order == 'as_asked' else (second, first)))
    assert slot.table is tables[BIAS]
    assert slot.status.condition is None


def test_a_failed_earlier_request_does_not_report_over_a_later_success(slot, tables):
    loader = GatedLoader(tables)
    failing = ('no_such_tire', slot.reload(_config(tire='no_such_tire'), loader))
    good = (BELTED, slot.reload(_config(tire=BELTED), loader))
    _finish(loader, good, failing)
    assert slot.table is tables[BELTED]
    assert slot.status.condition is None


def test_the_last_request_failing_keeps_the_serving_table_and_says_so(slot, tables):
    serving = slot.table
    loader = GatedLoader(tables)
    good = (BELTED, slot.reload(_config(tire=BELTED), loader))
    failing = ('no_such_tire', slot.reload(_config(tire='no_such_tire'), loader))
    _finish(loader, failing, good)
    assert slot.table is serving
    assert policy.level_of(slot.status.condition) == policy.ERROR
    assert 'no_such_tire' in slot.status.text and 'previous table' in slot.status.text


def test_the_fallback_pressure_follows_the_serving_tire(slot, tables):
    assert slot.fallback_pressure_Pa == tables[BIAS].tire.inflation_pressure_Pa
    slot.set_pressure_setting(2.0e5)
    assert slot.fallback_pressure_Pa == 2.0e5
    slot.set_pressure_setting(0.0)
    loader = GatedLoader(tables)
    _finish(loader, (BELTED, slot.reload(_config(tire=BELTED), loader)))
    assert slot.fallback_pressure_Pa == tables[BELTED].tire.inflation_pressure_Pa
