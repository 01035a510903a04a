<!-- Cart-pole balance (famjoco), the classic CartPole in MuJoCo: cart 1 kg, pole
     0.1 kg with half-length 0.5 m (a 1 m uniform pole: a thin cylinder of radius 1 cm,
     its inertia within 1e-4 of the classic's), g = 9.8, force magnifier 10 N per unit
     control, one semi-implicit Euler step of 0.02 s per control step. Masses are
     explicit geom masses so a context sets them exactly. No contacts. -->
<mujoco model="cartpole">
  <compiler angle="radian" inertiafromgeom="auto"/>
  <option timestep="0.02" gravity="0 0 -9.8" integrator="Euler">
    <flag contact="disable"/>
  </option>
  <size nstack="2000" njmax="10" nconmax="2"/>
  <default>
    <geom contype="0" conaffinity="0"/>
  </default>
  <worldbody>
    <geom name="rail" type="capsule" fromto="-2.4 0 0 2.4 0 0" size="0.01" rgba="0.4 0.4 0.4 1"/>
    <body name="cart" pos="0 0 0">
      <joint name="slider" type="slide" axis="1 0 0" pos="0 0 0"/>
      <geom name="cart" type="box" size="0.2 0.1 0.08" mass="1" rgba="0.3 0.5 0.8 1"/>
      <body name="pole" pos="0 0 0">
        <joint name="hinge" type="hinge" axis="0 1 0" pos="0 0 0"/>
        <geom name="pole" type="cylinder" fromto="0 0 0 0 0 1" size="0.01" mass="0.1" rgba="0.8 0.6 0.3 1"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="force" joint="slider" gear="10" ctrllimited="true" ctrlrange="-1 1"/>
  </actuator>
</mujoco>
