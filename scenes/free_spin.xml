<!-- Free body in zero gravity spinning near its intermediate principal axis (Dzhanibekov flip).
     Principal moments 1, 2, 3 kg m^2 along the body x, y, z axes. -->
<mujoco model="free_spin">
  <option timestep="0.001" gravity="0 0 0"/>
  <worldbody>
    <body name="tbar" pos="0 0 1">
      <freejoint name="root"/>
      <inertial pos="0 0 0" mass="1" diaginertia="1 2 3"/>
      <geom type="box" size="0.3 0.2 0.1" contype="0" conaffinity="0" mass="0"/>
    </body>
  </worldbody>
  <keyframe>
    <key name="spin" qpos="0 0 1 1 0 0 0" qvel="0 0 0 0.01 5 0.01"/>
  </keyframe>
</mujoco>
