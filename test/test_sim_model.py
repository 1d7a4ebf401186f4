"""
The simulator's pieces without ROS: vehicle files, the MuJoCo model, road, scenarios, CDR.

The physics checks here use the lookup table in-process as the tire (what the nodes serve),
so they say what the MuJoCo side does with a tire's wrench: which way each force acts, where
the weight goes, that the contact geometry is the tire's, that the height field is the road.
test_sim.py runs the same with the real nodes in the loop.
"""

import json
import math
import re

from geometry_msgs.msg import WrenchStamped
import mujoco
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray

from tire_shell_ros import paths
from tire_shell_ros.outputs import STATE_FIELDS
from tire_shell_ros.sim import cdr_messages, options, scenarios
from tire_shell_ros.sim.road import Road
from tire_shell_ros.sim.vehicle import Vehicle, VehicleModelError
from tire_shell_ros.sim.vehicle_file import load_vehicle, MODEL_FILE_LIMIT_BYTES, VehicleFileError
from tire_shell_ros.table import default_table
from tire_shell_ros.tire_file import load_tire

G = 9.80665


@pytest.fixture(scope='module')
def spec():
    return load_vehicle()


@pytest.fixture(scope='module')
def table():
    return default_table('bias_ply_7.50x14', 'viscous')


def make_vehicle(spec, road=None, contact=False, step_s=0.002):
    a0 = load_tire(spec.tire).outer_radius_m
    return Vehicle(spec, tire_radius_m=a0, step_s=step_s, road=road, contact=contact)


def static_shares(vehicle):
    """Front and rear wheel loads [N] that carry the weight: moments about the axles."""
    com = vehicle.centre_of_mass()
    centres = vehicle.wheel_centres()
    front_x, rear_x = centres[0, 0], centres[2, 0]
    weight = vehicle.total_mass_kg * G
    return (weight * (com[0] - rear_x) / (front_x - rear_x) / 2,
            weight * (front_x - com[0]) / (front_x - rear_x) / 2)


def table_tire(table):
    def load(omega, deflection):
        return np.asarray(table.lookup(omega, deflection)['load_N'])
    return load


# ------------------------------------------------------------------------- vehicle files
def test_the_shipped_vehicle_names_its_model_tire_and_wheels(spec):
    assert spec.name == 'sedan_7.50x14' and spec.model_path.is_file()
    assert spec.tire == 'bias_ply_7.50x14'
    assert spec.wheel_names == ('fl', 'fr', 'rl', 'rr')
    # config/params.yaml's wheel_joint names
    assert [w.joint for w in spec.wheels] == [f'{w}_wheel_joint' for w in spec.wheel_names]


@pytest.mark.parametrize('text, message', [
    ('[1, 2]', 'a vehicle file is a mapping'),
    ('name: x\nmodel: m.xml\ntire: t\nchassis_body: c\nwheels: {}\n', 'wheels must map'),
    ('model: nothere.xml\ntire: t\nchassis_body: c\n'
     'wheels: {fl: {body: b, strut: s, geom: g, joint: j}}\n', 'does not exist'),
    ('model: m.xml\ntire: t\nchassis_body: c\n'
     'wheels: {fl: {body: b, strut: s, geom: g}}\n', 'missing field joint'),
    ('model: m.xml\ntire: t\nchassis_body: c\nspeed: 3\n'
     'wheels: {fl: {body: b, strut: s, geom: g, joint: j}}\n', 'unknown field(s) speed'),
    ('a: &x 1\nb: *x\n', 'anchors and aliases'),
])
def test_a_bad_vehicle_file_is_refused_with_the_reason(tmp_path, text, message):
    (tmp_path / 'm.xml').write_text('<mujoco/>')
    path = tmp_path / 'car.yaml'
    path.write_text(text)
    with pytest.raises(VehicleFileError, match=re.escape(message)):
        load_vehicle(path)


