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


@pytest.mark.parametrize('error', [RecursionError('maximum recursion depth exceeded'),
                                   MemoryError('Unable to allocate 72.8 TiB'),
                                   KeyError('x' * 1_000_000)])
def test_any_failure_of_a_load_keeps_the_old_table_and_names_it(slot, tables, error):
    serving = slot.table

    def loader(_config):
        raise error

    slot.reload(_config(tire=BELTED), loader).join(20.0)
    assert slot.table is serving
    assert policy.level_of(slot.status.condition) == policy.ERROR
    assert type(error).__name__ in slot.status.text and BELTED in slot.status.text
    assert len(slot.status.text) < 1000          # a huge value is quoted short


def test_a_load_past_table_load_timeout_is_given_up_and_its_late_result_unused(slot, tables):
    serving = slot.table
    loader = GatedLoader(tables)
    thread = slot.reload(_config(tire=BELTED, table_load_timeout=1.0), loader)
    assert thread.is_alive()
    gave_up = threading.Event()
    original = slot._report

    def report(condition, text):
        original(condition, text)
        if condition == 'table_reload_failed':
            gave_up.set()
    slot._report = report
    assert gave_up.wait(20.0)
    assert 'table_load_timeout 1 s' in slot.status.text and slot.table is serving
    _finish(loader, (BELTED, thread))             # the load ends after all: not used
    assert slot.table is serving
    assert slot.status.condition == 'table_reload_failed'
