<!-- Obstacle avoidance, after the authors' model (DESIGN.md): the push-object arm
     (x-y plane, capsules 0.17 / 0.16 / 0.16 m, radius 0.02 and joint damping 0.05 ours,
     gears 1 / 1.25 / 1.5, ctrl +-1), no ball, and four static spheres of radius 0.04 at
     (-0.380, 0.050), (-0.010, 0.253), (-0.106, -0.236) and (0.454, -0.112). No gravity.
     The obstacles are solid (they push back); only arm-obstacle pairs collide: 12
     capsule-sphere candidates.
     Arm frame: the authors'. Their obstacle model
     (Daniellayeghi/OptimisationBasedControl, models/planar_3d_examples/
     planar_good_comp_5.xml at commit 43fb396, loaded by
     app/tasks/par_mppi_ilqr_planar_obstacle.cpp, which starts from q = 0 and aims at
     q1 = 3 pi + 0.3) turns the arm's body by 90 degrees about x, so its hinge axes
     (0, -1, 0) are world -z and its links, along the body's -z, point along world +y
     at zero joint rotation; the first joint has ref = "-90" under angle="radian", i.e.
     -90 rad (not -pi/2). Here: links along +y, hinge axes (0, 0, -1), ref = -90 on the
     first joint, the same kinematics without the body rotation. The direction of the
     first link is phi1 = pi/2 - (q1 - ref) = pi/2 - 90 - q1 = -0.4646 - q1 (mod 2 pi):
     at q = 0 the arm points 26.6 degrees below +x, and growing q1 turns it clockwise
     (seen from +z); phi2 = phi1 - q2, phi3 = phi2 - q3 (tests/test_tasks.py
     checks the closed form against C MuJoCo). At the goal q1 = 9.72 the straight arm
     points at 136.2 degrees, towards the authors' target marker at (-0.350, 0.381)
     (132.6 degrees). Reading ref as -pi/2 would point q = 0 along +x and the goal at
     162.8 degrees, away from that marker.
     Our link lengths and radii are DESIGN.md's (0.17 / 0.16 / 0.16, r 0.02); the
     authors' file spaces the joints 0.18 / 0.18 with radii 0.03 / 0.028 / 0.028 (not
     adopted here: the push arm shares these dimensions).
     Pyramidal cones and 4 / 8 solver iterations, not the authors' elliptic cones and
     200: see docs/FIDELITY.md, "The contact tasks' MJX solver settings and cones". -->
<mujoco model="obstacle_avoidance">
  <compiler angle="radian"/>
  <option timestep="0.01" gravity="0 0 0" cone="pyramidal" iterations="4" ls_iterations="8"/>
  <default>
    <joint type="hinge" axis="0 0 -1" damping="0.05"/>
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
      <joint name="joint1" ref="-90"/>
      <geom name="link1" type="capsule" fromto="0 0 0 0 0.17 0" size="0.02"
            contype="1" conaffinity="0" rgba="0.7 0.5 0.3 1"/>
      <body name="link2" pos="0 0.17 0">
        <joint name="joint2"/>
        <geom name="link2" type="capsule" fromto="0 0 0 0 0.16 0" size="0.02"
              contype="1" conaffinity="0" rgba="0.7 0.5 0.3 1"/>
        <body name="link3" pos="0 0.16 0">
          <joint name="joint3"/>
          <geom name="link3" type="capsule" fromto="0 0 0 0 0.16 0" size="0.02"
                contype="1" conaffinity="0" rgba="0.7 0.5 0.3 1"/>
          <site name="tip" pos="0 0.16 0" size="0.01"/>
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
