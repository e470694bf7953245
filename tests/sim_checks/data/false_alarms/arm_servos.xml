<mujoco model="arm_servos">
  <!-- The same arm with position servos tuned for the gripper it was shipped without. -->
  <compiler angle="radian"/>
  <option integrator="implicitfast"/>
  <default>
    <joint type="hinge" axis="0 1 0" damping="0.01" armature="0.001"/>
    <geom type="capsule" size="0.04" contype="0" conaffinity="0"/>
  </default>
  <worldbody>
    <body name="base" pos="0 0 1">
      <geom type="cylinder" size="0.08 0.05"/>
      <body name="upper_arm">
        <joint name="shoulder" range="-3 3"/>
        <geom fromto="0 0 0 0.5 0 0" mass="8"/>
        <body name="forearm" pos="0.5 0 0">
          <joint name="elbow" range="-3 3"/>
          <geom fromto="0 0 0 0.45 0 0" mass="4"/>
          <body name="wrist" pos="0.45 0 0">
            <joint name="wrist_pitch" range="-3 3"/>
            <geom fromto="0 0 0 0.08 0 0" size="0.03" mass="0.6"/>
            <body name="flange" pos="0.08 0 0">
              <joint name="wrist_roll" axis="1 0 0" range="-3 3" armature="0"/>
              <geom fromto="0 0 0 0.02 0 0" size="0.01" mass="0.005"/>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <position name="shoulder" joint="shoulder" kp="800" kv="40" ctrlrange="-3 3"/>
    <position name="elbow" joint="elbow" kp="400" kv="15" ctrlrange="-3 3"/>
    <position name="wrist_pitch" joint="wrist_pitch" kp="50" kv="1" ctrlrange="-3 3"/>
    <position name="wrist_roll" joint="wrist_roll" kp="20" kv="0.5" ctrlrange="-3 3"/>
  </actuator>
</mujoco>
