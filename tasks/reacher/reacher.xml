<!-- Two-link planar reacher, after the DeepMind Control Suite's reacher (dm_control,
     suite/reacher.xml): in the horizontal plane (hinges about z), an arm capsule
     0.12 m long and a hand capsule 0.1 m long, both of radius 0.01 (density 1000), the
     fingertip (a sphere of radius 0.01) 0.12 m out along the hand; joint damping 0.01;
     motors of gear 0.05 limited to +-1; timestep 0.02 s (Euler); contacts off, as in
     the suite.
     The target: the suite moves a static sphere (radius 0.015 in reacher-hard) by
     editing the model per episode. Here it is part of the state, so that a seed's
     initial state draws it: a body on a hinge about z at the origin (the target's
     angle) carrying a slide along its own x axis (the target's radius), neither
     actuated, damped or pushed by anything (gravity is off: nothing here moves in z),
     so from rest the target stays where the initial state put it.
     Left out: the arena's floor and walls, the cameras and materials; the wrist's
     +-160 degree limit (a joint limit is a constraint row for MJX's solver; the
     controllers here never need to fold the hand that far), so an MJX step has no
     constraint solve. -->
<mujoco model="reacher">
  <option timestep="0.02" gravity="0 0 0">
    <flag contact="disable" constraint="disable"/>
  </option>
  <default>
    <joint type="hinge" axis="0 0 1" damping="0.01"/>
    <geom contype="0" conaffinity="0"/>
    <motor gear="0.05" ctrlrange="-1 1" ctrllimited="true"/>
  </default>
  <worldbody>
    <light pos="0 0 1" dir="0 0 -1"/>
    <body name="arm" pos="0 0 0.01">
      <joint name="shoulder"/>
      <geom name="arm" type="capsule" fromto="0 0 0 0.12 0 0" size="0.01" rgba="0.7 0.5 0.3 1"/>
      <body name="hand" pos="0.12 0 0">
        <joint name="wrist"/>
        <geom name="hand" type="capsule" fromto="0 0 0 0.1 0 0" size="0.01"
              rgba="0.7 0.5 0.3 1"/>
        <body name="finger" pos="0.12 0 0">
          <geom name="finger" type="sphere" size="0.01" rgba="0.8 0.2 0.2 1"/>
        </body>
      </body>
    </body>
    <body name="target_arm" pos="0 0 0.01">
      <joint name="target_angle" damping="0"/>
      <!-- MuJoCo needs mass on a moving body; this sphere is invisible. -->
      <geom name="target_hub" type="sphere" size="0.005" mass="0.01" rgba="0 0 0 0"/>
      <body name="target">
        <joint name="target_radius" type="slide" axis="1 0 0" damping="0"/>
        <geom name="target" type="sphere" size="0.015" mass="0.01" rgba="0.2 0.8 0.2 0.6"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="shoulder" joint="shoulder"/>
    <motor name="wrist" joint="wrist"/>
  </actuator>
</mujoco>
