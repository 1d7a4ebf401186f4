"""
The simulator's scenarios: each one's road and initial state (no ROS here).

- ``settle``: flat road, at rest, released with every tire just touching the road (H = 0) and
  the struts at their design position: the car sinks until the tire loads carry its weight.
  (Not dropped from higher up: step 0's answers are what shows that every wheel is
  connected, and a wheel off the road gives none, ``run``.)
- ``coastdown``: flat road, rolling at a speed (default 120 km/h) from its static equilibrium
  at that speed; no aerodynamic drag and a frictionless road, so only the tires' rolling
  resistance slows it: how rolling resistance is measured on real cars.
- ``drive``: the same start at speed (default 80 km/h) on a road with a height profile: gentle
  undulations and a pothole every 25 m (3 cm deep, 0.4 m long) that the rear wheels,
  the lighter ones, leave the road over for a few steps at 80 km/h.

The static equilibrium of a start at speed is found before the run, by a quiet pre-roll of the
same model with extra damping on every degree of freedom and the tire's load taken from the
lookup table directly (coupling ``force``; the one the nodes serve) or from MuJoCo's contact
(``estimate``), at the start speed's wheel speed: so the run measures the tires, not a drop.
"""

import dataclasses
import math

import numpy as np

from tire_shell_ros.sim.road import Road

SCENARIOS = ('settle', 'coastdown', 'drive')
DEFAULT_SPEED_KMH = {'settle': 0.0, 'coastdown': 120.0, 'drive': 80.0}
# The pre-roll: extra damping on every degree of freedom [N s/m, N m s/rad], until every
# velocity is below RELAX_SPEED [m/s, rad/s], for at most RELAX_MAX_S of simulated time.
RELAX_DAMPING = 4000.0
RELAX_SPEED = 1e-7
RELAX_MAX_S = 10.0
# The drive road: undulations (wavelength [m], amplitude [m]) and potholes (every, long, deep
# [m]).
DRIVE_WAVES = ((31.0, 0.004), (11.0, 0.002))
DRIVE_POTHOLE_EVERY_M = 25.0
DRIVE_POTHOLE_LENGTH_M = 0.4
DRIVE_POTHOLE_DEPTH_M = 0.03
DRIVE_SAMPLE_M = 0.05
DRIVE_LEAD_IN_M = 10.0          # flat road under the car at the start


@dataclasses.dataclass(frozen=True)
class Scenario:
    """A scenario's name, road and start speed [m/s]."""

    name: str
    road: Road
    speed_mps: float

    @property
    def relaxed_start(self):
        """Whether the run starts from the static equilibrium (else: tires just touching)."""
        return self.name != 'settle'


def drive_road(length_m):
    """Return the drive scenario's road over ``length_m`` [m] ahead of a flat lead-in."""
    x = np.arange(-DRIVE_LEAD_IN_M, length_m + DRIVE_SAMPLE_M, DRIVE_SAMPLE_M)
    ahead = np.clip(x, 0.0, None)
    z = np.zeros_like(x)
    ramp = np.clip(ahead / 10.0, 0.0, 1.0)        # the undulations fade in over 10 m
    for wavelength, amplitude in DRIVE_WAVES:
        z += ramp * amplitude * np.sin(2 * math.pi * ahead / wavelength)
    phase = np.mod(ahead, DRIVE_POTHOLE_EVERY_M) - (DRIVE_POTHOLE_EVERY_M
                                                     - DRIVE_POTHOLE_LENGTH_M)
    in_pothole = (phase >= 0.0) & (ahead > 0.0)
    z -= np.where(in_pothole, DRIVE_POTHOLE_DEPTH_M / 2
                  * (1 - np.cos(2 * math.pi * phase / DRIVE_POTHOLE_LENGTH_M)), 0.0)
    return Road(x, z)


def make_scenario(name, duration_s, speed_kmh=None, wheelbase_m=5.0):
    """
    Return the ``Scenario`` ``name`` for a run of ``duration_s`` [s].

    ``speed_kmh`` None: the scenario's default start speed. ``wheelbase_m``: how far behind
    the origin the road must reach (the rear wheels).
    """
    if name not in SCENARIOS:
        raise ValueError(f'scenario must be one of {", ".join(SCENARIOS)}; got {name!r}')
    speed = (DEFAULT_SPEED_KMH[name] if speed_kmh is None else float(speed_kmh)) / 3.6
    if name == 'drive':
        road = drive_road(abs(speed) * duration_s + 2 * wheelbase_m + 10.0)
    else:
        road = Road()
    return Scenario(name=name, road=road, speed_mps=speed)


def start(vehicle, scenario, tire_load=None):
    """
    Put ``vehicle`` in the scenario's initial state.

    Parameters
    ----------
    vehicle : vehicle.Vehicle
        Reset here.
    scenario : Scenario
        Its start.
    tire_load : callable, optional
        ``tire_load(omega_rad_s, deflection_m) -> load_N`` (arrays, per wheel): the tire's
        load for the pre-roll of coupling ``force``; None with MuJoCo's contact (``estimate``).

    Returns
    -------
    int
        Pre-roll steps taken (0 for a start with the tires just touching).

    """
    vehicle.reset()
    vehicle.reset(z_m=float(vehicle.data.qpos[vehicle.free_qpos + 2])
                  + vehicle.wheel_height_above_road(0.0))
    if not scenario.relaxed_start:
        return 0
    steps = relax(vehicle, scenario.speed_mps / vehicle.a0, tire_load)
    vehicle.data.qvel[:] = 0.0
    vehicle.data.qvel[vehicle.free_dof] = scenario.speed_mps
    vehicle.angles_rad[:] = 0.0
    vehicle.data.time = 0.0
    vehicle.forward()
    return steps


def relax(vehicle, omega_rad_s, tire_load=None):
    """
    Let the car sink to its static equilibrium, heavily damped, at wheel speed ``omega_rad_s``.

    Returns the steps taken; the car is left at rest there (its damping restored).
    """
    model = vehicle.model
    damping = model.dof_damping.copy()
    model.dof_damping[:] = damping + RELAX_DAMPING
    omega = np.full(vehicle.n, float(omega_rad_s))
    zeros = np.zeros(vehicle.n)
    steps = int(RELAX_MAX_S / vehicle.step_s)
    try:
        for k in range(steps):
            deflection, _speed = vehicle.wheel_kinematics()
            if tire_load is not None:
                load = np.where(deflection > 0.0, tire_load(omega, np.maximum(deflection, 0.0)),
                                0.0)
                vehicle.apply_tire_forces(zeros, load)
            vehicle.step()
            if k > 10 and np.abs(vehicle.data.qvel).max() < RELAX_SPEED:
                return k + 1
        return steps
    finally:
        model.dof_damping[:] = damping
        vehicle.data.xfrc_applied[:] = 0.0
