<!-- Push object, after the authors' model (DESIGN.md). A 3-link arm in the horizontal
     x-y plane (hinge axes +z, base at (0, 0, 0.042), links along +x at q = 0): capsules
     0.17 / 0.16 / 0.16 m long, radius 0.02 (ours), joint damping 0.05 (ours); motors
     with gears 1 / 1.25 / 1.5, ctrl +-1. A ball (sphere r 0.042, 0.6 kg) on x and y
     slide joints with damping 3; its body sits at (0, 0, 0.042), so qpos = (ball x,
     ball y) and the ball rests on the floor.
     Floor, gravity and ball-floor contact, as the authors built them: their push model
     (models/contact_comp/point_mass_tendon.xml, loaded by
     app/tasks/par_mppi_ilqr_planar_push_2d.cpp; read at commits 03530fc / 5e774e7)
     has a ground plane, gravity on, friction 0.7, and the ball on x/y slides (damping
     3, no frictionloss) with its centre at z = its radius, i.e. exactly on the plane.
     Measured with C MuJoCo 4.0.1 on that geometry (from 0.3 m/s, 1 s, their 0.005 s
     step): the sphere-plane contact is found (ncon = 1) but yields no constraint rows
     (nefc = 0: the slides give the contact normal no dof), and the ball travels
     0.0596 m, exactly the damping-only value 0.3 (m/b)(1 - exp(-bt/m)); pressing it
     0.1 mm into the plane instead stops it within 0.4 mm, a friction bound set by the
     penetration stiffness, not by its weight. So in the authors' simulation the floor
     exerts no force and the ball is slowed by its slide damping alone (time constant
     m/b = 0.2 s), which is what this model does: damping 3, frictionloss 0, and the
     floor plane visual only (no candidate contact, so MJX cannot add a row that C
     would not). (An earlier version of this file put mu m g = 4.12 N of dry friction
     on each slide, reading DESIGN.md's "friction stops the ball" literally; no method
     moved the ball against it.) The arm's joints are about z, so gravity does no work
     on it; the arm (base at z = 0.042, the ball's centre height) is 0.022 m above the
     floor at its lowest and collides with the ball only.
     Walls: four planes at x = +-0.61 and y = +-0.61, facing inwards.
     Collisions (contype/conaffinity bits): arm-ball and ball-walls only:
     3 capsule-sphere and 4 plane-sphere candidates. condim 3: the ball has no
     rotational dofs and the arm turns about z, perpendicular to every arm-ball contact
     normal, so the authors' condim 4 (torsional friction) would act on no relative
     motion; condim 3 is the same physics with fewer constraint rows. Pyramidal cones
     and 4 / 8 solver iterations, not the authors' elliptic cones and 200: see
     docs/FIDELITY.md, "The contact tasks' MJX solver settings and cones". -->
<mujoco model="push_object">
  <compiler angle="radian"/>
  <option timestep="0.01" gravity="0 0 -9.81" cone="pyramidal" iterations="4" ls_iterations="8"/>
  <default>
    <joint type="hinge" axis="0 0 1" damping="0.05"/>
    <geom contype="0" conaffinity="0" condim="3"/>
    <motor ctrllimited="true" ctrlrange="-1 1"/>
  </default>
  <worldbody>
    <light pos="0 0 2" dir="0 0 -1"/>
    <geom name="floor" type="plane" size="0.7 0.7 0.01" rgba="0.3 0.3 0.35 1"/>
    <geom name="wall_px" type="plane" pos="0.61 0 0" zaxis="-1 0 0" size="0.7 0.1 0.01"
          contype="0" conaffinity="1" rgba="0.5 0.5 0.5 0.3"/>
    <geom name="wall_nx" type="plane" pos="-0.61 0 0" zaxis="1 0 0" size="0.7 0.1 0.01"
          contype="0" conaffinity="1" rgba="0.5 0.5 0.5 0.3"/>
    <geom name="wall_py" type="plane" pos="0 0.61 0" zaxis="0 -1 0" size="0.7 0.1 0.01"
          contype="0" conaffinity="1" rgba="0.5 0.5 0.5 0.3"/>
    <geom name="wall_ny" type="plane" pos="0 -0.61 0" zaxis="0 1 0" size="0.7 0.1 0.01"
          contype="0" conaffinity="1" rgba="0.5 0.5 0.5 0.3"/>
    <site name="goal" type="sphere" pos="0.25 -0.22 0.042" size="0.042" rgba="0 1 0 0.3"/>
    <body name="link1" pos="0 0 0.042">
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
    <body name="ball" pos="0 0 0.042">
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
