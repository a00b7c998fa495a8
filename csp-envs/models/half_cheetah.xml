<!--
  Cheetah-vel-ood (csp-envs). The planar half cheetah: torso with head, back and front legs of
  thigh, shin and foot.

  Every physical number is Gymnasium 1.4's `half_cheetah.xml` (HalfCheetah-v5), kept with the
  same literals and the same geometry attributes (fromto, axisangle) so the compiled model is the
  same bit for bit. Timestep 0.01 as there; with frame_skip 5 one env step is 0.05 s.
  One change of form: Gymnasium's file derives the bodies' inertia from the geoms and rescales
  it with `settotalmass="14"`, an attribute MuJoCo 3.17 deprecates (it warns on every load and
  appends to MUJOCO_LOG.TXT). Here each body states the result, the `inertial` MuJoCo computes
  from Gymnasium's file (position, orientation, mass, diagonal inertia, written with 17
  significant digits), and `inertiafromgeom="false"` makes the compiler use it as it is.
  Left out because they do not touch the physics: lights, cameras, textures, materials, the
  stack size hint (nstack) and one unused user number per geom (nuser_geom).
  tools/gym_reference_mujoco.py checks this file against Gymnasium's, array by array.

  qpos: rootx, rootz, rooty (torso pitch), bthigh, bshin, bfoot, fthigh, fshin, ffoot.
  Actuators: six motors (gears 120 90 60 120 60 30, ctrl in [-1, 1]) in that joint order.
-->
<mujoco model="cheetah">
  <compiler angle="radian" inertiafromgeom="false"/>
  <option gravity="0 0 -9.81" timestep="0.01"/>
  <default>
    <joint armature=".1" damping=".01" limited="true" solimplimit="0 .8 .03" solreflimit=".02 1" stiffness="8"/>
    <geom conaffinity="0" condim="3" contype="1" friction=".4 .1 .1" rgba="0.8 0.6 .4 1" solimp="0.0 0.8 0.01" solref="0.02 1"/>
    <motor ctrllimited="true" ctrlrange="-1 1"/>
  </default>
  <worldbody>
    <geom name="floor" type="plane" pos="0 0 0" size="40 40 40" conaffinity="1" condim="3" rgba="0.8 0.9 0.8 1"/>
    <body name="torso" pos="0 0 .7">
      <inertial pos="0.15238987816307403 0.0 0.025398313027179008" quat="0.5224297915933479 0.4765155956059912 0.4765155956059912 0.5224297915933479" mass="6.25020920502092" diaginertia="0.8971176881117434 0.8856554522351578 0.01796092340796636"/>
      <joint name="rootx" type="slide" axis="1 0 0" pos="0 0 0" armature="0" damping="0" limited="false" stiffness="0"/>
      <joint name="rootz" type="slide" axis="0 0 1" pos="0 0 0" armature="0" damping="0" limited="false" stiffness="0"/>
      <joint name="rooty" type="hinge" axis="0 1 0" pos="0 0 0" armature="0" damping="0" limited="false" stiffness="0"/>
      <geom name="torso" type="capsule" fromto="-.5 0 0 .5 0 0" size="0.046"/>
      <geom name="head" type="capsule" pos=".6 0 .1" axisangle="0 1 0 .87" size="0.046 .15"/>
      <body name="bthigh" pos="-.5 0 0">
        <inertial pos="0.1 0.0 -0.13" quat="-0.32328956686350335 -0.0 -0.9463000876874145 -0.0" mass="1.5435146443514645" diaginertia="0.01684433958158996 0.01684433958158996 0.0015760215899581589"/>
        <joint name="bthigh" type="hinge" axis="0 1 0" pos="0 0 0" range="-.52 1.05" stiffness="240" damping="6"/>
        <geom name="bthigh" type="capsule" pos=".1 0 -.13" axisangle="0 1 0 -3.8" size="0.046 .145"/>
        <body name="bshin" pos=".16 0 -.25">
          <inertial pos="-0.14 0.0 -0.07" quat="0.5276199315484069 -0.0 -0.8494805517684643 -0.0" mass="1.5874476987447697" diaginertia="0.018267419079497905 0.018267419079497905 0.0016225027615062756"/>
          <joint name="bshin" type="hinge" axis="0 1 0" pos="0 0 0" range="-.785 .785" stiffness="180" damping="4.5"/>
          <geom name="bshin" type="capsule" pos="-.14 0 -.07" axisangle="0 1 0 -2.03" size="0.046 .15" rgba="0.9 0.6 0.6 1"/>
          <body name="bfoot" pos="-.28 0 -.14">
            <inertial pos="0.03 0.0 -0.097" quat="0.9909013312045479 -0.0 -0.1345903110073483 -0.0" mass="1.0953974895397491" diaginertia="0.0063524232635983275 0.0063524232635983275 0.0011019136401673642"/>
            <joint name="bfoot" type="hinge" axis="0 1 0" pos="0 0 0" range="-.4 .785" stiffness="120" damping="3"/>
            <geom name="bfoot" type="capsule" pos=".03 0 -.097" axisangle="0 1 0 -.27" size="0.046 .094" rgba="0.9 0.6 0.6 1"/>
          </body>
        </body>
      </body>
      <body name="fthigh" pos=".5 0 0">
        <inertial pos="-0.07 0.0 -0.12" quat="0.9663899781345132 0.0 0.2570805518921551 0.0" mass="1.4380753138075317" diaginertia="0.013739643347280341 0.013739643347280341 0.0014644667782426782"/>
        <joint name="fthigh" type="hinge" axis="0 1 0" pos="0 0 0" range="-1 .7" stiffness="180" damping="4.5"/>
        <geom name="fthigh" type="capsule" pos="-.07 0 -.12" axisangle="0 1 0 .52" size="0.046 .133"/>
        <body name="fshin" pos="-.14 0 -.24">
          <inertial pos="0.065 0.0 -0.09" quat="0.955336489125606 -0.0 -0.29552020666133955 -0.0" mass="1.200836820083682" diaginertia="0.008222108619246861 0.008222108619246861 0.001213468451882845"/>
          <joint name="fshin" type="hinge" axis="0 1 0" pos="0 0 0" range="-1.2 .87" stiffness="120" damping="3"/>
          <geom name="fshin" type="capsule" pos=".065 0 -.09" axisangle="0 1 0 -.6" size="0.046 .106" rgba="0.9 0.6 0.6 1"/>
          <body name="ffoot" pos=".13 0 -.18">
            <inertial pos="0.045 0.0 -0.07" quat="0.955336489125606 -0.0 -0.29552020666133955 -0.0" mass="0.8845188284518829" diaginertia="0.003529109456066946 0.003529109456066946 0.0008788040167364017"/>
            <joint name="ffoot" type="hinge" axis="0 1 0" pos="0 0 0" range="-.5 .5" stiffness="60" damping="1.5"/>
            <geom name="ffoot" type="capsule" pos=".045 0 -.07" axisangle="0 1 0 -.6" size="0.046 .07" rgba="0.9 0.6 0.6 1"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="bthigh" joint="bthigh" gear="120"/>
    <motor name="bshin" joint="bshin" gear="90"/>
    <motor name="bfoot" joint="bfoot" gear="60"/>
    <motor name="fthigh" joint="fthigh" gear="120"/>
    <motor name="fshin" joint="fshin" gear="60"/>
    <motor name="ffoot" joint="ffoot" gear="30"/>
  </actuator>
</mujoco>
