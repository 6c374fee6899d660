<!-- Cartpole swing-up, after the authors' model (DESIGN.md): cart box 0.4 x 0.3 x 0.2 m,
     1 kg; pole capsule 1 m long, radius 0.045, 0.1 kg; gear 10, ctrl +-1; RK4, dt 0.01.
     No contacts and no joint limits: constraint-free MJX steps are the cheapest. -->
<mujoco model="cartpole">
  <option timestep="0.01" integrator="RK4">
    <flag contact="disable" constraint="disable"/>
  </option>
  <worldbody>
    <light pos="0 -4 4" dir="0 1 -1"/>
    <geom name="rail" type="box" pos="0 0 1" size="3 0.02 0.02" rgba="0.4 0.4 0.4 1"
          contype="0" conaffinity="0"/>
    <body name="cart" pos="0 0 1">
      <joint name="slider" type="slide" axis="1 0 0"/>
      <geom name="cart" type="box" size="0.2 0.15 0.1" mass="1" rgba="0.7 0.5 0.3 1"
            contype="0" conaffinity="0"/>
      <body name="pole">
        <!-- angle 0: pole up (the goal); pi: hanging down (the start). -->
        <joint name="hinge" type="hinge" axis="0 1 0"/>
        <geom name="pole" type="capsule" fromto="0 0 0 0 0 1" size="0.045" mass="0.1"
              rgba="0.3 0.5 0.7 1" contype="0" conaffinity="0"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="push" joint="slider" gear="10" ctrllimited="true" ctrlrange="-1 1"/>
  </actuator>
</mujoco>
