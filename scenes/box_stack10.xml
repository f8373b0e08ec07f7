<!-- Stack of 10 boxes (0.2 m, 1000 kg/m^3, friction 0.6) resting on a plane, 2 mm apart: the
     stacking benchmark of issue 3 (the top box's drift measures the solver). -->
<mujoco model="box_stack10">
  <option timestep="0.002" gravity="0 0 -9.81"/>
  <default><geom friction="0.6 0.005 0.0001" density="1000"/></default>
  <worldbody>
    <geom name="floor" type="plane" size="5 5 0.1"/>
    <body name="b0" pos="0 0 0.100"><freejoint/><geom type="box" size="0.1 0.1 0.1"/></body>
    <body name="b1" pos="0 0 0.302"><freejoint/><geom type="box" size="0.1 0.1 0.1"/></body>
    <body name="b2" pos="0 0 0.504"><freejoint/><geom type="box" size="0.1 0.1 0.1"/></body>
    <body name="b3" pos="0 0 0.706"><freejoint/><geom type="box" size="0.1 0.1 0.1"/></body>
    <body name="b4" pos="0 0 0.908"><freejoint/><geom type="box" size="0.1 0.1 0.1"/></body>
    <body name="b5" pos="0 0 1.110"><freejoint/><geom type="box" size="0.1 0.1 0.1"/></body>
    <body name="b6" pos="0 0 1.312"><freejoint/><geom type="box" size="0.1 0.1 0.1"/></body>
    <body name="b7" pos="0 0 1.514"><freejoint/><geom type="box" size="0.1 0.1 0.1"/></body>
    <body name="b8" pos="0 0 1.716"><freejoint/><geom type="box" size="0.1 0.1 0.1"/></body>
    <body name="b9" pos="0 0 1.918"><freejoint/><geom type="box" size="0.1 0.1 0.1"/></body>
  </worldbody>
</mujoco>
