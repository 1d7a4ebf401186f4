# tire_shell_ros vehicle file: what tire-shell sim simulates (docs/sim.md, "Your own vehicle").
# The physics (masses, springs, dampers, geometry) is the MuJoCo model's, in `model`; this file
# ties that model to the tire and to the ROS graph.
name: sedan_7.50x14
description: 'Full-size sedan of the report''s time, 1550 kg, on four bias ply 7.50x14 tires'
# MJCF file, relative to this file (or absolute).
model: sedan_7.50x14.xml
# Tire of all four wheels: a shipped name or a tire YAML path; its outer_radius_m must be the
# radius of each wheel's contact sphere in the model.
tire: bias_ply_7.50x14
# The free-joint body whose frame is base_link (odometry child frame).
chassis_body: chassis
# One entry per wheel namespace of the tire nodes (config/params.yaml): the wheel's body (origin
# at the wheel centre), its strut (slide joint), its contact geom (sphere) and the joint name
# the JointState carries (the node's wheel_joint).
wheels:
  fl: {body: fl_wheel, strut: fl_strut, geom: fl_tire, joint: fl_wheel_joint}
  fr: {body: fr_wheel, strut: fr_strut, geom: fr_tire, joint: fr_wheel_joint}
  rl: {body: rl_wheel, strut: rl_strut, geom: rl_tire, joint: rl_wheel_joint}
  rr: {body: rr_wheel, strut: rr_strut, geom: rr_tire, joint: rr_wheel_joint}
