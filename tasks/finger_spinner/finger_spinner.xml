<!-- Finger-spinner as the authors built it (DESIGN.md, "Facts from the authors'
     original C++ code"; their MJCF: Daniellayeghi/OptimisationBasedControl,
     models/finger.xml, read at commit 03530fc), itself a variant of the DeepMind
     control suite finger. The finger moves in the x-z plane (hinge axes -y). No gravity.
     Placement (the authors'): finger base at (-0.2, 0, -0.01), spinner hinge at
     (-0.2, 0, -0.4): straight below the base, 0.39 m away. The fingertip capsule's far
     end is 0.18 + 0.161 + 0.03 = 0.371 m from the base and the spinner's ends reach
     0.13 m from its hinge, so the fingertip reaches the spinner (tests/
     test_tasks.py checks it with C MuJoCo).
     Joint reference (the authors'): the proximal joint has ref = -90 degrees
     (-pi/2 here, compiler angle="radian"), so q = 0 is the model frame rotated by
     +90 degrees about -y: at q = (0, 0) the finger points along +x; the start
     q = (0.57, 0) points it 122.6 degrees from straight down, up and to +x.
     Finger: capsules 0.17 m (r 0.03) and 0.16 m (r 0.028), the distal link 0.18 m below
     the base; the distal capsule is visual only and a fingertip capsule (r 0.03, from
     0.13 to 0.161 m along the distal link) collides, as in the authors' model; joint
     damping 0.05 and no joint limits (the authors'); motors with gears 3 and 1.5,
     ctrl +-1.
     Spinner: two capsules (r 0.04, half-length 0.09, 0.02 m either side of the hinge)
     on a hinge with damping 0.15 (DESIGN.md; the file at commit 03530fc has 0.35) and
     frictionloss 0.01. Angle 0: the spinner's long axis along +z.
     Contact: the authors' very soft solimp="0 0.9 0.01" solref=".02 1" on every geom.
     Only the finger-spinner pairs collide (contype/conaffinity bits): 4
     capsule-capsule candidates (proximal, fingertip x cap1, cap2).
     Deviations forced by MJX: pyramidal friction cones, not the authors' elliptic ones
     (jax.jacfwd through MJX's elliptic-cone step is NaN in every entry of A and B,
     even out of contact; pyramidal cones give finite Jacobians that match finite
     differences); solver iterations 4 / ls_iterations 8, not the authors' 200 (what
     MJX affords on CPU; docs/FIDELITY.md, solver settings); the authors' cylinder
     decorations are left out (MJX cannot collide cylinders fully, and they only
     decorate). -->
<mujoco model="finger_spinner">
  <compiler angle="radian"/>
  <option timestep="0.01" gravity="0 0 0" cone="pyramidal" iterations="4" ls_iterations="8"/>
  <default>
    <joint type="hinge" axis="0 -1 0"/>
    <geom contype="0" conaffinity="0" solimp="0 0.9 0.01" solref=".02 1"/>
    <motor ctrllimited="true" ctrlrange="-1 1"/>
  </default>
  <worldbody>
    <light pos="0 -2 1" dir="0 1 -0.5"/>
    <body name="proximal" pos="-0.2 0 -0.01">
      <joint name="proximal" ref="-1.5707963267948966" damping="0.05"/>
      <geom name="proximal" type="capsule" fromto="0 0 0 0 0 -0.17" size="0.03"
            contype="1" conaffinity="0" rgba="0.7 0.5 0.3 1"/>
      <body name="distal" pos="0 0 -0.18">
        <joint name="distal" damping="0.05"/>
        <geom name="distal" type="capsule" fromto="0 0 0 0 0 -0.16" size="0.028"
              rgba="0.7 0.5 0.3 1"/>
        <geom name="fingertip" type="capsule" fromto="0 0 -0.13 0 0 -0.161" size="0.03"
              contype="1" conaffinity="0" rgba="0.7 0.4 0.2 1"/>
      </body>
    </body>
    <body name="spinner" pos="-0.2 0 -0.4">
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
