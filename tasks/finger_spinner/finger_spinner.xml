<!-- Finger-spinner, after the authors' model (DESIGN.md), itself a variant of the
     DeepMind control suite finger. The finger moves in the x-z plane (hinge axes -y, as
     in the control suite), hanging along -z at q = 0; positive angles swing its tip
     towards +x, where the spinner is. No gravity.
     Finger: capsules 0.17 m (r 0.03) and 0.16 m (r 0.028), the distal link 0.18 m below
     the base (as in the control suite); joint damping 0.1 and limits +-1.92 rad (+-110
     deg, the control suite's) are ours; motors with gears 3 and 1.5, ctrl +-1.
     Spinner: two capsules (r 0.04, half-length 0.09, 0.02 m either side of the hinge;
     the control suite's shape) on a hinge with damping 0.15 and frictionloss 0.01.
     Angle 0: the spinner's long axis along +z.
     Placement (adjusted): the hinge is 0.4 m beside the finger base at the same height,
     as in the control suite, not at (-0.2, -0.4) (0.447 m away). With these link
     lengths the fingertip's centre comes no closer than 0.107 m to a hinge 0.447 m away,
     while the spinner is 0.06 m wide either side of its axis: only the spinner's ends
     can be touched, and at the start angle -4.5 nothing can (64 x 225 random-control
     steps from the start made no contact). From 0.4 m the fingertip reaches 0.06 m of
     the hinge and touches the spinner at every angle. At the start (0.57, 0, -4.5) the
     fingertip is 0.2 m from the spinner.
     Only the finger-spinner pairs collide (contype/conaffinity bits): 4 capsule-capsule
     candidate contacts. Pyramidal friction cones, not the authors' elliptic ones: MJX's
     jax backend simulates elliptic cones, but jax.jacfwd through its step is NaN with
     them (every entry of A and B, in float32, even in states with no active contact),
     which would leave iLQG without derivatives; pyramidal cones give finite Jacobians
     that match finite differences. Solver iterations: see benchmarks/SOLVER_SETTINGS.md. -->
<mujoco model="finger_spinner">
  <compiler angle="radian"/>
  <option timestep="0.01" gravity="0 0 0" cone="pyramidal" iterations="4" ls_iterations="8"/>
  <default>
    <joint type="hinge" axis="0 -1 0"/>
    <geom contype="0" conaffinity="0"/>
    <motor ctrllimited="true" ctrlrange="-1 1"/>
  </default>
  <worldbody>
    <light pos="0 -2 1" dir="0 1 -0.5"/>
    <body name="proximal" pos="0 0 0">
      <joint name="proximal" damping="0.1" limited="true" range="-1.92 1.92"/>
      <geom name="proximal" type="capsule" fromto="0 0 0 0 0 -0.17" size="0.03"
            contype="1" conaffinity="0" rgba="0.7 0.5 0.3 1"/>
      <body name="distal" pos="0 0 -0.18">
        <joint name="distal" damping="0.1" limited="true" range="-1.92 1.92"/>
        <geom name="distal" type="capsule" fromto="0 0 0 0 0 -0.16" size="0.028"
              contype="1" conaffinity="0" rgba="0.7 0.5 0.3 1"/>
      </body>
    </body>
    <body name="spinner" pos="0.4 0 0">
      <joint name="hinge" damping="0.15" frictionloss="0.01"/>
      <geom name="cap1" type="capsule" size="0.04 0.09" pos="0.02 0 0"
            contype="0" conaffinity="1" rgba="0.3 0.5 0.7 1"/>
      <geom name="cap2" type="capsule" size="0.04 0.09" pos="-0.02 0 0"
            contype="0" conaffinity="1" rgba="0.3 0.5 0.7 1"/>
    </body>
  </worldbody>
  <actuator>
    <motor name="proximal" joint="proximal" gear="3"/>
    <motor name="distal" joint="distal" gear="1.5"/>
  </actuator>
</mujoco>
