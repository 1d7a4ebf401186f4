# Parameters of tire_shell_node (README: "The ROS 2 node"). `/**` applies to every node that
# reads this file; the per-wheel sections below override it for /<wheel>/tire_shell_node, in
# one process per wheel and in tire_shell_wheels (all wheels in one process) alike.
# Types matter: a double needs a decimal point (165474.0, not 165474).
/**:
  ros__parameters:
    # Tire: shipped name (bias_ply_7.50x14 | belted_7.50x14) or a tire YAML path.
    tire: 'bias_ply_7.50x14'
    # Lookup table file (.npz from `tire-shell build-table`). Empty: build the default table of
    # `tire` + `loss_law` once and cache it (~/.cache/tire_shell_ros, $TIRE_SHELL_CACHE).
    table_path: ''
    # Shell damping law: empty, the tire file's loss.law (viscous if it names none); else
    # viscous | structural | combined | an installed plug-in's name (docs/loss_laws.md).
    loss_law: ''
    # Inflation pressure p0 [Pa], used while no fresh inflation_pressure message; 0.0: the
    # tire file's own (the shipped tires: 24 psi). `tire-shell process --pressure` alike.
    inflation_pressure: 0.0
    # frame_id of tire_wrench (wheel frame at the axle, REP 103 axes).
    frame_id: 'wheel'
    # on_input: one output per wheel-speed message | rate: at publish_rate.
    publish_mode: 'on_input'
    # Output rate in publish_mode rate [Hz] (node clock: simulated time with use_sim_time).
    publish_rate: 100.0
    # An input older than this [s] is stale: outputs stop (ERROR) until it is fresh.
    stale_timeout: 0.5
    # History depth of every input and output topic (fixed at start-up); 1000 keeps a second of
    # 1 kHz input through a stall (100 dropped inputs in a ~100 ms stall on a shared machine).
    qos_depth: 1000
    # reliable | best_effort (best_effort inputs also accept best-effort publishers).
    qos_reliability: 'reliable'
    # Record inputs and outputs to an MCAP bag (rosbag2 layout).
    record: false
    # Bag folder; empty: tire_shell_<wheel>_<UTC time>. An existing folder gets a _<UTC time>
    # suffix: a bag is never overwritten.
    record_path: ''
    # Wheel speed from: topic (std_msgs/Float64 on wheel_speed, rad/s) | joint_state
    # (sensor_msgs/JointState on joint_state_topic, velocity of wheel_joint; stamp carried).
    wheel_speed_source: 'topic'
    # Vertical input: deflection (H [m] on deflection) | load (vertical load [N] on wheel_load:
    # the deflection that carries it at (Omega, p0) is solved, as vehicle models know loads).
    vertical_input: 'deflection'
    # JointState topic (relative to the wheel's namespace, or absolute: /joint_states).
    joint_state_topic: 'joint_states'
    # Executor: events (rclpy.experimental.EventsExecutor; 4 wheels x 1 kHz without drops in the
    # soak, bench/soak.py) | single_threaded (rclpy's default; drops at that rate here).
    # tire_shell_wheels spins all its wheels with the first wheel's.
    executor: 'events'
    # A table reload (new tire, loss_law or table_path) still running after this [s] is given
    # up: ERROR, the previous table keeps serving.
    table_load_timeout: 120.0
    # Period of the /diagnostics status [s].
    diagnostics_period: 1.0
    # Simulated time from /clock (vehicle simulators).
    use_sim_time: false

/fl/tire_shell_node:
  ros__parameters:
    frame_id: 'fl_wheel'
    # Joint name in the JointState messages (wheel_speed_source joint_state).
    wheel_joint: 'fl_wheel_joint'
/fr/tire_shell_node:
  ros__parameters:
    frame_id: 'fr_wheel'
    wheel_joint: 'fr_wheel_joint'
/rl/tire_shell_node:
  ros__parameters:
    frame_id: 'rl_wheel'
    wheel_joint: 'rl_wheel_joint'
/rr/tire_shell_node:
  ros__parameters:
    frame_id: 'rr_wheel'
    wheel_joint: 'rr_wheel_joint'
