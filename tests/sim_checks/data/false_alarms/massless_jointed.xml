<mujoco model="massless_jointed">
  <!-- A true defect of the same shape: a massless body with a joint of its own. -->
  <compiler angle="radian"/>
  <option integrator="implicitfast"/>
  <worldbody>
    <body name="base">
      <geom type="box" size="0.1 0.1 0.05" contype="0" conaffinity="0"/>
      <body name="link" pos="0 0 0.1">
        <joint name="shoulder" type="hinge" axis="0 0 1" range="-1.5 1.5" damping="0.5"/>
        <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.03" mass="1"/>
        <body name="wrist_frame" pos="0.3 0 0">
          <joint name="wrist" type="hinge" axis="1 0 0" range="-1 1"/>
          <site name="tool" size="0.01"/>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
