"""
The output fields every consumer shares: node, offline ``process``, monitor and plots.

``STATE_FIELDS`` is the order of ``tire_state`` (std_msgs/Float64MultiArray, one labeled
dimension per field); ``PATCH_FIELDS`` the order of ``patch_edges``. Adding a field at the end is
fine; renaming or reordering breaks recorded bags.
"""

STATE_FIELDS = (
    'omega_rad_s',        # wheel angular speed used [rad/s]
    'deflection_m',       # tire deflection H used [m]
    'pressure_Pa',        # inflation pressure used [Pa]
    'load_N',             # vertical load, Eq. 53 [N]
    'drag_N',             # rolling-resistance drag = moment / axle height [N]
    'moment_Nm',          # moment about the axle, Eq. 53 [N·m]
    'max_pressure_Pa',    # maximum contact pressure in the patch [Pa]
    'theta_fwd',          # forward patch edge θ_F [rad]
    'theta_aft',          # aft patch edge θ_A (magnitude) [rad]
    'decay_d',            # free-region decay factor d, Eq. 38 [1/rad]
    'wavenumber_fwd',     # b_F, Eq. 39-40 [1/rad]
    'wavenumber_aft',     # b_A, Eq. 39-40 [1/rad]
    'critical_speed_mps',  # undamped standing-wave speed [m/s]
    'flags',              # model.flags.Flag bit mask, as a float
)

PATCH_FIELDS = (
    'theta_fwd',   # [rad], forward of the axle (+x, REP 103)
    'theta_aft',   # [rad], magnitude, behind the axle
    'x_fwd_m',     # ground position of the forward edge, +x [m]
    'x_aft_m',     # ground position of the aft edge, negative x [m]
)

# The fields an output needs finite: without them the node publishes nothing for that input
# (and ``tire-shell process`` writes nothing), rather than NaN.
REQUIRED_FINITE = ('load_N', 'drag_N', 'moment_Nm', 'theta_fwd', 'theta_aft', 'x_fwd_m',
                   'x_aft_m')