def test_a_model_file_past_the_limit_is_refused_before_mujoco_reads_it(tmp_path):
    with open(tmp_path / 'huge.xml', 'wb') as handle:
        handle.truncate(MODEL_FILE_LIMIT_BYTES + 1)            # sparse: no disk used
    path = tmp_path / 'car.yaml'
    path.write_text('model: huge.xml\ntire: t\nchassis_body: c\n'
                    'wheels: {fl: {body: b, strut: s, geom: g, joint: j}}\n')
    with pytest.raises(VehicleFileError, match='byte limit'):
        load_vehicle(path)


def test_an_unknown_vehicle_name_lists_the_shipped_ones():
    with pytest.raises(VehicleFileError, match='sedan_7.50x14'):
        load_vehicle('no_such_car')


def test_a_model_without_the_named_parts_or_the_tire_size_is_refused(spec, tmp_path):
    text = spec.model_path.read_text()
    wrong = tmp_path / 'wrong.xml'
    wrong.write_text(text.replace('size="0.33909"', 'size="0.30"', 1))
    with pytest.raises(VehicleModelError, match="tire's outer radius"):
        make_vehicle(type(spec)(**{**spec.__dict__, 'model_path': wrong}))
    with pytest.raises(VehicleModelError, match="no body named 'nothing'"):
        make_vehicle(type(spec)(**{**spec.__dict__, 'chassis_body': 'nothing'}))


# ---------------------------------------------------------------------------- the model
def test_the_vehicle_mass_is_every_body_and_the_wheels_do_not_spin(spec):
    vehicle = make_vehicle(spec)
    assert vehicle.total_mass_kg == pytest.approx(1550.0)
    # No hinge: the wheels' rolling is imposed, so no spin inertia adds an equivalent mass.
    hinges = [j for j in range(vehicle.model.njnt)
              if vehicle.model.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE]
    assert hinges == []


def test_deflection_is_a0_minus_the_height_above_the_road(spec):
    vehicle = make_vehicle(spec)
    vehicle.reset()
    vehicle.reset(z_m=float(vehicle.data.qpos[2]) + vehicle.wheel_height_above_road(-0.02))
    deflection, omega = vehicle.wheel_kinematics()
    np.testing.assert_allclose(deflection, 0.02, atol=1e-12)
    np.testing.assert_array_equal(omega, 0.0)
    vehicle.reset(speed_mps=20.0)
    _deflection, omega = vehicle.wheel_kinematics()
    np.testing.assert_allclose(omega, 20.0 / vehicle.a0)     # Ω = V / a0


def test_the_tire_forces_push_the_wheel_up_and_back(spec):
    vehicle = make_vehicle(spec)
    vehicle.reset(speed_mps=10.0)
    vehicle.wheel_kinematics()
    vehicle.apply_tire_forces([-100.0] * 4, [5000.0] * 4)    # force.x = -drag, force.z = load
    np.testing.assert_allclose(vehicle.data.xfrc_applied[vehicle.bodies, :3],
                               [[-100.0, 0.0, 5000.0]] * 4)
    before = vehicle.com_velocity_x()
    vehicle.step()
    # The centre of mass: 400 N back on 1550 kg, whatever the pitch does (to the 1e-5 that
    # MuJoCo's implicit integration of the strut dampers moves momentum).
    acceleration = (vehicle.com_velocity_x() - before) / vehicle.step_s
    assert acceleration == pytest.approx(-400.0 / 1550.0, rel=1e-4)


def test_on_a_slope_the_wrench_frame_follows_the_road(spec):
    road = Road([-100.0, 100.0], [-10.0, 10.0])              # 10 % up
    vehicle = make_vehicle(spec, road=road)
    vehicle.reset()
    vehicle.wheel_kinematics()
    vehicle.apply_tire_forces([0.0] * 4, [1000.0] * 4)
    force = vehicle.data.xfrc_applied[vehicle.bodies[0], :3]
    np.testing.assert_allclose(force, np.array([-0.1, 0.0, 1.0]) * 1000.0 / math.sqrt(1.01))


