"""
``vertical_input: load``: the node takes the wheel's vertical load and solves the deflection.

A real node in a child process (JointState wheel speed, as a simulator publishes it); this
process publishes ``wheel_load`` and reads the outputs. Expected values come from the table
itself: the node publishes ``tire_state.deflection_m`` = the table's inverse at (load, Ω, p0)
and ``force.z`` = the table's load there. Waits are on the node's own counts.
"""

import math

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
import pytest
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray

from node_harness import diagnostic_statuses, Peer, start_node, status_level, temp_dir
from tire_shell_ros.model.flags import Flag
from tire_shell_ros.outputs import STATE_FIELDS
from tire_shell_ros.table import default_table

NS = '/lm'
JOINT = 'lm_wheel_joint'
OMEGA = 30.0


@pytest.fixture(scope='module')
def table():
    return default_table('bias_ply_7.50x14', 'viscous')


class LoadRig:
    def __init__(self):
        self.node = start_node(temp_dir('tire_shell_load_'), NS, {
            'vertical_input': 'load', 'wheel_speed_source': 'joint_state',
            'wheel_joint': JOINT, 'diagnostics_period': 0.05, 'stale_timeout': 3600.0})
        self.peer = Peer('load_mode_peer')
        self.load = self.peer.publisher(Float64, f'{NS}/wheel_load', 100)
        self.joints = self.peer.publisher(JointState, f'{NS}/joint_states', 100)
        self.diagnostics = self.peer.collect(DiagnosticArray, '/diagnostics', 100)
        self.states = self.peer.collect(Float64MultiArray, f'{NS}/tire_state', 100)
        self.wrenches = self.peer.collect(WrenchStamped, f'{NS}/tire_wrench', 100)
        assert self.peer.wait_for_graph([self.load, self.joints],
                                        [f'{NS}/tire_state', '/diagnostics'], 30.0), \
            self.node.output()

    def values(self):
        statuses = diagnostic_statuses(self.diagnostics, f'{NS}/tire_shell_node')
        return (statuses[-1], {kv.key: kv.value for kv in statuses[-1].values}) if statuses \
            else (None, {})

    def count(self, key):
        return int(self.values()[1].get(key, 0))

    def wait(self, key, at_least, timeout=20.0):
        assert self.peer.spin_until(lambda: self.count(key) >= at_least, timeout), \
            (self.node.output()[-2000:], self.values()[0])
        return self.values()[0]

    def send(self, load_N, omega=OMEGA):
        """Deliver a load, then a JointState; return (status, state fields or None)."""
        received = self.count('wheel_load_received')
        self.load.publish(Float64(data=load_N))
        self.wait('wheel_load_received', received + 1)
        done = self.count('outputs_published') + self.count('inputs_without_output')
        published = self.count('outputs_published')
        states = len(self.states)
        self.joints.publish(JointState(name=[JOINT], velocity=[omega]))
        assert self.peer.spin_until(
            lambda: self.count('outputs_published') + self.count('inputs_without_output')
            > done, 20.0), self.node.output()[-2000:]
        if self.count('outputs_published') > published:
            assert self.peer.spin_until(lambda: len(self.states) > states, 20.0)
            return self.values()[0], dict(zip(STATE_FIELDS, self.states[-1].data))
        return self.values()[0], None

    def close(self):
        self.peer.close()
        assert self.node.stop() == 0, self.node.output()[-3000:]


@pytest.fixture(scope='module')
def rig():
    rig = LoadRig()
    try:
        # The graph both ways: repeat until the node answered once.
        assert rig.peer.publish_until(
            [(rig.load, Float64(data=3000.0)),
             (rig.joints, JointState(name=[JOINT], velocity=[OMEGA]))],
            lambda: len(rig.states) > 0, 30.0), rig.node.output()
        yield rig
    finally:
        rig.close()


@pytest.mark.parametrize('load_N', [500.0, 3000.0, 4900.0])
def test_the_deflection_carrying_the_load_is_solved(rig, table, load_N):
    # Within what the table reaches: below the load at its largest deflection.
    assert load_N < float(table.lookup(OMEGA, table.deflection_range[1])['load_N'])
    status, fields = rig.send(load_N)
    assert fields is not None, status.message
    expected_h = float(table.deflection_for_load(load_N, OMEGA))
    assert fields['deflection_m'] == pytest.approx(expected_h, rel=1e-9, abs=1e-12)
    # The load carried is the one asked for, within 0.1 % (issue 13's bound for the inverse).
    assert fields['load_N'] == pytest.approx(load_N, rel=1e-3)
    assert rig.wrenches[-1].wrench.force.z == fields['load_N']
    assert int(fields['flags']) & int(Flag.OUT_OF_TABLE) == 0
    assert status_level(status) == 0, status.message


@pytest.mark.parametrize('bad', [math.nan, math.inf, -1.0])
def test_a_nan_inf_or_negative_load_gives_error_and_no_output(rig, bad):
    status, fields = rig.send(bad)
    assert fields is None
    assert status_level(status) == 2
    assert f'{NS}/wheel_load' in status.message
    if bad < 0:
        assert '< 0' in status.message
    status, fields = rig.send(3000.0)
    assert fields is not None and status_level(status) == 0


def test_a_load_beyond_the_table_is_clamped_to_its_largest_deflection(rig, table):
    status, fields = rig.send(1.0e6)
    assert fields is not None
    assert int(fields['flags']) & int(Flag.OUT_OF_TABLE)
    assert fields['deflection_m'] == pytest.approx(table.deflection_range[1])
    assert fields['load_N'] < 1.0e6
    assert status_level(status) == 1 and 'outside the table' in status.message


def test_zero_load_is_no_contact_and_a_zero_wrench(rig):
    status, fields = rig.send(0.0)
    assert fields is not None
    assert int(fields['flags']) & int(Flag.NO_CONTACT)
    force, torque = rig.wrenches[-1].wrench.force, rig.wrenches[-1].wrench.torque
    assert (force.x, force.z, torque.y) == (0.0, 0.0, 0.0)
    assert fields['deflection_m'] == 0.0
    assert status_level(status) == 1 and 'no_contact' in status.message
