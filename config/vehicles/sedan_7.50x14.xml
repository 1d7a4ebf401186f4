<!--
  sedan_7.50x14: a full-size sedan of the report's time on its 7.50x14 tires, for tire-shell sim.

  The road is frictionless (the report's): nothing but the tire's wrench holds the car up and
  slows it. Units SI. Frames REP 103: x forward, y left, z up. The chassis frame (base_link) is
  at the middle of the rear axle, at the wheel-centre height of the design ride height.

  What tire-shell sim needs from a vehicle model (docs/sim.md, "Your own vehicle"):
  - one body with a free joint: the chassis (named in the vehicle YAML);
  - per wheel one body (the wheel and everything unsprung with it) on a slide joint along the
    chassis z axis: the strut, its spring (stiffness, springref) and damper (damping) in the
    joint; the body's origin is the wheel centre, where the tire wrench is applied;
  - per wheel one sphere geom of the tire's outer radius a0 (the tire file's outer_radius_m):
    the contact geom of coupling `estimate` (frictionless, condim 1); coupling `force` turns
    its contact off, the tire node carries the car then. The wheels do not spin in the model:
    their rolling is imposed (Omega = V / a0) and has no inertia, so the vehicle mass that the
    drag decelerates is the sum of the body masses.
  The road (plane or height field) is added by the simulator.

  Masses and geometry:
    sprung mass 1390 kg, centre of mass 1.60 m ahead of the rear axle, 0.24 m above the
      wheel centres (about 0.55 m above the road); pitch inertia 2400 kg m^2;
    unsprung mass 40 kg per corner; total 1550 kg;
    wheelbase 2.95 m, track 1.55 m;
    front springs 22 kN/m, dampers 1800 N s/m; rear springs 19 kN/m, dampers 1600 N s/m;
    springref: the spring's free position, -(sprung corner weight)/k, so that the struts sit at
      0 (design ride height) under the static load: front -1390*9.80665*(1.60/2.95)/2/22000,
      rear -1390*9.80665*(1.35/2.95)/2/19000 [m];
    strut travel +-0.10 m from the design position.
-->
<mujoco model="sedan_7.50x14">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" gravity="0 0 -9.80665"/>

  <default>
    <geom contype="0" conaffinity="0" condim="1" rgba="0.6 0.6 0.65 1"/>
    <default class="tire">
      <!-- The contact geom: coupling estimate enables it (contype/conaffinity 1). -->
      <geom type="sphere" size="0.33909" rgba="0.1 0.1 0.1 1" group="3"/>
    </default>
    <default class="tire_visual">
      <geom type="cylinder" size="0.33909 0.0587" euler="1.5707963267948966 0 0"
            rgba="0.1 0.1 0.1 1"/>
    </default>
    <default class="front_strut">
      <joint type="slide" axis="0 0 1" stiffness="22000" damping="1800"
             springref="-0.16803" range="-0.10 0.10"/>
    </default>
    <default class="rear_strut">
      <joint type="slide" axis="0 0 1" stiffness="19000" damping="1600"
             springref="-0.16416" range="-0.10 0.10"/>
    </default>
  </default>

  <worldbody>
    <light pos="0 0 10" dir="0 0 -1"/>
    <body name="chassis" pos="0 0 0.311">
      <freejoint name="chassis_free"/>
      <inertial pos="1.60 0 0.24" mass="1390" diaginertia="550 2400 2600"/>
      <site name="base_link" pos="0 0 0" size="0.02"/>
      <geom type="box" pos="1.40 0 0.45" size="2.65 0.95 0.35" rgba="0.55 0.1 0.1 1"/>

      <body name="fl_wheel" pos="2.95 0.775 0">
        <joint name="fl_strut" class="front_strut"/>
        <inertial pos="0 0 0" mass="40" diaginertia="1.2 2.1 1.2"/>
        <geom name="fl_tire" class="tire"/>
        <geom class="tire_visual"/>
      </body>
      <body name="fr_wheel" pos="2.95 -0.775 0">
        <joint name="fr_strut" class="front_strut"/>
        <inertial pos="0 0 0" mass="40" diaginertia="1.2 2.1 1.2"/>
        <geom name="fr_tire" class="tire"/>
        <geom class="tire_visual"/>
      </body>
      <body name="rl_wheel" pos="0 0.775 0">
        <joint name="rl_strut" class="rear_strut"/>
        <inertial pos="0 0 0" mass="40" diaginertia="1.2 2.1 1.2"/>
        <geom name="rl_tire" class="tire"/>
        <geom class="tire_visual"/>
      </body>
      <body name="rr_wheel" pos="0 -0.775 0">
        <joint name="rr_strut" class="rear_strut"/>
        <inertial pos="0 0 0" mass="40" diaginertia="1.2 2.1 1.2"/>
        <geom name="rr_tire" class="tire"/>
        <geom class="tire_visual"/>
      </body>
    </body>
  </worldbody>
</mujoco>