def test_the_table_tire_carries_the_weight_in_its_shares(spec, table):
    vehicle = make_vehicle(spec)
    scenario = scenarios.make_scenario('coastdown', 1.0, speed_kmh=0.0)
    steps = scenarios.start(vehicle, scenario, table_tire(table))
    assert 10 < steps < scenarios.RELAX_MAX_S / vehicle.step_s     # converged
    deflection, omega = vehicle.wheel_kinematics()
    loads = np.asarray(table.lookup(omega, deflection)['load_N'])
    front, rear = static_shares(vehicle)
    np.testing.assert_allclose(loads, [front, front, rear, rear], rtol=1e-4)
    assert loads.sum() == pytest.approx(vehicle.total_mass_kg * G, rel=1e-4)


def test_the_contact_sphere_rests_on_the_height_field_where_the_road_is(spec):
    road = scenarios.drive_road(60.0)
    vehicle = make_vehicle(spec, road=road, contact=True)
    x_at = 31.3                                              # on an undulation
    vehicle.reset(x_m=x_at)
    centres = vehicle.wheel_centres()
    clearance = centres[:, 2] - road.height(centres[:, 0]) - vehicle.a0
    assert np.ptp(clearance) > 0.002                         # the wheels are at other heights
    vehicle.reset(x_m=x_at, struts_m=-(clearance + 0.001))   # each tire 1 mm into the road
    loads = vehicle.contact_loads()
    assert (loads > 0.0).all()
    deepest = {}
    for i in range(vehicle.data.ncon):
        contact = vehicle.data.contact[i]
        deepest[contact.geom2] = min(deepest.get(contact.geom2, 0.0), contact.dist)
    assert sorted(deepest) == sorted(vehicle.geoms)
    np.testing.assert_allclose(list(deepest.values()), -0.001, atol=2e-5)


def test_the_drive_road_has_potholes_a_rear_wheel_leaves_the_road_over(spec, table):
    road = scenarios.drive_road(60.0)
    assert road.height(0.0) == pytest.approx(0.0, abs=1e-12) and road.height(-5.0) == 0.0
    assert road.height(25.0 - scenarios.DRIVE_POTHOLE_LENGTH_M / 2) == pytest.approx(
        -scenarios.DRIVE_POTHOLE_DEPTH_M, abs=0.006)
    vehicle = make_vehicle(spec, road=road)
    scenario = scenarios.Scenario('drive', road, 80 / 3.6)
    scenarios.start(vehicle, scenario, table_tire(table))
    low = np.full(4, np.inf)
    high = np.zeros(4)
    for _ in range(int(1.5 / vehicle.step_s)):
        deflection, omega = vehicle.wheel_kinematics()
        result = table.lookup(omega, np.maximum(deflection, 0.0))
        on = deflection >= 0.0
        vehicle.apply_tire_forces(np.where(on, -result['drag_N'], 0.0),
                                  np.where(on, result['load_N'], 0.0))
        vehicle.step(omega)
        low, high = np.minimum(low, deflection), np.maximum(high, deflection)
    assert (low[2:] < 0.0).all()                       # the rear wheels leave the road
    assert (high < table.deflection_range[1]).all()    # and nothing leaves the table


# ------------------------------------------------------------------------------- options
def test_options_refuse_what_the_specs_refuse():
    assert options.check(options.SimOptions()) == options.SimOptions()
    for change, message in (({'duration': -1.0}, 'duration must be between'),
                            ({'scenario': 'fly'}, 'scenario must be one of'),
                            ({'speed_kmh': -0.5}, 'speed_kmh must be >= 0'),
                            ({'duration': 0.001, 'step_rate': 500.0}, 'shorter than one step'),
                            ({'step_rate': float('nan')}, 'step_rate must be between')):
        with pytest.raises(ValueError, match=message):
            options.check(options.SimOptions(**change))


