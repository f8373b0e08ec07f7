<!-- Mixed pile: 8 bodies of every primitive (sphere, capsule, box, cylinder, a convex mesh as a
     hull) dropped in a loose column onto a plane; exercises the analytic pairs and the generic
     convex routine. A benchmark scene of issue 3. -->
<mujoco model="mixed_pile">
  <option timestep="0.002" gravity="0 0 -9.81"/>
  <default><geom friction="0.6 0.005 0.0001" density="1000"/></default>
  <asset>
    <mesh name="gem" vertex="0.1 0 0  -0.1 0 0  0 0.1 0  0 -0.1 0  0 0 0.12  0 0 -0.12  0.07 0.07 0.05  -0.07 -0.07 -0.05"/>
  </asset>
  <worldbody>
    <geom name="floor" type="plane" size="5 5 0.1"/>
    <body name="sphere0" pos="0.05 0.03 0.15"><freejoint/><geom type="sphere" size="0.1"/></body>
    <body name="box0" pos="-0.09 -0.15 0.40" euler="0 0 34.5"><freejoint/><geom type="box" size="0.1 0.1 0.1"/></body>
    <body name="capsule0" pos="-0.04 -0.1 0.65" euler="0 80 4.4"><freejoint/><geom type="capsule" size="0.06 0.12"/></body>
    <body name="cylinder0" pos="0.18 0.06 0.90" euler="10 0 21.1"><freejoint/><geom type="cylinder" size="0.1 0.08"/></body>
    <body name="gem0" pos="-0.03 0.17 1.15" euler="20 10 80.8"><freejoint/><geom type="mesh" mesh="gem"/></body>
    <body name="sphere1" pos="0.12 -0.04 1.40"><freejoint/><geom type="sphere" size="0.08"/></body>
    <body name="box1" pos="0.07 -0.16 1.65" euler="0 0 50.0"><freejoint/><geom type="box" size="0.12 0.08 0.06"/></body>
    <body name="capsule1" pos="-0.09 0.12 1.90" euler="90 0 5.8"><freejoint/><geom type="capsule" size="0.05 0.15"/></body>
  </worldbody>
</mujoco>
