<!--
  Variant of vibro_cart.xml whose cart friction is a constant Coulomb force
  f = mu (M + m) g, realised as frictionloss on a single slide-x joint: no
  floor contact, no z joint. It matches the analytic model (umsnn_mj.plants.vibro_cart)
  with the normal force frozen at its static value, so the equations and
  MuJoCo can be compared exactly. The contact model (vibro_cart.xml) stays the
  default. frictionloss = 0.01 * (0.5 + 0.138) * 9.81 = 0.0625878 N.
-->
<mujoco model="umsnn_vibro_cart_coulomb">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.0002" integrator="RK4" gravity="0 0 -9.81"/>

  <visual>
    <global offwidth="1280" offheight="720"/>
    <quality shadowsize="2048"/>
  </visual>

  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1=".2 .3 .4" rgb2=".15 .2 .25"
             width="300" height="300" mark="edge" markrgb=".3 .4 .5"/>
    <material name="grid" texture="grid" texrepeat="20 20" texuniform="true"/>
    <material name="cart" rgba=".85 .45 .15 1"/>
    <material name="rod" rgba=".3 .3 .3 1"/>
    <material name="bob" rgba=".2 .55 .85 1"/>
  </asset>

  <worldbody>
    <light name="top" pos="0 0 3" dir="0 0 -1" diffuse=".8 .8 .8"/>
    <geom name="floor" type="plane" size="10 1 .1" material="grid" contype="0" conaffinity="0"/>
    <camera name="side" pos="0 -1.6 0.35" xyaxes="1 0 0 0 0 1" fovy="45"/>

    <body name="cart" pos="0 0 0.04">
      <joint name="cart_x" type="slide" axis="1 0 0" frictionloss="0.0625878"/>
      <inertial pos="0 0 0" mass="0.5" diaginertia="0.001 0.001 0.001"/>
      <geom name="cart" type="box" size=".08 .05 .04" material="cart" mass="0"
            contype="0" conaffinity="0"/>
      <camera name="follow" mode="trackcom" pos="0 -1.6 0.3" xyaxes="1 0 0 0 0 1" fovy="45"/>
      <body name="pendulum" pos="0 0 0.04">
        <joint name="pendulum" type="hinge" axis="0 -1 0" stiffness="0" damping="0"/>
        <inertial pos="0 0 0.3" mass="0.138" diaginertia="1e-12 1e-12 1e-12"/>
        <geom name="rod" type="capsule" fromto="0 0 0 0 0 0.3" size=".006" material="rod"
              mass="0" contype="0" conaffinity="0"/>
        <geom name="bob" type="sphere" pos="0 0 0.3" size=".025" material="bob" mass="0"
              contype="0" conaffinity="0"/>
      </body>
    </body>
  </worldbody>

  <actuator>
    <!-- ctrl is the pendulum torque in N m (gear 1). MuJoCo clamps ctrl to ctrlrange, and
         dm_control's action_spec reports it. +-2 N m: about 5 m g l (0.41 N m, the bob's
         largest gravity torque) and 2.3 times the default preset's peak of 0.86 N m (6.6 s,
         contact and Coulomb models; pd and computed-torque baselines 0.86 too), a small
         geared motor. The runner's divergence check sim.tau_max (1e4 N m, on the law's
         command) is a separate thing. -->
    <motor name="pendulum" joint="pendulum" gear="1" ctrllimited="true" ctrlrange="-2 2"/>
  </actuator>
</mujoco>
