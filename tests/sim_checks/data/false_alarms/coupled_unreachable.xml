<mujoco model="coupled_unreachable">
  <!-- A true defect of the same shape: the distal joint follows the proximal one within
       0.05 rad, but its range ends at 0.6: the proximal joint cannot reach its limit 1.5; a
       second finger's distal joint turns twice as far as its proximal one (a joint equality)
       within the same range: the proximal one cannot pass half its range. -->
  <compiler angle="radian"/>
  <option integrator="implicitfast"/>
  <default>
    <joint type="hinge" axis="0 1 0" damping="0.05" armature="0.001"/>
    <geom type="capsule" size="0.01" contype="0" conaffinity="0"/>
  </default>
  <worldbody>
    <body name="palm">
      <geom type="box" size="0.05 0.05 0.01"/>
      <body name="a_proximal" pos="0.03 0 0.01">
        <joint name="a_j1" range="0 1.5"/>
        <geom fromto="0 0 0 0 0 0.05" mass="0.05"/>
        <body name="a_distal" pos="0 0 0.05">
          <joint name="a_j2" range="0 0.6"/>
          <geom fromto="0 0 0 0 0 0.04" mass="0.03"/>
        </body>
      </body>
      <body name="b_proximal" pos="-0.03 0 0.01">
        <joint name="b_j1" range="0 1.2"/>
        <geom fromto="0 0 0 0 0 0.05" mass="0.05"/>
        <body name="b_distal" pos="0 0 0.05">
          <joint name="b_j2" range="0 1.2"/>
          <geom fromto="0 0 0 0 0 0.04" mass="0.03"/>
        </body>
      </body>
    </body>
  </worldbody>
  <tendon>
    <fixed name="a_coupling" limited="true" range="-0.05 0.05">
      <joint joint="a_j1" coef="1"/>
      <joint joint="a_j2" coef="-1"/>
    </fixed>
  </tendon>
  <equality>
    <joint joint1="b_j2" joint2="b_j1" polycoef="0 2 0 0 0"/>
  </equality>
</mujoco>
