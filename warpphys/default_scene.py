"""The embedded default scene of ``warpphys run`` (no file needed): the 5-link hinge chain of
scenes/chain5.xml."""

CHAIN5_XML = """
<mujoco model="chain5">
  <option timestep="0.002" gravity="0 0 -9.81"/>
  <default><geom contype="0" conaffinity="0" density="1000" type="capsule" size="0.02" fromto="0 0 0 0.3 0 0"/>
    <joint type="hinge" damping="0.002"/></default>
  <worldbody>
    <body name="l1" pos="0 0 2">
      <joint name="j1" axis="0 1 0"/><geom/>
      <body name="l2" pos="0.3 0 0" euler="0 20 0">
        <joint name="j2" axis="0 0 1"/><geom/>
        <body name="l3" pos="0.3 0 0" euler="0 20 0">
          <joint name="j3" axis="0 1 0"/><geom/>
          <body name="l4" pos="0.3 0 0" euler="0 20 0">
            <joint name="j4" axis="0 0 1"/><geom/>
            <body name="l5" pos="0.3 0 0" euler="0 20 0">
              <joint name="j5" axis="0 1 0"/><geom/>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
"""
