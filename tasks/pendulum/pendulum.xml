<!-- Pendulum swing-up, after the DeepMind Control Suite's pendulum (dm_control,
     suite/pendulum.xml): a massless pole 0.5 m long with a 1 kg point-like bob (a sphere
     of radius 0.05) at its end, a hinge about y with damping 0.1, a torque motor of gear
     1 limited to +-1 N m, timestep 0.02 s (Euler). Gravity's largest torque is
     m g l = 4.9 N m, five times the motor's: the pole cannot be lifted straight up, it
     must be swung. qpos 0 is the pole upright (the goal), pi hanging down (the start).
     Left out: the suite's floor, cameras, materials and the `energy` flag (MJX refuses
     it); contacts are off, as in the suite, so an MJX step has no constraint solve. -->
<mujoco model="pendulum">
  <option timestep="0.02">
    <flag contact="disable" constraint="disable"/>
  </option>
  <worldbody>
    <light pos="0 -2 2" dir="0 1 -1"/>
    <body name="pole" pos="0 0 0.6">
      <joint name="hinge" type="hinge" axis="0 1 0" damping="0.1"/>
      <geom name="pole" type="capsule" fromto="0 0 0 0 0 0.5" size="0.02" mass="0"
            rgba="0.3 0.5 0.7 1"/>
      <geom name="mass" type="sphere" pos="0 0 0.5" size="0.05" mass="1" rgba="0.8 0.4 0.2 1"/>
    </body>
  </worldbody>
  <actuator>
    <motor name="torque" joint="hinge" gear="1" ctrlrange="-1 1" ctrllimited="true"/>
  </actuator>
</mujoco>
