<!-- Push-T, after hydrax's pusht model (hydrax, models/pusht/pusht.xml; the task of
     Chi et al. 2023, "Diffusion Policy", and of gym-pusht): a T-shaped block and a
     spherical pusher in the plane, the pusher's x and y driven by position actuators.
     The T: a stem box 0.02 x 0.06 x 0.02 m and, 0.04 m further along its y axis, a bar
     box 0.06 x 0.02 x 0.02 m (density 1000: 0.048 kg), on x and y slides (damping 0.2)
     and a hinge about z (damping 1e-4) at the stem's centre, so qpos = (T x, T y,
     T angle). The table is no geom: the slides' damping stands for its friction, as in
     hydrax, and gravity does no work on x, y or the angle about z. The pusher: a sphere
     of radius 0.008 on x and y slides whose qpos is its position, driven by position
     actuators (kp 0.1, damping ratio 1) whose ctrl is the target position in +-0.3 m.
     Collisions: the pusher with the stem and with the bar (two sphere-box pairs, which
     MJX collides), pyramidal cones, condim 3, 4 solver iterations and 8 line-search
     iterations (hydrax: 1 and 4; the paper's contact tasks use 4 and 8, see
     docs/FIDELITY.md), timestep 0.01 s (Euler), as in hydrax. Left out: the goal's
     mocap body (the goal is the task's), the pusher's offset (here its qpos is its
     position). -->
<mujoco model="push_t">
  <option timestep="0.01" cone="pyramidal" iterations="4" ls_iterations="8"/>
  <default>
    <geom contype="1" conaffinity="1" condim="3"/>
    <position ctrllimited="true" ctrlrange="-0.3 0.3" kp="0.1" dampratio="1"/>
  </default>
  <worldbody>
    <light pos="0 0 1" dir="0 0 -1"/>
    <site name="goal_stem" type="box" pos="0.1 0.1 0.011" size="0.01 0.03 0.01"
          rgba="0 1 0 0.2"/>
    <site name="goal_bar" type="box" pos="0.1 0.14 0.011" size="0.03 0.01 0.01"
          rgba="0 1 0 0.2"/>
    <body name="T" pos="0 0 0.011">
      <joint name="T_x" type="slide" axis="1 0 0" damping="0.2"/>
      <joint name="T_y" type="slide" axis="0 1 0" damping="0.2"/>
      <joint name="T_angle" type="hinge" axis="0 0 1" damping="0.0001"/>
      <geom name="stem" type="box" size="0.01 0.03 0.01" rgba="0.7 0.5 0.3 1"/>
      <geom name="bar" type="box" size="0.03 0.01 0.01" pos="0 0.04 0" rgba="0.7 0.5 0.3 1"/>
    </body>
    <body name="pusher" pos="0 0 0.01">
      <joint name="pusher_x" type="slide" axis="1 0 0"/>
      <joint name="pusher_y" type="slide" axis="0 1 0"/>
      <geom name="pusher" type="sphere" size="0.008" rgba="1 0 0 1"/>
    </body>
  </worldbody>
  <actuator>
    <position name="pusher_x" joint="pusher_x"/>
    <position name="pusher_y" joint="pusher_y"/>
  </actuator>
</mujoco>
