<!-- Spherical pendulum: a 1 m capsule on a ball joint, tilted and spinning about the vertical. -->
<mujoco model="ball_pendulum">
  <option timestep="0.002" gravity="0 0 -9.81"/>
  <default><geom contype="0" conaffinity="0" density="1000"/></default>
  <worldbody>
    <body name="bob" pos="0 0 2" euler="20 10 0">
      <joint name="ball" type="ball"/>
      <geom type="capsule" fromto="0 0 0 0 0 -1" size="0.03"/>
    </body>
  </worldbody>
  <keyframe>
    <key name="spin" qpos="0.9833 0.1723 0.0858 0.0 " qvel="0 0 2"/>
  </keyframe>
</mujoco>