# ----------------------------------------------------------------------------------- CDR
def test_the_published_bytes_are_the_messages_rclpy_reads():
    clock = cdr_messages.clock_message()
    clock.set_stamp(12_345_678_901)
    assert deserialize_message(clock.bytes(), Clock).clock.sec == 12
    assert deserialize_message(clock.bytes(), Clock).clock.nanosec == 345_678_901
    assert deserialize_message(cdr_messages.float64_bytes(0.0271), Float64).data == 0.0271
    names = ['fl_wheel_joint', 'fr_wheel_joint', 'rl_wheel_joint', 'rr_wheel_joint']
    joints = cdr_messages.joint_state_message(names)
    joints.set_stamp(3_002_000_000)
    joints.pack('position', 1.0, 2.0, 3.0, 4.0)
    joints.pack('velocity', 98.3, 98.3, 98.2, -0.5)
    state = deserialize_message(joints.bytes(), JointState)
    assert (state.header.stamp.sec, state.header.stamp.nanosec) == (3, 2_000_000)
    assert list(state.name) == names and list(state.effort) == []
    assert list(state.position) == [1.0, 2.0, 3.0, 4.0]
    assert list(state.velocity) == [98.3, 98.3, 98.2, -0.5]
    odom = cdr_messages.odometry_message()
    odom.set_stamp(7)
    odom.pack('pose', 1.0, 2.0, 0.3, 0.0, 0.01, 0.0, 0.99995)
    odom.pack('twist', 33.3, 0.0, -0.01, 0.0, 0.002, 0.0)
    message = deserialize_message(odom.bytes(), Odometry)
    assert (message.header.frame_id, message.child_frame_id) == ('odom', 'base_link')
    assert message.header.stamp.nanosec == 7
    assert message.pose.pose.position.z == 0.3 and message.pose.pose.orientation.w == 0.99995
    assert message.twist.twist.linear.x == 33.3 and message.twist.twist.angular.y == 0.002
    assert list(message.pose.covariance) == [0.0] * 36


@pytest.mark.parametrize('frame_id', ['', 'fl_wheel', 'a_longer_frame_name'])
def test_a_wrench_is_read_from_its_bytes(frame_id):
    msg = WrenchStamped()
    msg.header.stamp.sec, msg.header.stamp.nanosec = 4, 2_000_000
    msg.header.frame_id = frame_id
    msg.wrench.force.x, msg.wrench.force.z, msg.wrench.torque.y = -155.4, 4111.9, -52.7
    assert cdr_messages.read_wrench(serialize_message(msg)) == (
        4_002_000_000, -155.4, 0.0, 4111.9, 0.0, -52.7, 0.0)
    assert cdr_messages.read_wrench(b'\x00\x00\x00\x00' + bytes(60)) is None   # big endian


# ------------------------------------------------------------------------ Foxglove layout
def _layout_leaves(node):
    if isinstance(node, str):
        return [node]
    return _layout_leaves(node['first']) + _layout_leaves(node['second'])


def test_the_sim_layout_plots_real_fields_of_the_sim_topics():
    layout = json.loads((paths.config_dir() / 'foxglove_layout_sim.json').read_text())
    assert sorted(_layout_leaves(layout['layout'])) == sorted(layout['configById'])
    names = ['fl_wheel_joint', 'fr_wheel_joint', 'rl_wheel_joint', 'rr_wheel_joint']
    messages = {'/odom': Odometry(), '/joint_states': JointState(name=names,
                                                                 velocity=[0.0] * 4)}
    for wheel in ('fl', 'fr', 'rl', 'rr'):
        messages[f'/{wheel}/tire_wrench'] = WrenchStamped()
        messages[f'/{wheel}/deflection'] = Float64()
        messages[f'/{wheel}/tire_state'] = Float64MultiArray(data=[0.0] * len(STATE_FIELDS))
    plotted = []
    for panel, config in layout['configById'].items():
        for series in config.get('paths', []):
            topic, _dot, fields = series['value'].partition('.')
            value = messages[topic]
            for part in fields.split('.'):
                match = re.fullmatch(r'(\w+)(?:\[(\d+)\])?', part)
                value = getattr(value, match.group(1))
                if match.group(2) is not None:
                    value = value[int(match.group(2))]
            assert isinstance(value, float), (panel, series['value'])
            plotted.append(series['value'])
            if topic.endswith('/tire_state'):
                assert series['label'].split()[1] == STATE_FIELDS[int(match.group(2))]
    assert '/odom.twist.twist.linear.x' in plotted
    assert {f'/{w}/tire_wrench.wrench.force.z' for w in ('fl', 'fr', 'rl', 'rr')} <= set(plotted)
