<!-- Double pendulum: two 0.5 m capsules on parallel hinges; damping on the shoulder, armature and
     a spring (stiffness, springref) on the elbow. -->
<mujoco model="double_pendulum">
  <option timestep="0.002" gravity="0 0 -9.81"/>
  <default><geom contype="0" conaffinity="0" density="1000" type="capsule" size="0.025"/></default>
  <worldbody>
    <body name="upper" pos="0 0 2" euler="0 30 0">
      <joint name="shoulder" type="hinge" axis="0 1 0" damping="0.2"/>
      <geom fromto="0 0 0 0 0 -0.5"/>
      <body name="lower" pos="0 0 -0.5" euler="0 20 0">
        <joint name="elbow" type="hinge" axis="0 1 0" armature="0.05" stiffness="1" springref="10"/>
        <geom fromto="0 0 0 0 0 -0.5"/>
      </body>
    </body>
  </worldbody>
</mujoco>
