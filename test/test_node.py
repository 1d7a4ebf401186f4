"""
tire_shell_node end to end: a real node in a child process, real rclpy here.

One node (namespace /tn) serves the whole module; each test puts it in a known state with good
inputs first. Outputs are compared with the direct model solve within the table's accuracy
(load 0.5 %, drag 0.5 % or 0.5 N, edges 1e-3 rad).

Nothing here is ordered or concluded by a sleep: the node's /diagnostics (10 Hz here) count
every input it received and every evaluation with and without output, so a test waits until
the node has a message before it sends the next one, and "no output" is read from the node's
own counts once it has evaluated the input.
"""

import math
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
import pytest
from std_msgs.msg import Float64, Float64MultiArray

from node_harness import (
    diagnostic_statuses,
    Peer,
    start_node,
    status_level,
    status_stamp_ns,
    temp_dir,
)
from tire_shell_ros.model import solve
from tire_shell_ros.model.flags import Flag
from tire_shell_ros.outputs import PATCH_FIELDS, STATE_FIELDS
from tire_shell_ros.tire_file import load_tire

NS = '/tn'
NODE = f'{NS}/tire_shell_node'
# With inflation_pressure left at 0, the node uses the tire file's own pressure.
PRESSURE_PA = load_tire('bias_ply_7.50x14').inflation_pressure_Pa
# Long enough for the 1 s periodic status to arrive before the inputs go stale.
STALE_TIMEOUT_S = 2.0


class Wheel:
    """The test's handles on the node under test: publishers, collected outputs."""

    def __init__(self, peer):
        self.peer = peer
        self.speed = peer.publisher(Float64, f'{NS}/wheel_speed')
        self.deflection = peer.publisher(Float64, f'{NS}/deflection')
        self.pressure = peer.publisher(Float64, f'{NS}/inflation_pressure')
        self.wrenches = peer.collect(WrenchStamped, f'{NS}/tire_wrench')
        self.patches = peer.collect(Float64MultiArray, f'{NS}/patch_edges')
        self.states = peer.collect(Float64MultiArray, f'{NS}/tire_state')
        self.diagnostics = peer.collect(DiagnosticArray, '/diagnostics')

    def clear(self):
        for items in (self.wrenches, self.patches, self.states, self.diagnostics):
            items.clear()

    def drain(self, quiet_s=0.15, limit_s=3.0):
        """Spin until no output has arrived for ``quiet_s``: late outputs of earlier sends."""
        deadline = time.monotonic() + limit_s
        while time.monotonic() < deadline:
            before = (len(self.wrenches), len(self.patches), len(self.states))
            self.peer.spin_for(quiet_s)
            if (len(self.wrenches), len(self.patches), len(self.states)) == before:
                return

    def _counts(self, status):
        return {kv.key: kv.value for kv in status.values}

    def fresh_counts(self, timeout=10.0):
        """Return the key values of a status the node built after this call began."""
        mark_ns = self.peer.node.get_clock().now().nanoseconds

        def fresh():
            for status in reversed(diagnostic_statuses(self.diagnostics, NODE)):
                stamp = status_stamp_ns(self.diagnostics, status)
                if stamp is not None and stamp > mark_ns:
                    return self._counts(status)
            return None
        assert self.peer.spin_until(lambda: fresh() is not None, timeout), 'no fresh status'
        return fresh()

    def wait_count(self, key, at_least, timeout=10.0):
        """Wait until the node's status counts ``key`` >= ``at_least``; return the values."""
        def reached():
            for status in reversed(diagnostic_statuses(self.diagnostics, NODE)):
                values = self._counts(status)
                if int(values.get(key, -1)) >= at_least:
                    return values
            return None
        assert self.peer.spin_until(lambda: reached() is not None, timeout), \
            f'the node never counted {key} >= {at_least}'
        return reached()

    def deliver(self, publisher, msg, key):
        """Publish ``msg`` and wait until the node counts it under ``key``."""
        before = int(self.fresh_counts()[key])
        publisher.publish(msg)
        self.wait_count(key, before + 1)

    def send(self, omega_rad_s, deflection_m, expect_output=True):
        """
        Publish a deflection, then (once the node has it) a wheel speed.

        Returns the three outputs, or (``expect_output`` False) asserts from the node's own
        counts that the speed was evaluated without output.
        """
        self.drain()
        self.clear()
        self.deliver(self.deflection, Float64(data=float(deflection_m)), 'deflection_received')
        before = self.fresh_counts()
        self.speed.publish(Float64(data=float(omega_rad_s)))
        if expect_output:
            assert self.peer.spin_until(
                lambda: self.wrenches and self.patches and self.states, 15.0), \
                'no output from the node'
            return self.wrenches[-1], self.patches[-1], self.states[-1]
        after = self.wait_count('inputs_without_output',
                                int(before['inputs_without_output']) + 1)
        assert after['outputs_published'] == before['outputs_published'], after
        assert not self.wrenches and not self.states
        return None

    def status_matching(self, level, *words, timeout=5.0):
        """Wait for a /diagnostics status of the node at ``level`` whose message has ``words``."""
        def found():
            return [s for s in diagnostic_statuses(self.diagnostics, NODE)
                    if status_level(s) == level and all(w in s.message for w in words)]
        self.peer.spin_until(found, timeout)
        matches = found()
        assert matches, ('no status at level %d with %s; got %s' % (
            level, words, [(status_level(s), s.message)
                           for s in diagnostic_statuses(self.diagnostics, NODE)]))
        return matches[-1]


