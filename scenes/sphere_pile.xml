<!-- Sphere pile: 8 spheres (r = 0.1 m, 1000 kg/m^3) dropped in a column onto a plane; they
     collide with the plane and with each other (plane-sphere and sphere-sphere contacts). -->
<mujoco model="sphere_pile">
  <option timestep="0.002" gravity="0 0 -9.81"/>
  <default><geom friction="0.6 0.005 0.0001" density="1000"/></default>
  <worldbody>
    <geom name="floor" type="plane" size="5 5 0.1"/>
    <body name="s0" pos="-0.124 -0.079 0.150"><freejoint/><geom type="sphere" size="0.1"/></body>
    <body name="s1" pos="0.090 0.025 0.400"><freejoint/><geom type="sphere" size="0.1"/></body>
    <body name="s2" pos="-0.122 -0.020 0.650"><freejoint/><geom type="sphere" size="0.1"/></body>
    <body name="s3" pos="-0.006 -0.102 0.900"><freejoint/><geom type="sphere" size="0.1"/></body>
    <body name="s4" pos="0.070 -0.116 1.150"><freejoint/><geom type="sphere" size="0.1"/></body>
    <body name="s5" pos="-0.033 0.005 1.400"><freejoint/><geom type="sphere" size="0.1"/></body>
    <body name="s6" pos="-0.021 0.026 1.650"><freejoint/><geom type="sphere" size="0.1"/></body>
    <body name="s7" pos="0.071 0.137 1.900"><freejoint/><geom type="sphere" size="0.1"/></body>
  </worldbody>
</mujoco>
