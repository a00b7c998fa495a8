<!--
  InvDoublePend-params (csp-envs). A cart on a rail (slider, range +-1 m) carrying two hinged
  poles of 0.6 m; the site `tip` marks the end of the second pole.

  Every physical number is Gymnasium 1.4's `inverted_double_pendulum.xml`
  (InvertedDoublePendulum-v5), kept with the same literals so the compiled model is the same bit
  for bit: RK4, timestep 0.01 (with frame_skip 5 one env step is 0.05 s), gravity with Gym's tiny
  x component, slider gear 500.
  Left out because they do not touch the physics: the stack size hint (nstack) and a custom
  frame_skip number that nothing reads.
  tools/gym_reference_mujoco.py checks this file against Gymnasium's, array by array.

  qpos: slider (cart x), hinge (first pole angle), hinge2 (second pole, relative to the first).
-->
<mujoco model="cartpole">
  <compiler inertiafromgeom="true"/>
  <option gravity="1e-5 0 -9.81" integrator="RK4" timestep="0.01"/>
  <default>
    <joint damping="0.05"/>
    <geom contype="0" friction="1 0.1 0.1" rgba="0.7 0.7 0 1"/>
  </default>
  <worldbody>
    <geom name="floor" type="plane" pos="0 0 -3.0" size="40 40 40" rgba="0.8 0.9 0.8 1"/>
    <geom name="rail" type="capsule" pos="0 0 0" quat="0.707 0 0.707 0" size="0.02 1" rgba="0.3 0.3 0.7 1"/>
    <body name="cart" pos="0 0 0">
      <joint name="slider" type="slide" axis="1 0 0" pos="0 0 0" limited="true" margin="0.01" range="-1 1"/>
      <geom name="cart" type="capsule" pos="0 0 0" quat="0.707 0 0.707 0" size="0.1 0.1"/>
      <body name="pole" pos="0 0 0">
        <joint name="hinge" type="hinge" axis="0 1 0" pos="0 0 0"/>
        <geom name="cpole" type="capsule" fromto="0 0 0 0 0 0.6" size="0.045 0.3" rgba="0 0.7 0.7 1"/>
        <body name="pole2" pos="0 0 0.6">
          <joint name="hinge2" type="hinge" axis="0 1 0" pos="0 0 0"/>
          <geom name="cpole2" type="capsule" fromto="0 0 0 0 0 0.6" size="0.045 0.3" rgba="0 0.7 0.7 1"/>
          <site name="tip" pos="0 0 .6" size="0.01 0.01"/>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="slide" joint="slider" gear="500" ctrllimited="true" ctrlrange="-1 1"/>
  </actuator>
</mujoco>