@pytest.fixture(scope='module')
def wheel():
    log_dir = temp_dir()
    node = start_node(log_dir, namespace=NS, params={
        'stale_timeout': STALE_TIMEOUT_S, 'frame_id': 'tn_wheel', 'diagnostics_period': 0.05})
    peer = Peer()
    handles = Wheel(peer)
    try:
        ready = peer.wait_for_graph(
            publishers=[handles.speed, handles.deflection, handles.pressure],
            topics=[f'{NS}/tire_wrench', f'{NS}/tire_state', f'{NS}/patch_edges'], timeout=60.0)
        assert ready, f'node did not come up:\n{node.output()}'
        # Prove the graph both ways once (discovery is asymmetric), then tests send once.
        assert peer.publish_until(
            [(handles.deflection, Float64(data=0.02)), (handles.speed, Float64(data=30.0))],
            lambda: handles.wrenches and handles.patches and handles.states, 60.0), \
            f'no output from the node:\n{node.output()}'
        yield handles
    finally:
        peer.close()
        code = node.stop()
        assert code == 0, f'node exit code {code}:\n{node.output()}'


def labels(msg):
    return [d.label for d in msg.layout.dim]


def test_outputs_match_the_direct_solve(wheel):
    omega, deflection = 40.0, 0.021
    wrench, patch, state = wheel.send(omega, deflection)
    sol = solve(load_tire('bias_ply_7.50x14'), omega, deflection, PRESSURE_PA)
    assert wrench.header.frame_id == 'tn_wheel'
    assert wrench.wrench.force.z == pytest.approx(float(sol.load_N), rel=5e-3)
    assert -wrench.wrench.force.x == pytest.approx(float(sol.drag_N), rel=5e-3, abs=0.5)
    # Forward rolling: the resisting moment is negative about +y (REP 103, y left).
    assert wrench.wrench.torque.y < 0.0
    assert -wrench.wrench.torque.y == pytest.approx(float(sol.moment_Nm), rel=5e-3, abs=0.2)
    assert labels(patch) == list(PATCH_FIELDS)
    edges = dict(zip(PATCH_FIELDS, patch.data))
    assert edges['theta_fwd'] == pytest.approx(float(sol.theta_fwd), abs=1e-3)
    assert edges['theta_aft'] == pytest.approx(float(sol.theta_aft), abs=1e-3)
    assert edges['x_fwd_m'] > 0.0 > edges['x_aft_m']
    assert labels(state) == list(STATE_FIELDS)
    fields = dict(zip(STATE_FIELDS, state.data))
    assert fields['omega_rad_s'] == pytest.approx(omega)
    assert fields['deflection_m'] == pytest.approx(deflection)
    assert fields['pressure_Pa'] == pytest.approx(PRESSURE_PA)
    assert fields['load_N'] == pytest.approx(wrench.wrench.force.z)
    assert int(fields['flags']) == 0
    # The node clock stamps outputs when the input has no stamp.
    assert wrench.header.stamp.sec > 1_600_000_000
    status = wheel.status_matching(0)
    keys = {kv.key: kv.value for kv in status.values}
    assert keys['tire'] == 'bias_ply_7.50x14' and 'load_N' in keys


