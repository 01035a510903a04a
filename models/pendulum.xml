<!-- Pendulum swing-up (famjoco). A torque-driven hinge with a capsule pole, after the
     classic Pendulum benchmark: uniform pole of mass 1 kg and length 1 m, g = 10,
     torque limit 2, control step 0.05 s (5 x 0.01 s). theta = 0 is upright.
     The pole's mass is an explicit geom mass so a context sets it exactly. -->
<mujoco model="pendulum">
  <compiler angle="radian" inertiafromgeom="auto"/>
  <option timestep="0.01" gravity="0 0 -10" integrator="Euler">
    <flag contact="disable"/>
  </option>
  <!-- A small arena keeps mj_resetData (a memset of the whole arena) cheap. -->
  <size nstack="2000" njmax="10" nconmax="2"/>
  <worldbody>
    <geom name="pivot" type="sphere" size="0.05" pos="0 0 0" rgba="0.3 0.3 0.3 1" contype="0" conaffinity="0"/>
    <body name="pole" pos="0 0 0">
      <joint name="hinge" type="hinge" axis="0 1 0" pos="0 0 0"/>
      <geom name="pole" type="capsule" fromto="0 0 0 0 0 1" size="0.03" mass="1" rgba="0.8 0.3 0.3 1" contype="0" conaffinity="0"/>
    </body>
  </worldbody>
  <actuator>
    <motor name="torque" joint="hinge" gear="1" ctrllimited="true" ctrlrange="-2 2"/>
  </actuator>
</mujoco>
