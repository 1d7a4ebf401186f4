"""
The vehicle in MuJoCo: the model with its road, one step, the wheels' kinematics, the tire wrench.

No ROS here. A ``Vehicle`` compiles a vehicle file's MJCF model (``vehicle_file``) with the
road added (``road.Road``): a plane, or a height field of the road's samples; each step it
tells, per wheel, the deflection and wheel speed the tire needs and applies the tire's wrench.

The wheel frame of a tire wrench (REP 103, ``node/messages.py``): origin at the wheel centre,
z along the road's normal under the wheel (up), x along the road in the chassis' heading
(forward), y left. The wrench is the road's action on the tire, so ``force.z`` (+load) holds
the corner up and ``force.x`` (-drag) slows it. Both are applied at the wheel body's centre,
in world coordinates, through ``xfrc_applied``. ``torque.y`` (the rolling moment) is not
applied: the wheels do not spin in the model (their rolling is imposed, Ω = V / a0, and has
no inertia), and the drag is that moment's equivalent force at the axle (the report: drag =
moment / axle height), so applying both would count it twice.

The deflection is H = a0 - (wheel-centre height above the road under it): the undeformed tire
of outer radius a0 touches the road at H = 0, and H < 0 is a wheel off the ground.
"""

import math

import mujoco
import numpy as np

from tire_shell_ros.sim.road import Road

# The largest difference between a wheel's contact sphere and the tire's a0 accepted [m]:
# the contact geom is the tire, so it must have the tire's size.
RADIUS_TOLERANCE_M = 1e-3
# A height field sample every this many metres (coupling estimate on a road whose samples are
# not evenly spaced; evenly spaced ones are the height field's own).
HFIELD_SPACING_M = 0.02
# Half-width of the road's height field [m]: wider than any track.
HFIELD_HALF_WIDTH_M = 3.0


class VehicleModelError(ValueError):
    """The MJCF model does not have what the vehicle file names, or not as the simulator needs."""


def _id(model, kind, name, what):
    index = mujoco.mj_name2id(model, kind, name)
    if index < 0:
        raise VehicleModelError(f'the model has no {what} named {name!r}')
    return index


def _add_road(spec, road, contact):
    """Add the road to an ``MjSpec``: a plane, or a height field of ``road``'s samples."""
    flags = {'contype': 1 if contact else 0, 'conaffinity': 1 if contact else 0, 'condim': 1,
             'rgba': [0.35, 0.35, 0.35, 1.0]}
    if road.flat:
        spec.worldbody.add_geom(name='road', type=mujoco.mjtGeom.mjGEOM_PLANE,
                                size=[0.0, 0.0, 1.0], **flags)
        return
    first, last = road.extent_m
    steps = np.diff(road.x_m)
    if np.allclose(steps, steps[0], rtol=1e-9, atol=0.0):
        x = road.x_m                 # evenly spaced: the height field is the road itself
    else:
        columns = max(2, int(math.ceil((last - first) / HFIELD_SPACING_M)) + 1)
        x = np.linspace(first, last, columns)
    columns = x.size
    z = road.height(x)
    low, high = float(z.min()), float(z.max())
    span = max(high - low, 1e-6)
    rows = 2                         # the profile is the same across the width
    elevation = np.tile((z - low) / span, rows)
    spec.add_hfield(name='road', size=[(last - first) / 2, HFIELD_HALF_WIDTH_M, span, 0.1],
                    nrow=rows, ncol=columns, userdata=elevation.tolist())
    spec.worldbody.add_geom(name='road', type=mujoco.mjtGeom.mjGEOM_HFIELD, hfieldname='road',
                            pos=[(first + last) / 2, 0.0, low], **flags)


