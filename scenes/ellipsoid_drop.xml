<!-- Ellipsoid drop: three ellipsoids (semi-axes 0.2, 0.15, 0.1 m, 1000 kg/m^3) on a plane:
     "resting" stands on its shortest axis, "dropped" falls 5 cm onto it, "rocking" starts tilted
     5 degrees about x (its lowest point on the floor) and rocks about the bottom of its y-z
     ellipse (radius of curvature 0.15^2 / 0.1 = 0.225 m). Plane-ellipsoid contacts: the
     deepest point of the ellipsoid. -->
<mujoco model="ellipsoid_drop">
  <option timestep="0.002" gravity="0 0 -9.81"/>
  <default><geom friction="0.6 0.005 0.0001" density="1000"/></default>
  <worldbody>
    <geom name="floor" type="plane" size="5 5 0.1"/>
    <body name="resting" pos="0 0 0.1"><freejoint/><geom type="ellipsoid" size="0.2 0.15 0.1"/></body>
    <body name="dropped" pos="1 0 0.15"><freejoint/><geom type="ellipsoid" size="0.2 0.15 0.1"/></body>
    <body name="rocking" pos="2 0 0.10047" euler="5 0 0"><freejoint/><geom type="ellipsoid" size="0.2 0.15 0.1"/></body>
  </worldbody>
</mujoco>
