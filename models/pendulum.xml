<!-- Pendulum swing-up (famjoco): the classic Pendulum benchmark in MuJoCo. A uniform
     pole of mass 1 kg and length 1 m on a torque-driven hinge, g = 10, torque limit 2,
     one semi-implicit Euler step of 0.05 s per control step (the classic integrator),
     angular velocity clipped to max_speed = 8 rad/s by the task after each step.
     theta = 0 is upright. The pole is a thin cylinder (radius 1 cm: its inertia about
     the hinge is m l^2 / 3 + m r^2 / 4, within 1e-4 of the classic thin rod's) with an
     explicit geom mass so a context sets it exactly. -->
<mujoco model="pendulum">
  <compiler angle="radian" inertiafromgeom="auto"/>
  <option timestep="0.05" gravity="0 0 -10" integrator="Euler">
    <flag contact="disable"/>
  </option>
  <!-- A small arena keeps mj_resetData (a memset of the whole arena) cheap. -->
  <size nstack="2000" njmax="10" nconmax="2"/>
  <worldbody>
    <geom name="pivot" type="sphere" size="0.05" pos="0 0 0" rgba="0.3 0.3 0.3 1" contype="0" conaffinity="0"/>
    <body name="pole" pos="0 0 0">
      <joint name="hinge" type="hinge" axis="0 1 0" pos="0 0 0"/>
      <geom name="pole" type="cylinder" fromto="0 0 0 0 0 1" size="0.01" mass="1" rgba="0.8 0.3 0.3 1" contype="0" conaffinity="0"/>
    </body>
  </worldbody>
  <actuator>
    <motor name="torque" joint="hinge" gear="1" ctrllimited="true" ctrlrange="-2 2"/>
  </actuator>
  <custom>
    <!-- The task's angular-velocity limit (rad/s), a family may derive it per point. -->
    <numeric name="max_speed" data="8"/>
  </custom>
</mujoco>
