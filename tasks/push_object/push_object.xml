<!-- Push object, after the authors' model (DESIGN.md). A 3-link arm in the horizontal
     x-y plane (hinge axes +z, base at (0, 0, 0.042), links along +x at q = 0): capsules
     0.17 / 0.16 / 0.16 m long, radius 0.02 (ours), joint damping 0.05 (ours); motors
     with gears 1 / 1.25 / 1.5, ctrl +-1. A ball (sphere r 0.042, 0.6 kg) on x and y
     slide joints with damping 3; its body sits at (0, 0, 0.042), so qpos = (ball x,
     ball y) and the ball rests on the floor.
     Floor, gravity and ball-floor friction (the authors' push models have a floor
     plane and gravity; their models/contact_comp/planar_push_2d.xml, read at commit
     03530fc, puts the object on x/y slides resting on a ground plane, friction 0.7):
     a floor plane at z = 0 under the ball, gravity (0, 0, -9.81), friction 0.7.
     Deviation, and why: the ball keeps the state layout (x/y slides, no z dof), so
     the floor cannot carry its weight through a joint, and a floor contact then does
     not give Coulomb friction. Measured with C MuJoCo (from 0.3 m/s along x, 1 s):
     ball exactly on the floor (distance 0): no constraint rows, speed 2.3e-3 m/s at
     1 s, the same as slide damping alone (0.3 exp(-5)); ball 2 mm into the floor: it
     stops within 0.2 mm, a friction bound set by the contact's penetration stiffness,
     not by the ball's weight. So the ball-floor friction is the slides' dry friction,
     frictionloss = mu m g = 0.7 * 0.6 * 9.81 = 4.12 N on each slide (Coulomb friction
     at the ball's true normal force; per axis, so a diagonal slide meets up to sqrt(2)
     times more), and the floor plane is visual only (no candidate contact). From
     0.3 m/s the ball then stops within 1 s after about 4 mm
     (tests/test_task_instances.py). The arm's joints are about z, so gravity does no
     work on it; the arm (base at z = 0.042, the ball's centre height) is 0.022 m above
     the floor at its lowest, collides with the ball only, and still pushes it.
     Walls: four planes at x = +-0.61 and y = +-0.61, facing inwards.
     Collisions (contype/conaffinity bits): arm-ball and ball-walls only:
     3 capsule-sphere and 4 plane-sphere candidates. condim 3: the ball has no
     rotational dofs and the arm turns about z, perpendicular to every arm-ball contact
     normal, so the authors' condim 4 (torsional friction) would act on no relative
     motion; condim 3 is the same physics with fewer constraint rows. Pyramidal cones
     and 4 / 8 solver iterations, not the authors' elliptic cones and 200: see
     benchmarks/SOLVER_SETTINGS.md. -->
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
      <joint name="ball_x" type="slide" axis="1 0 0" damping="3" frictionloss="4.12"/>
      <joint name="ball_y" type="slide" axis="0 1 0" damping="3" frictionloss="4.12"/>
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
