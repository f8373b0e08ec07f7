<!-- Cart-pole: a cart on a limited slider along x, a pole on a hinge about y (unactuated). -->
<mujoco model="cartpole">
  <option timestep="0.002" gravity="0 0 -9.81"/>
  <default><geom contype="0" conaffinity="0" density="1000"/></default>
  <worldbody>
    <body name="cart" pos="0 0 1">
      <joint name="slider" type="slide" axis="1 0 0" range="-1 1" damping="0.05"/>
      <geom type="box" size="0.1 0.05 0.05"/>
      <body name="pole" pos="0 0 0" euler="0 10 0">
        <joint name="hinge" type="hinge" axis="0 1 0"/>
        <geom type="capsule" fromto="0 0 0 0 0 0.6" size="0.02"/>
      </body>
    </body>
  </worldbody>
</mujoco>