def test_pressure_topic_replaces_the_parameter(wheel):
    wheel.deliver(wheel.pressure, Float64(data=200000.0), 'inflation_pressure_received')
    _wrench, _patch, state = wheel.send(30.0, 0.02)
    fields = dict(zip(STATE_FIELDS, state.data))
    assert fields['pressure_Pa'] == pytest.approx(200000.0)
    sol = solve(load_tire('bias_ply_7.50x14'), 30.0, 0.02, 200000.0)
    assert fields['load_N'] == pytest.approx(float(sol.load_N), rel=5e-3)
    # Once stale, the parameter is used again and the output says so.
    wheel.peer.spin_for(STALE_TIMEOUT_S + 0.3)
    _wrench, _patch, state = wheel.send(30.0, 0.02)
    fields = dict(zip(STATE_FIELDS, state.data))
    assert fields['pressure_Pa'] == pytest.approx(PRESSURE_PA)
    assert int(fields['flags']) & int(Flag.STALE_INPUT)
    wheel.status_matching(1, 'inflation_pressure', 'stale')


@pytest.mark.parametrize('bad', [math.nan, math.inf, -math.inf])
def test_non_finite_deflection_gives_error_and_no_output(wheel, bad):
    wheel.send(30.0, bad, expect_output=False)
    status = wheel.status_matching(2, 'deflection', 'no output')
    assert str(bad) in status.message
    assert not wheel.wrenches and not wheel.states
    # Good input brings the outputs back.
    wheel.send(30.0, 0.02)


def test_non_finite_speed_gives_error_and_no_output(wheel):
    wheel.send(math.nan, 0.02, expect_output=False)
    wheel.status_matching(2, 'wheel_speed', 'nan')


def test_negative_deflection_gives_error_and_no_output(wheel):
    wheel.send(30.0, -0.004, expect_output=False)
    status = wheel.status_matching(2, 'deflection', '< 0')
    assert 'H >= 0' in status.message


def test_speed_outside_the_table_is_clamped_and_flagged(wheel):
    wrench, _patch, state = wheel.send(1.0e4, 0.02)
    fields = dict(zip(STATE_FIELDS, state.data))
    assert int(fields['flags']) & int(Flag.OUT_OF_TABLE)
    assert fields['omega_rad_s'] < 1.0e4  # the clamped value actually used
    assert all(math.isfinite(v) for v in (wrench.wrench.force.x, wrench.wrench.force.z))
    wheel.status_matching(1, 'outside the table', 'clamped')


def test_pressure_outside_the_table_is_clamped_and_flagged(wheel):
    wheel.deliver(wheel.pressure, Float64(data=5.0e6), 'inflation_pressure_received')
    _wrench, _patch, state = wheel.send(30.0, 0.02)
    fields = dict(zip(STATE_FIELDS, state.data))
    assert int(fields['flags']) & int(Flag.OUT_OF_TABLE)
    assert fields['pressure_Pa'] < 5.0e6
    wheel.status_matching(1, 'outside the table')
    wheel.deliver(wheel.pressure, Float64(data=math.nan), 'inflation_pressure_received')
    wheel.send(30.0, 0.02, expect_output=False)
    wheel.status_matching(2, 'inflation_pressure', 'no output')
    # Let the bad pressure go stale so the later tests use the parameter.
    wheel.peer.spin_for(STALE_TIMEOUT_S + 0.2)


def test_stale_deflection_stops_the_outputs(wheel):
    wheel.send(30.0, 0.02)
    wheel.clear()
    wheel.peer.spin_for(STALE_TIMEOUT_S + 0.3)    # the deflection ages on the node's clock
    before = wheel.fresh_counts()
    wheel.speed.publish(Float64(data=30.0))
    status = wheel.status_matching(2, 'deflection', 'stale')
    assert 'stale_timeout' in status.message
    after = wheel.wait_count('inputs_without_output', int(before['inputs_without_output']) + 1)
    assert after['outputs_published'] == before['outputs_published']
    assert not wheel.wrenches


def test_reversed_rotation_flips_drag_and_moment(wheel):
    forward, _p, _s = wheel.send(30.0, 0.02)
    force_x, torque_y = forward.wrench.force.x, forward.wrench.torque.y
    backward, _p, state = wheel.send(-30.0, 0.02)
    assert backward.wrench.force.x == pytest.approx(-force_x)
    assert backward.wrench.torque.y == pytest.approx(-torque_y)
    assert backward.wrench.force.z == pytest.approx(forward.wrench.force.z)
    assert int(dict(zip(STATE_FIELDS, state.data))['flags']) & int(Flag.REVERSED_ROTATION)


