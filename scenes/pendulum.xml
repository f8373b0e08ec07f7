<!-- Single pendulum: a 1 m capsule on a hinge about y, started 0.1 rad from vertical. -->
<mujoco model="pendulum">
  <option timestep="0.002" gravity="0 0 -9.81"/>
  <default><geom contype="0" conaffinity="0" density="1000"/></default>
  <worldbody>
    <body name="link" pos="0 0 2" euler="0 5.7296 0">
      <joint name="hinge" type="hinge" axis="0 1 0"/>
      <geom type="capsule" fromto="0 0 0 0 0 -1" size="0.03"/>
    </body>
  </worldbody>
</mujoco>
