<!-- A light slab dragged on the floor (CB-ANTS). Its only resistance is the floor's kinetic
  friction mu_k*M*g, carried by small spherical skids under the slab (spheres give a
  steady contact set where a box face would chatter between 0 and 4 contacts). The 8 skids sit
  in 8 equal-area cells, at the mean distance from the centre of a uniform contact (0.3119 m),
  as shapes.support_points lays them out. The slab's
  `priority` makes its friction, not the floor's, the one used for the contact pair.
  The planar object has slides x, y, z and a hinge yaw: the z slide lets the floor carry the
  full weight M*g, so the normal force is the weight, not a penetration artefact.
  Default: 1.0 m x 0.6 m x 0.04 m, 2 kg, mu_k = 0.59. The composer rewrites sizes, mass,
  inertia and friction from the scenario. -->
<mujoco model="slab_floor">
  <default>
    <default class="object">
      <joint damping="0" armature="0"/>
      <geom contype="0" conaffinity="0" group="0" rgba="0.85 0.6 0.3 1"/>
      <default class="skid">
        <geom type="sphere" size="0.01" contype="1" conaffinity="1" condim="3" priority="1"
              friction="0.59 0 0" solimp="0 0.95 0.01" mass="0" group="3" rgba="0.3 0.3 0.3 1"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="object" pos="0 0 0.03" childclass="object">
      <joint name="x" type="slide" axis="1 0 0"/>
      <joint name="y" type="slide" axis="0 1 0"/>
      <joint name="z" type="slide" axis="0 0 1"/>
      <joint name="yaw" type="hinge" axis="0 0 1"/>
      <inertial pos="0 0 0" mass="2" diaginertia="0.0603 0.1669 0.2267"/>
      <geom name="slab" type="box" size="0.5 0.3 0.02" mass="0"/>
      <geom name="skid0" class="skid" pos="-0.3904 -0.1562 -0.02"/>
      <geom name="skid1" class="skid" pos="-0.1301 -0.1562 -0.02"/>
      <geom name="skid2" class="skid" pos="-0.3904 0.1562 -0.02"/>
      <geom name="skid3" class="skid" pos="-0.1301 0.1562 -0.02"/>
      <geom name="skid4" class="skid" pos="0.1301 -0.1562 -0.02"/>
      <geom name="skid5" class="skid" pos="0.3904 -0.1562 -0.02"/>
      <geom name="skid6" class="skid" pos="0.1301 0.1562 -0.02"/>
      <geom name="skid7" class="skid" pos="0.3904 0.1562 -0.02"/>
      <site name="center" size="0.01"/>
    </body>
  </worldbody>
</mujoco>
