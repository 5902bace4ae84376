<!--
  Two-link underactuated manipulator of Sec. 4.1 (eq 50) of
  "Adaptive neural network tracking control for underactuated systems with
  matched and mismatched disturbances" (Nonlinear Dyn., 2019).

  Joint 1 (shoulder) is driven by the single motor; joint 2 (elbow) is passive.
  Angles follow eq (50): q1 is measured from the +x axis, q2 relative to link 1.

  The arm moves in the horizontal x-y plane (hinge axes along +z) and gravity
  points along -z, so gravity exerts no joint torque: this is the default,
  "horizontal" reading of the paper's text. umsnn_mj.plants.manipulator.load_model
  with gravity="printed" turns gravity to (0, -g, 0), in the arm's plane, which
  gives exactly the printed G(q).

  Parameters (paper, Sec. 4.1): m1 = m2 = 2 kg, l1 = l2 = 1.5 m,
  lc1 = lc2 = 0.75 m, I1 = I2 = 0.2528 kg m^2 about the COM (axis z).
  Coulomb friction c1 = c2 = 0.02 N m as joint frictionloss; viscous friction
  fv (not given in the paper) as joint damping, default 0.
  The values here must equal ManipulatorParams' defaults (tests/test_params.py).
-->
<mujoco model="umsnn_manipulator">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" integrator="RK4" gravity="0 0 -9.81"/>

  <visual>
    <global offwidth="1280" offheight="720"/>
    <quality shadowsize="2048"/>
  </visual>

  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1=".2 .3 .4" rgb2=".15 .2 .25"
             width="300" height="300" mark="edge" markrgb=".3 .4 .5"/>
    <material name="grid" texture="grid" texrepeat="6 6" texuniform="true"/>
    <material name="link1" rgba=".85 .45 .15 1"/>
    <material name="link2" rgba=".2 .55 .85 1"/>
    <material name="joint" rgba=".3 .3 .3 1"/>
  </asset>

  <worldbody>
    <light name="top" pos="0 0 6" dir="0 0 -1" diffuse=".8 .8 .8"/>
    <geom name="table" type="plane" size="6 6 .1" pos="0 0 -0.06" material="grid"
          contype="0" conaffinity="0"/>
    <camera name="top" pos="0 0 7.5" xyaxes="1 0 0 0 1 0" fovy="45"/>
    <camera name="oblique" pos="0 -5.2 4.4" xyaxes="1 0 0 0 .65 .76" fovy="45"/>
    <geom name="base" type="cylinder" size=".1 .04" material="joint" contype="0" conaffinity="0"/>

    <body name="link1" pos="0 0 0">
      <joint name="shoulder" type="hinge" axis="0 0 1" damping="0" frictionloss="0.02"/>
      <!-- slender link: only izz = I1 enters the planar dynamics -->
      <inertial pos="0.75 0 0" mass="2" diaginertia="0.001 0.2528 0.2528"/>
      <geom name="link1" type="capsule" fromto="0 0 0 1.5 0 0" size=".045" material="link1"
            contype="0" conaffinity="0" mass="0"/>
      <site name="link1_com" pos="0.75 0 0" size=".02"/>
      <body name="link2" pos="1.5 0 0">
        <joint name="elbow" type="hinge" axis="0 0 1" damping="0" frictionloss="0.02"/>
        <inertial pos="0.75 0 0" mass="2" diaginertia="0.001 0.2528 0.2528"/>
        <geom name="elbow" type="cylinder" size=".07 .05" material="joint"
              contype="0" conaffinity="0" mass="0"/>
        <geom name="link2" type="capsule" fromto="0 0 0 1.5 0 0" size=".04" material="link2"
              contype="0" conaffinity="0" mass="0"/>
        <site name="tip" pos="1.5 0 0" size=".03"/>
      </body>
    </body>
  </worldbody>

  <actuator>
    <!-- ctrl is the shoulder torque in N m (gear 1). MuJoCo clamps ctrl to ctrlrange, and
         dm_control's action_spec reports it. +-100 N m: twice the paper's Fig. 5 envelope
         ([-20, 50] N m) and above the long-horizon target |tau| <= 60 N m (sim.tau_alarm),
         so the paper's transient is never clipped; the default preset peaks at 8.13 N m
         (60 s), theorem1 at 8.13, the pd and computed-torque baselines at 8.34 and 8.05.
         The runner's divergence check sim.tau_max (1e4 N m, on the law's command) is a
         separate thing. -->
    <motor name="shoulder" joint="shoulder" gear="1" ctrllimited="true" ctrlrange="-100 100"/>
  </actuator>
</mujoco>
