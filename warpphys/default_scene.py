"""Embedded scenes of ``warpphys run`` (no file needed): ``chain5`` (the default when no scene is
given: the 5-link hinge chain of scenes/chain5.xml) and ``box_pile`` (the contact demo of
``make run``: scenes/box_pile.xml). Tests keep each equal to its file."""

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

BOX_PILE_XML = """
<!-- Box pile: 8 boxes (0.2 m, 1000 kg/m^3) dropped in a loose column onto a plane, settling
     into a pile (plane-box and box-box contacts). The benchmark scene of issue 3. -->
<mujoco model="box_pile">
  <option timestep="0.002" gravity="0 0 -9.81"/>
  <default><geom friction="0.6 0.005 0.0001" density="1000"/></default>
  <worldbody>
    <geom name="floor" type="plane" size="5 5 0.1"/>
    <body name="b0" pos="0.122 0.123 0.150" euler="0 0 46.4"><freejoint/><geom type="box" size="0.1 0.1 0.1"/></body>
    <body name="b1" pos="-0.086 -0.178 0.400" euler="0 0 34.5"><freejoint/><geom type="box" size="0.1 0.1 0.1"/></body>
    <body name="b2" pos="-0.037 -0.182 0.650" euler="0 0 4.4"><freejoint/><geom type="box" size="0.1 0.1 0.1"/></body>
    <body name="b3" pos="0.200 0.061 0.900" euler="0 0 21.1"><freejoint/><geom type="box" size="0.1 0.1 0.1"/></body>
    <body name="b4" pos="-0.026 0.190 1.150" euler="0 0 80.8"><freejoint/><geom type="box" size="0.1 0.1 0.1"/></body>
    <body name="b5" pos="0.138 -0.043 1.400" euler="0 0 44.4"><freejoint/><geom type="box" size="0.1 0.1 0.1"/></body>
    <body name="b6" pos="0.071 -0.176 1.650" euler="0 0 50.0"><freejoint/><geom type="box" size="0.1 0.1 0.1"/></body>
    <body name="b7" pos="-0.091 0.152 1.900" euler="0 0 5.8"><freejoint/><geom type="box" size="0.1 0.1 0.1"/></body>
  </worldbody>
</mujoco>
"""

# name -> MJCF text; ``warpphys run NAME`` runs one.
EMBEDDED = {"chain5": CHAIN5_XML, "box_pile": BOX_PILE_XML}