class Vehicle:
    """
    A vehicle file's model on a road, stepped at a fixed time step.

    Parameters
    ----------
    spec : vehicle_file.VehicleSpec
        What to simulate.
    tire_radius_m : float
        The tire's outer radius a0 [m] (its tire file's ``outer_radius_m``).
    step_s : float
        Time step [s].
    road : road.Road, optional
        Default: flat.
    contact : bool
        MuJoCo's own frictionless wheel contact on (coupling ``estimate``) or off (``force``).

    """

    def __init__(self, spec, *, tire_radius_m, step_s, road=None, contact=False):
        self.spec = spec
        self.road = road or Road()
        self.a0 = float(tire_radius_m)
        self.contact = bool(contact)
        try:
            mj_spec = mujoco.MjSpec.from_file(str(spec.model_path))
        except Exception as exc:  # MuJoCo raises ValueError with the parser's message
            raise VehicleModelError(f'{spec.model_path}: {exc}') from None
        _add_road(mj_spec, self.road, self.contact)
        for wheel in spec.wheels:
            geom = mj_spec.geom(wheel.geom)
            if geom is None:
                raise VehicleModelError(f'{spec.model_path}: no geom named {wheel.geom!r}')
            # Set before compiling: the broad phase also reads masks compiled per body.
            geom.contype = geom.conaffinity = 1 if self.contact else 0
            geom.condim = 1                   # frictionless: the report's road
        mj_spec.option.timestep = float(step_s)
        # step() splits mj_step in two, which is exact for the Euler integrator only.
        mj_spec.option.integrator = mujoco.mjtIntegrator.mjINT_EULER
        try:
            self.model = mj_spec.compile()
        except Exception as exc:
            raise VehicleModelError(f'{spec.model_path}: {exc}') from None
        self.data = mujoco.MjData(self.model)
        self._find_parts()
        self.names = spec.wheel_names
        self.n = len(self.names)
        self.total_mass_kg = float(self.model.body_mass.sum())
        self._velocity = np.zeros(6)
        self._contact_force = np.zeros(6)
        self.angles_rad = np.zeros(self.n)

    def _find_parts(self):
        model, spec = self.model, self.spec
        self.chassis = _id(model, mujoco.mjtObj.mjOBJ_BODY, spec.chassis_body, 'body')
        free = [j for j in range(model.njnt) if model.jnt_bodyid[j] == self.chassis
                and model.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE]
        if not free:
            raise VehicleModelError(f'chassis body {spec.chassis_body!r} has no free joint')
        self.free_qpos = int(model.jnt_qposadr[free[0]])
        self.free_dof = int(model.jnt_dofadr[free[0]])
        self.bodies, self.strut_qpos, self.strut_dof, self.geoms = [], [], [], []
        for wheel in spec.wheels:
            body = _id(model, mujoco.mjtObj.mjOBJ_BODY, wheel.body, 'body')
            strut = _id(model, mujoco.mjtObj.mjOBJ_JOINT, wheel.strut, 'joint')
            geom = _id(model, mujoco.mjtObj.mjOBJ_GEOM, wheel.geom, 'geom')
            if (model.jnt_type[strut] != mujoco.mjtJoint.mjJNT_SLIDE
                    or model.jnt_bodyid[strut] != body):
                raise VehicleModelError(f'strut {wheel.strut!r} must be a slide joint of body '
                                        f'{wheel.body!r}')
            if model.geom_bodyid[geom] != body or model.geom_type[geom] != \
                    mujoco.mjtGeom.mjGEOM_SPHERE:
                raise VehicleModelError(f'geom {wheel.geom!r} must be a sphere of body '
                                        f'{wheel.body!r}')
            radius = float(model.geom_size[geom][0])
            if abs(radius - self.a0) > RADIUS_TOLERANCE_M:
                raise VehicleModelError(
                    f'geom {wheel.geom!r} has radius {radius:g} m, the tire a0 = {self.a0:g} m: '
                    "make the contact sphere the tire's outer radius")
            ancestor = body
            while ancestor not in (0, self.chassis):
                ancestor = int(model.body_parentid[ancestor])
            if ancestor != self.chassis:
                raise VehicleModelError(f'wheel body {wheel.body!r} is not part of the chassis')
            self.bodies.append(body)
            self.strut_qpos.append(int(model.jnt_qposadr[strut]))
            self.strut_dof.append(int(model.jnt_dofadr[strut]))
            self.geoms.append(geom)
        self._geom_wheel = {g: k for k, g in enumerate(self.geoms)}

    # ------------------------------------------------------------------ state
    @property
    def step_s(self):
        """The time step [s]."""
        return float(self.model.opt.timestep)

    def reset(self, *, x_m=0.0, z_m=None, speed_mps=0.0, struts_m=None):
        """
        Put the car at rest or rolling: level, heading +x, chassis origin at (``x_m``, 0, ``z_m``).

        ``z_m`` None: the chassis origin as high as the model's own. ``struts_m``: the strut
        positions (None: 0, the design ride height). Every body moves at ``speed_mps`` along x.
        """
        model, data = self.model, self.data
        mujoco.mj_resetData(model, data)
        q = self.free_qpos
        data.qpos[q] = x_m
        if z_m is not None:
            data.qpos[q + 2] = z_m
        data.qpos[q + 3:q + 7] = (1.0, 0.0, 0.0, 0.0)
        if struts_m is not None:
            data.qpos[self.strut_qpos] = struts_m
        data.qvel[self.free_dof] = speed_mps
        self.angles_rad[:] = 0.0
        mujoco.mj_forward(model, data)

    def forward(self):
        """Recompute everything derived from the state (after setting it by hand)."""
        mujoco.mj_forward(self.model, self.data)

    def wheel_centres(self):
        """Wheel-centre positions in the world [m], one row per wheel."""
        return self.data.xpos[self.bodies]

    def wheel_height_above_road(self, offset_m=0.0):
        """
        Chassis height change [m] that puts every wheel centre ``offset_m`` above a0.

        The chassis' z is moved by the returned amount so the lowest wheel centre sits at
        a0 + ``offset_m`` above the road under it (offset 0: the tires just touch).
        """
        centres = self.wheel_centres()
        clearance = centres[:, 2] - self.road.height(centres[:, 0]) - self.a0
        return offset_m - float(clearance.min())

    def road_frames(self, centres):
        """Return the road's tangent (forward) and normal (up) under each centre, (n, 3) each."""
        heading = self.data.xmat[self.chassis].reshape(3, 3)[:, 0].copy()
        heading[2] = 0.0
        norm = math.hypot(heading[0], heading[1])
        hx, hy = (heading[0] / norm, heading[1] / norm) if norm > 0.0 else (1.0, 0.0)
        slope = self.road.slope(centres[:, 0])
        tangent = np.empty((self.n, 3))
        tangent[:, 0], tangent[:, 1], tangent[:, 2] = hx, hy, slope * hx
        tangent /= np.linalg.norm(tangent, axis=1)[:, None]
        normal = np.empty((self.n, 3))
        normal[:, 0], normal[:, 1], normal[:, 2] = -slope, 0.0, 1.0
        normal /= np.sqrt(1.0 + slope * slope)[:, None]
        return tangent, normal

    def wheel_kinematics(self):
        """
        Return what each tire needs now: deflection H [m] and wheel speed Ω [rad/s].

        H = a0 - (centre height above the road under it); Ω = (centre velocity along the road
        in the heading) / a0: rolling imposed, no slip (the report's frictionless road).
        """
        centres = self.wheel_centres()
        deflection = self.a0 - (centres[:, 2] - self.road.height(centres[:, 0]))
        tangent, normal = self.road_frames(centres)
        speed = np.empty(self.n)
        velocity = self._velocity
        for k, body in enumerate(self.bodies):
            mujoco.mj_objectVelocity(self.model, self.data, mujoco.mjtObj.mjOBJ_XBODY, body,
                                     velocity, 0)
            speed[k] = velocity[3:] @ tangent[k]
        self._frames = (tangent, normal)
        return deflection, speed / self.a0

    def apply_tire_forces(self, force_x_N, force_z_N):
        """
        Apply each tire's force (wheel frame: x forward along the road, z its normal) [N].

        Uses the road frames of the last ``wheel_kinematics`` call (the step's state).
        """
        tangent, normal = self._frames
        world = (np.asarray(force_x_N, dtype=float)[:, None] * tangent
                 + np.asarray(force_z_N, dtype=float)[:, None] * normal)
        self.data.xfrc_applied[self.bodies, :3] = world

    def contact_loads(self):
        """
        Return MuJoCo's normal contact force on each wheel now [N] (coupling ``estimate``).

        The constraint forces of this state are solved here, with the tire forces still
        applied from the step before (this step's come back from the nodes in answer to these
        loads); ``step`` solves them again with this step's.
        """
        model, data = self.model, self.data
        mujoco.mj_fwdActuation(model, data)
        mujoco.mj_fwdAcceleration(model, data)
        mujoco.mj_fwdConstraint(model, data)
        loads = np.zeros(self.n)
        force, wheel_of = self._contact_force, self._geom_wheel
        for i in range(data.ncon):
            contact = data.contact[i]
            k = wheel_of.get(contact.geom1, wheel_of.get(contact.geom2))
            if k is not None:
                mujoco.mj_contactForce(model, data, i, force)
                loads[k] += force[0]
        return loads

    def step(self, omega_rad_s=None):
        """
        Advance one time step; the wheels turn by ``omega_rad_s`` * step (JointState angle).

        ``mj_step`` split in two (exact for MuJoCo's Euler integrator): ``mj_step2`` applies
        the forces set for this state and integrates; ``mj_step1`` then computes the new
        state's positions and velocities, so what the wheels are asked next (and every
        position or velocity read here) is the state after the step, not before it.
        """
        mujoco.mj_step2(self.model, self.data)
        mujoco.mj_step1(self.model, self.data)
        if omega_rad_s is not None:
            self.angles_rad += np.asarray(omega_rad_s) * self.step_s

    def forward_speed_mps(self):
        """Return the chassis origin's velocity along its own x axis [m/s] (odometry's)."""
        return float(self.chassis_twist()[3])

    def chassis_twist(self):
        """Chassis (base_link) angular and linear velocity in its own frame: 6 values."""
        twist = np.zeros(6)
        # mjOBJ_XBODY: the body's own frame (base_link); mjOBJ_BODY would be its inertial frame.
        mujoco.mj_objectVelocity(self.model, self.data, mujoco.mjtObj.mjOBJ_XBODY,
                                 self.chassis, twist, 1)
        return twist

    def chassis_pose(self):
        """Chassis position [m] and orientation quaternion (w, x, y, z) in the world."""
        return self.data.xpos[self.chassis].copy(), self.data.xquat[self.chassis].copy()

    def centre_of_mass(self):
        """Return the whole vehicle's centre of mass in the world [m] (wheels included)."""
        return self.data.subtree_com[self.chassis].copy()

    def com_velocity_x(self):
        """Return the whole vehicle's centre-of-mass velocity along world x [m/s]."""
        model, data = self.model, self.data
        total = 0.0
        velocity = self._velocity
        for body in range(1, model.nbody):
            # mjOBJ_BODY: at the body's centre of mass.
            mujoco.mj_objectVelocity(model, data, mujoco.mjtObj.mjOBJ_BODY, body, velocity, 0)
            total += model.body_mass[body] * velocity[3]
        return total / self.total_mass_kg