@pytest.mark.parametrize('name, value, words', [
    ('loss_law', 'elastic', 'viscous, structural'),
    ('inflation_pressure', -5.0, 'inflation_pressure'),
    ('tire', 'no_such_tire', 'unknown tire'),
    ('table_path', '/nonexistent/table.npz', 'table_path'),
    ('publish_mode', 'sometimes', 'on_input, rate'),
    ('stale_timeout', 0.0, 'stale_timeout out of range'),
    # Hostile strings are refused with the limit, quoted short (issue 17).
    ('frame_id', 'f' * 1_000_000, 'frame_id is 1000000 characters long, the limit is 256'),
    ('tire', 't' * 1_000_000, 'tire is 1000000 characters long, the limit is 4096'),
    ('table_path', '/' + 'p' * 1_000_000, 'the limit is 4096'),
    ('record_path', 'r' * 1_000_000, 'record_path is 1000000 characters long'),
    ('wheel_joint', 'j' * 100_000, 'the limit is 256'),
    ('table_path', '/tmp/' + 'n' * 300 + '.npz', 'File name too long'),
])
def test_bad_parameter_is_rejected_and_the_old_value_kept(wheel, name, value, words):
    (result,) = wheel.peer.set_parameters(NODE, {name: value})
    assert not result.successful
    assert words in result.reason
    assert len(result.reason) < 500 and 'internal error' not in result.reason
    # The node still works with its old values.
    _wrench, _patch, state = wheel.send(30.0, 0.02)
    assert dict(zip(STATE_FIELDS, state.data))['pressure_Pa'] == pytest.approx(PRESSURE_PA)


def test_read_only_parameter_is_rejected(wheel):
    (result,) = wheel.peer.set_parameters(NODE, {'qos_depth': 5})
    assert not result.successful


def test_good_parameter_change_takes_effect(wheel):
    (result,) = wheel.peer.set_parameters(NODE, {'inflation_pressure': 180000.0})
    assert result.successful, result.reason
    try:
        _wrench, _patch, state = wheel.send(30.0, 0.02)
        assert dict(zip(STATE_FIELDS, state.data))['pressure_Pa'] == pytest.approx(180000.0)
    finally:
        wheel.peer.set_parameters(NODE, {'inflation_pressure': 0.0})


def test_table_reload_keeps_the_old_table_on_failure(wheel, tmp_path):
    from tire_shell_ros.table import cache_path
    broken = tmp_path / 'broken.npz'
    broken.write_bytes(b'not a table')
    (result,) = wheel.peer.set_parameters(NODE, {'table_path': str(broken)})
    assert result.successful, result.reason  # the file exists: loading it is the post-set step
    try:
        status = wheel.status_matching(2, 'cannot load the lookup table', 'previous table',
                                       timeout=15.0)
        assert str(broken) in status.message
        # Outputs continue from the table in force.
        wrench, _patch, _state = wheel.send(30.0, 0.02)
        assert wrench.wrench.force.z > 0.0
        # A good table file loads and clears the error.
        good = cache_path('bias_ply_7.50x14', 'viscous')
        (result,) = wheel.peer.set_parameters(NODE, {'table_path': str(good)})
        assert result.successful, result.reason

        def table_is(path):
            return [s for s in diagnostic_statuses(wheel.diagnostics, NODE)
                    if 'cannot load' not in s.message
                    and {kv.key: kv.value for kv in s.values}.get('table') == str(path)]
        wheel.clear()
        assert wheel.peer.publish_until(
            [(wheel.deflection, Float64(data=0.02)), (wheel.speed, Float64(data=30.0))],
            lambda: table_is(good), 20.0)
    finally:
        wheel.peer.set_parameters(NODE, {'table_path': ''})


BILLION_LAUGHS = '\n'.join(
    ['name: &a0 "lol"'] + [f'k{i}: &a{i} [' + ', '.join([f'*a{i - 1}'] * 9) + ']'
                           for i in range(1, 9)])


def test_an_alias_bomb_tire_is_refused_short_and_the_old_table_serves(wheel, tmp_path):
    # Issue 17: a 425-byte tire YAML of aliases stalled the node 20 s at 4.4 GB, and every
    # /diagnostics message then carried the expanded value (72 MB).
    bomb = tmp_path / 'bomb.yaml'
    bomb.write_text(BILLION_LAUGHS)
    (result,) = wheel.peer.set_parameters(NODE, {'tire': str(bomb)})
    try:
        if result.successful:      # the path is fine; loading the file is the post-set step
            status = wheel.status_matching(2, 'previous table', timeout=15.0)
            message = status.message
        else:
            message = result.reason
        assert 'alias' in message or 'anchor' in message, message
        assert len(message) < 2000
        wrench, _patch, _state = wheel.send(30.0, 0.02)     # the old table still serves
        assert wrench.wrench.force.z > 0.0
        sizes = [len(s.message) for s in diagnostic_statuses(wheel.diagnostics, NODE)]
        assert max(sizes) < 4000
    finally:
        wheel.peer.set_parameters(NODE, {'tire': 'bias_ply_7.50x14'})
