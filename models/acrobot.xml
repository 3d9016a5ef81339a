<!--
  Spong's Acrobot, from M. W. Spong, "The Swing Up Control Problem For The Acrobot",
  IEEE Control Systems Magazine 15(1), 1995, Table 1:
    m1 = m2 = 1 kg, l1 = 1 m, l2 = 2 m, lc1 = 0.5 m, lc2 = 1 m,
    I1 = 0.083 kg m^2, I2 = 0.33 kg m^2 (about each link's centre of mass), g = 9.8 m/s^2.

  Two links in the x-z plane (z up), a passive shoulder hinge and a motor on the elbow.
  spong_mj reads every parameter back from this model (spong_mj.model.params_from_model),
  so this file is the one source of truth; tests check that it reproduces Table 1.

  Angle convention.  Both hinges turn about -y, so that, seen from the camera (x right,
  z up), positive angles are counter-clockwise.  MuJoCo's joint zero is the hanging rest
  (both links pointing down, -z).  The paper measures q1 from the horizontal, hence
      q1_paper = qpos[shoulder] - pi/2,   q2_paper = qpos[elbow],   dq_paper = qvel
  (spong_mj.coords): hanging rest q1 = -pi/2, upright q1 = pi/2, q2 = 0.

  Dynamics exactly as eqs. (1)-(2): explicit <inertial> (geoms carry no mass), no contacts,
  no damping, friction or armature, gravity along -z.  The elbow motor has gear 1 and no
  control range: torque limits are applied by the controllers (spong_mj.controllers).
  Default integrator RK4 at dt = 1 ms (spong_mj's rollouts set their own dt).
-->
<mujoco model="spong1995_acrobot">
  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>

  <option timestep="0.001" integrator="RK4" gravity="0 0 -9.8">
    <flag contact="disable"/>
  </option>

  <visual>
    <global offwidth="1280" offheight="960" azimuth="90" elevation="0"/>
    <quality shadowsize="2048" numslices="16" numstacks="8"/>  <!-- coarser meshes: llvmpipe renders the tip trace 2x faster -->
    <!-- headlight + key light sum to < 1 on the backdrop (no washed-out centre); no shadows,
         which would draw a second, grey Acrobot on the backdrop -->
    <headlight ambient="0.3 0.3 0.3" diffuse="0.4 0.4 0.4" specular="0.05 0.05 0.05"/>
  </visual>

  <asset>
    <texture name="backdrop_grid" type="2d" builtin="checker" width="512" height="512"
             rgb1="0.80 0.82 0.85" rgb2="0.75 0.77 0.81"/>
    <texture name="floor_grid" type="2d" builtin="checker" width="512" height="512"
             rgb1="0.55 0.58 0.62" rgb2="0.50 0.53 0.57"/>
    <material name="backdrop" texture="backdrop_grid" texrepeat="8 6" reflectance="0" specular="0"/>
    <material name="floor" texture="floor_grid" texrepeat="6 2" reflectance="0" specular="0.1"/>
    <material name="link1" rgba="0.16 0.38 0.72 1" specular="0.3" shininess="0.4"/>
    <material name="link2" rgba="0.90 0.50 0.12 1" specular="0.3" shininess="0.4"/>
    <material name="joint" rgba="0.15 0.15 0.17 1"/>
    <material name="tip" rgba="0.85 0.05 0.65 1" emission="0.6"/>
  </asset>

  <default>
    <geom contype="0" conaffinity="0"/>
    <joint damping="0" armature="0" frictionloss="0" stiffness="0"/>
  </default>

  <worldbody>
    <light name="key" directional="true" pos="-2 -6 5" dir="0.2 1 -0.45" diffuse="0.3 0.3 0.3"
           specular="0.2 0.2 0.2" castshadow="false"/>
    <geom name="backdrop" type="plane" pos="0 1.2 0" zaxis="0 -1 0" size="6 4.5 0.1" material="backdrop"/>
    <geom name="floor" type="plane" pos="0 0 -3.4" size="6 1.2 0.1" material="floor"/>
    <geom name="pivot_post" type="box" pos="0 0.6 0" size="0.04 0.6 0.04" material="joint"/>
    <camera name="side" pos="0 -9.5 0" xyaxes="1 0 0 0 0 1" fovy="45"/>
    <camera name="close" pos="0 -6 1.1" xyaxes="1 0 0 0 0 1" fovy="45"/>  <!-- the upper half: balance -->

    <body name="link1" pos="0 0 0">
      <joint name="shoulder" type="hinge" pos="0 0 0" axis="0 -1 0"/>
      <inertial pos="0 0 -0.5" mass="1" diaginertia="0.083 0.083 0.001"/>
      <geom name="link1" type="capsule" fromto="0 0 0 0 0 -1" size="0.05" material="link1"/>
      <geom name="shoulder_axle" type="cylinder" fromto="0 -0.09 0 0 0.09 0" size="0.07" material="joint"/>
      <site name="elbow" pos="0 0 -1" size="0.02"/>

      <body name="link2" pos="0 0 -1">
        <joint name="elbow" type="hinge" pos="0 0 0" axis="0 -1 0"/>
        <inertial pos="0 0 -1" mass="1" diaginertia="0.33 0.33 0.001"/>
        <geom name="link2" type="capsule" fromto="0 0 0 0 0 -2" size="0.045" material="link2"/>
        <geom name="elbow_axle" type="cylinder" fromto="0 -0.08 0 0 0.08 0" size="0.06" material="joint"/>
        <site name="tip" pos="0 0 -2" size="0.09" material="tip"/>
      </body>
    </body>
  </worldbody>

  <actuator>
    <motor name="elbow_motor" joint="elbow" gear="1"/>
  </actuator>
</mujoco>
