<!-- Floating base: a free box carrying a capsule arm on a hinge, zero gravity, tumbling from
     keyframe 0 (momentum and angular momentum are conserved). -->
<mujoco model="floating_base">
  <option timestep="0.002" gravity="0 0 0"/>
  <default><geom contype="0" conaffinity="0" density="500"/></default>
  <worldbody>
    <body name="base" pos="0 0 1">
      <freejoint name="root"/>
      <geom type="box" size="0.2 0.1 0.05"/>
      <body name="arm" pos="0.2 0 0">
        <joint name="shoulder" type="hinge" axis="0 0 1"/>
        <geom type="capsule" fromto="0 0 0 0.4 0 0" size="0.03"/>
      </body>
    </body>
  </worldbody>
  <keyframe>
    <key name="tumble" qpos="0 0 1 1 0 0 0 0.3" qvel="0.1 0 0 0.5 -0.3 1.0 2.0"/>
  </keyframe>
</mujoco>
