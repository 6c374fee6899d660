<!-- Obstacle avoidance, after the authors' model (DESIGN.md): the push-object arm
     (x-y plane, hinge axes +z, capsules 0.17 / 0.16 / 0.16 m, radius 0.02 and joint
     damping 0.05 ours, gears 1 / 1.25 / 1.5, ctrl +-1), no ball, and four static
     spheres of radius 0.04 at (-0.380, 0.050), (-0.010, 0.253), (-0.106, -0.236) and
     (0.454, -0.112). No gravity. The obstacles are solid (they push back); only
     arm-obstacle pairs collide: 12 capsule-sphere candidates.
     Solver: see benchmarks/SOLVER_SETTINGS.md. -->
<mujoco model="obstacle_avoidance">
  <compiler angle="radian"/>
  <option timestep="0.01" gravity="0 0 0" cone="pyramidal" iterations="4" ls_iterations="8"/>
  <default>
    <joint type="hinge" axis="0 0 1" damping="0.05"/>
    <geom contype="0" conaffinity="0" condim="3"/>
    <motor ctrllimited="true" ctrlrange="-1 1"/>
  </default>
  <worldbody>
    <light pos="0 0 2" dir="0 0 -1"/>
    <geom name="obstacle1" type="sphere" pos="-0.380 0.050 0" size="0.04"
          contype="0" conaffinity="1" rgba="0.8 0.2 0.2 1"/>
    <geom name="obstacle2" type="sphere" pos="-0.010 0.253 0" size="0.04"
          contype="0" conaffinity="1" rgba="0.8 0.2 0.2 1"/>
    <geom name="obstacle3" type="sphere" pos="-0.106 -0.236 0" size="0.04"
          contype="0" conaffinity="1" rgba="0.8 0.2 0.2 1"/>
    <geom name="obstacle4" type="sphere" pos="0.454 -0.112 0" size="0.04"
          contype="0" conaffinity="1" rgba="0.8 0.2 0.2 1"/>
    <body name="link1">
      <joint name="joint1"/>
      <geom name="link1" type="capsule" fromto="0 0 0 0.17 0 0" size="0.02"
            contype="1" conaffinity="0" rgba="0.7 0.5 0.3 1"/>
      <body name="link2" pos="0.17 0 0">
        <joint name="joint2"/>
        <geom name="link2" type="capsule" fromto="0 0 0 0.16 0 0" size="0.02"
              contype="1" conaffinity="0" rgba="0.7 0.5 0.3 1"/>
        <body name="link3" pos="0.16 0 0">
          <joint name="joint3"/>
          <geom name="link3" type="capsule" fromto="0 0 0 0.16 0 0" size="0.02"
                contype="1" conaffinity="0" rgba="0.7 0.5 0.3 1"/>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="joint1" joint="joint1" gear="1"/>
    <motor name="joint2" joint="joint2" gear="1.25"/>
    <motor name="joint3" joint="joint3" gear="1.5"/>
  </actuator>
</mujoco>
