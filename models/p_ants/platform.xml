<!-- A heavy slab on a rolling platform (P-ANTS). The slab rides on ball-transfer casters: each
  caster is a ball in a damped ball-joint socket that rolls on the floor without slipping
  (floor friction 1). A ball of radius r rolling at speed v spins at v/r, so a socket damping b
  resists with b*v/r^2: n casters give the paper's viscous resistance mu_v*v with
  mu_v = n*b/r^2. The composer sets b = mu_v*r^2/n from the scenario and places the four
  casters at (+-sqrt<x^2>, +-sqrt<y^2>) so that the resisting torque is Proposition 1's
  (mu_v/M)*J*omega. Default: 1.0 m x 0.6 m x 0.04 m, 50 kg, mu_v = 20 N s/m. -->
<mujoco model="slab_platform">
  <default>
    <default class="object">
      <joint damping="0" armature="0"/>
      <geom contype="0" conaffinity="0" group="0" rgba="0.55 0.35 0.2 1"/>
      <default class="caster">
        <joint type="ball" damping="0.002"/>
        <geom type="sphere" size="0.02" contype="1" conaffinity="1" condim="3" priority="1"
              friction="1 0 0" mass="0.05" group="3" rgba="0.7 0.7 0.75 1"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="object" pos="0 0 0.06" childclass="object">
      <joint name="x" type="slide" axis="1 0 0"/>
      <joint name="y" type="slide" axis="0 1 0"/>
      <joint name="z" type="slide" axis="0 0 1"/>
      <joint name="yaw" type="hinge" axis="0 0 1"/>
      <inertial pos="0 0 0" mass="50" diaginertia="1.507 4.173 5.667"/>
      <geom name="slab" type="box" size="0.5 0.3 0.02" mass="0"/>
      <body name="caster0" pos="0.2887 0.1732 -0.04" childclass="caster">
        <joint name="caster0"/><geom name="caster0"/>
      </body>
      <body name="caster1" pos="-0.2887 0.1732 -0.04" childclass="caster">
        <joint name="caster1"/><geom name="caster1"/>
      </body>
      <body name="caster2" pos="-0.2887 -0.1732 -0.04" childclass="caster">
        <joint name="caster2"/><geom name="caster2"/>
      </body>
      <body name="caster3" pos="0.2887 -0.1732 -0.04" childclass="caster">
        <joint name="caster3"/><geom name="caster3"/>
      </body>
      <site name="center" size="0.01"/>
    </body>
  </worldbody>
</mujoco>
