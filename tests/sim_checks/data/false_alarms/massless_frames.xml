<mujoco model="massless_frames">
  <!-- An arm link carrying bodies with no mass of their own and no joint (a camera frame, a
       wrist frame, a finger pad): legal in MuJoCo, the moving parent carries the mass. -->
  <compiler angle="radian"/>
  <option integrator="implicitfast"/>
  <worldbody>
    <body name="base">
      <geom type="box" size="0.1 0.1 0.05" contype="0" conaffinity="0"/>
      <body name="link" pos="0 0 0.1">
        <joint name="shoulder" type="hinge" axis="0 0 1" range="-1.5 1.5" damping="0.5"/>
        <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.03" mass="1"/>
        <body name="camera_frame" pos="0.1 0 0.05">
          <site name="camera" size="0.01"/>
          <camera name="wrist_cam" pos="0 0 0"/>
        </body>
        <body name="wrist_frame" pos="0.3 0 0">
          <body name="finger_pad" pos="0.02 0 0">
            <geom type="box" size="0.01 0.01 0.01" mass="0" contype="0" conaffinity="0"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
