<!--
  Pendulum-driven (vibro-driven) cart of Sec. 4.2 (eq 52) of the paper.

  q = [theta, x]: theta (the driven pendulum hinge) from the upward vertical,
  x the cart position. With the bob at x - l sin(theta), z = l cos(theta) the
  inertia matrix is the paper's D = [[m l^2, -m l cos(theta)], [-m l cos(theta), M + m]]
  and G = [-m g l sin(theta), 0].

  The cart rests on the floor through real contact: it has a slide-x and a
  slide-z joint, so the contact normal force acts and the floor's Coulomb
  friction is mu * N. mu = 0.01 (paper) on the floor and on the cart's collision
  geom (MuJoCo takes the larger of the two).

  Numerics (docs/cart_numerics.md, `umsnn-mj study cart-numerics`): Euler, elliptic
  cone, no noslip iterations, and two spheres under the cart's ends (two contacts) as
  its collision geometry; the visible box does not collide. The cart has no rotational
  joint, so where the contacts sit does not change its motion (spheres rather than a
  capsule: their placement needs no rotation, so the model survives an XML round trip
  bit for bit). Against the reference numerics (RK4, the box's four corners, noslip 20:
  models/vibro_cart_reference.xml) one default cycle travels 7.1082 cm against
  7.1087 cm, and the theta error, torque range, creep and the cross-check's figures stay
  within the study's tolerances, at a quarter to a fifth of the closed loop's CPU time.
  Creep measured by `umsnn-mj crosscheck vibro-cart` (5 s, drive 0.89 of the friction
  limit) is printed there; the elliptic cone is what keeps it small.

  M = 0.5 kg (cart), m = 0.138 kg point mass at l = 0.3 m on a massless rod.
  Pendulum stiffness k and damping c (not given in the paper) are the hinge's
  stiffness and damping, default 0. MuJoCo needs a positive rotational inertia
  for the bob: 1e-12 kg m^2. It changes D by 1e-12 and the forward acceleration by
  ~2e-8 rad/s^2 at |theta_ddot| ~ 250 rad/s^2; the cross-check adds it to the analytic
  reference (read from the compiled model) and also prints the uncorrected figure.
  Creep measured by `umsnn-mj crosscheck vibro-cart` (5 s, drive 0.89 of the friction
  limit): 5e-10 m with the elliptic cone, with or without noslip; 7e-10 m pyramidal.
  The elliptic cone is what matters; noslip is kept (it costs ~15% per step) for the
  sliding/sticking transitions.
  The values here must equal VibroCartParams' defaults (tests/test_params.py).
-->
<mujoco model="umsnn_vibro_cart">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.0002" integrator="Euler" gravity="0 0 -9.81" cone="elliptic"
          noslip_iterations="0"/>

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
    <geom name="floor" type="plane" size="10 1 .1" material="grid" friction="0.01 0.005 0.0001"/>
    <camera name="side" pos="0 -1.6 0.35" xyaxes="1 0 0 0 0 1" fovy="45"/>

    <body name="cart" pos="0 0 0.04">
      <joint name="cart_x" type="slide" axis="1 0 0"/>
      <joint name="cart_z" type="slide" axis="0 0 1"/>
      <inertial pos="0 0 0" mass="0.5" diaginertia="0.001 0.001 0.001"/>
      <geom name="cart" type="box" size=".08 .05 .04" material="cart" mass="0"
            friction="0.01 0.005 0.0001" contype="0" conaffinity="0"/>
      <!-- the collision geometry: two spheres touching the floor under the box's ends
           (group 3: not drawn) -->
      <geom name="cart_contact0" type="sphere" pos="-.07 0 -.03" size=".01" mass="0" group="3"
            friction="0.01 0.005 0.0001"/>
      <geom name="cart_contact1" type="sphere" pos=".07 0 -.03" size=".01" mass="0" group="3"
            friction="0.01 0.005 0.0001"/>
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
