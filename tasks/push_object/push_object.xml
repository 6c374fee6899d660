<!-- Push object, after the authors' model (DESIGN.md). A 3-link arm in the horizontal
     x-y plane (hinge axes +z, base at the origin, links along +x at q = 0): capsules
     0.17 / 0.16 / 0.16 m long, radius 0.02 (ours), joint damping 0.05 (ours); motors
     with gears 1 / 1.25 / 1.5, ctrl +-1. A ball (sphere r 0.042, 0.6 kg) on x and y
     slide joints with damping 3; its body sits at the origin so qpos = (ball x, ball y).
     Walls: four planes at x = +-0.61 and y = +-0.61, facing inwards. No gravity (every
     joint is horizontal or about z, so gravity would do nothing).
     Collisions (contype/conaffinity bits): arm-ball and ball-walls only, 3 capsule-sphere
     and 4 plane-sphere candidates. condim 3: the ball has no rotational dofs and the
     arm turns about z, perpendicular to every contact normal, so the authors'
     condim 4 (torsional friction) would act on no relative motion; condim 3 is the
     same physics with fewer constraint rows. Solver: see benchmarks/SOLVER_SETTINGS.md. -->
<mujoco model="push_object">
  <compiler angle="radian"/>
  <option timestep="0.01" gravity="0 0 0" cone="pyramidal" iterations="4" ls_iterations="8"/>
  <default>
    <joint type="hinge" axis="0 0 1" damping="0.05"/>
    <geom contype="0" conaffinity="0" condim="3"/>
    <motor ctrllimited="true" ctrlrange="-1 1"/>
  </default>
  <worldbody>
    <light pos="0 0 2" dir="0 0 -1"/>
    <geom name="wall_px" type="plane" pos="0.61 0 0" zaxis="-1 0 0" size="0.7 0.1 0.01"
          contype="0" conaffinity="1" rgba="0.5 0.5 0.5 0.3"/>
    <geom name="wall_nx" type="plane" pos="-0.61 0 0" zaxis="1 0 0" size="0.7 0.1 0.01"
          contype="0" conaffinity="1" rgba="0.5 0.5 0.5 0.3"/>
    <geom name="wall_py" type="plane" pos="0 0.61 0" zaxis="0 -1 0" size="0.7 0.1 0.01"
          contype="0" conaffinity="1" rgba="0.5 0.5 0.5 0.3"/>
    <geom name="wall_ny" type="plane" pos="0 -0.61 0" zaxis="0 1 0" size="0.7 0.1 0.01"
          contype="0" conaffinity="1" rgba="0.5 0.5 0.5 0.3"/>
    <site name="goal" type="sphere" pos="0.25 -0.22 0" size="0.042" rgba="0 1 0 0.3"/>
    <body name="link1">
      <joint name="joint1"/>
      <geom name="link1" type="capsule" fromto="0 0 0 0.17 0 0" size="0.02"
            contype="2" conaffinity="0" rgba="0.7 0.5 0.3 1"/>
      <body name="link2" pos="0.17 0 0">
        <joint name="joint2"/>
        <geom name="link2" type="capsule" fromto="0 0 0 0.16 0 0" size="0.02"
              contype="2" conaffinity="0" rgba="0.7 0.5 0.3 1"/>
        <body name="link3" pos="0.16 0 0">
          <joint name="joint3"/>
          <geom name="link3" type="capsule" fromto="0 0 0 0.16 0 0" size="0.02"
                contype="2" conaffinity="0" rgba="0.7 0.5 0.3 1"/>
        </body>
      </body>
    </body>
    <body name="ball">
      <joint name="ball_x" type="slide" axis="1 0 0" damping="3"/>
      <joint name="ball_y" type="slide" axis="0 1 0" damping="3"/>
      <geom name="ball" type="sphere" size="0.042" mass="0.6"
            contype="1" conaffinity="2" rgba="1 0.5 0 1"/>
    </body>
  </worldbody>
  <actuator>
    <motor name="joint1" joint="joint1" gear="1"/>
    <motor name="joint2" joint="joint2" gear="1.25"/>
    <motor name="joint3" joint="joint3" gear="1.5"/>
  </actuator>
</mujoco>
