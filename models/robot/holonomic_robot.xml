<!-- Holonomic mobile robot with a force/torque-sensing wrist.

  base   : planar base on slide x, slide y and hinge yaw (motors on all three).
           Collision-free: an ideal omnidirectional base whose wheels neither slip nor resist
           (the paper's robots are pure force sources). None of its joints moves it
           vertically, so gravity does no work on it (no gravcomp needed: it would add exact
           zeros, and cost 0.1 ms a step at N=1000).
  wrist  : the body at the attachment point, on a passive slide z (so that the robot never
           carries the object's weight through the weld), carrying the site `attachment` with
           the force/torque sensors. The slide is on the wrist, not the base: the object's
           small vertical motions on its soft supports then move a 10 g wrist with 0.1 kg of
           armature (the inertia of a light vertical carriage), not the 3 kg base. The wrist
           is gravity-compensated. With the slide on the base, 1000 robots put 3000 kg into a 2 kg slab's vertical mode: it
           bounces, the floor's normal force swings between 0.27 and 2.4 Mg. Much less
           armature lets the attachment points jitter on a slab held by static friction.
           The composer gives the leader's slide its base's mass as armature: MuJoCo
           softens a weld by an inverse mass averaged over x, y and z, and a light
           carriage made the leader's weld give like one on 0.3 kg, whatever its base.
           The composer places the wrist at the object's perimeter and welds the site to a
           site on the object (weld site1/site2, see README).

  Sensors (all at the attachment site, the robot's own measurements):
    force, torque     the wrench the robot exerts on the object (site frame)
    contact_velocity  linear velocity of the attachment point (world frame)
    angular_velocity  angular velocity of the wrist (world frame)
    position          position of the attachment point (world frame)
    yaw               the base's heading (joint encoder)
    motor_x, _y, _yaw what the base's own motors apply (motor plus its velocity servo's
                      damping; world-frame force, torque about z): the robot's motor currents
    attachment_velocity, attachment_angular_velocity
                      the motion of the object where the robot holds it: the composer points
                      them at the object's side of the mount (the site `contactI` the
                      attachment is welded to), what a rigid mount's wrist would read. The
                      weld is a soft MuJoCo constraint (time constant 4 ms) whose stiffness
                      scales with the lighter body (m/tc^2, I/tc^2: 75 N m/rad for a 6 cm
                      robot), so the wrist's side moves with the base as the weld gives. A
                      follower pushing along that motion feeds its base's ringing (measured:
                      at N = 1000 every follower's reading flipped +-42 mm/s each step at
                      rest, its push +-share); the followers' laws read the object's side.
                      The leader's stiff speed loop stays on its wrist's readings (collocated
                      with its motors: on the object's side it tore a 100-robot team apart at
                      the square's first stop).

  Actuators: the motors x, y, yaw (force and torque commands), then a damper on each of the
  same joints. The controller keeps what they apply together within the motor's limits
  (robots.max_force, robots.max_torque; coop_manip.team.Team): a clamp in MuJoCo
  (actuatorfrcrange) would cut the dampers' force but not the implicit integrator's account
  of it, and a saturated yaw servo was measured to tear a 100-robot team apart (force = -ctrl * joint velocity, ctrl >= 0 the damping the controller asks
  of the motor's velocity servo). A motor driver closes its velocity loop far faster than
  the controller's 500 Hz; MuJoCo's implicitfast integrator treats the dampers implicitly,
  which models that fast loop: any damping is stable, where the same damping computed by the
  controller from the last reading makes a light base chatter against its weld.
-->
<mujoco model="holonomic_robot">
  <compiler angle="radian" autolimits="true"/>

  <default>
    <default class="robot">
      <joint damping="0" armature="0"/>
      <geom contype="0" conaffinity="0" group="1"/>
      <motor ctrllimited="false"/>
    </default>
  </default>

  <worldbody>
    <body name="base" childclass="robot">
      <joint name="x" type="slide" axis="1 0 0"/>
      <joint name="y" type="slide" axis="0 1 0"/>
      <joint name="yaw" type="hinge" axis="0 0 1"/>
      <geom name="chassis" type="cylinder" size="0.1 0.04" mass="3" rgba="0.2 0.45 0.8 1"/>
      <body name="wrist" gravcomp="1">
        <joint name="z" type="slide" axis="0 0 1" armature="0.1"/>
        <geom name="wrist" type="sphere" size="0.015" mass="0.01" rgba="0.9 0.9 0.9 1"/>
        <site name="attachment" size="0.01"/>
      </body>
    </body>
  </worldbody>

  <actuator>
    <motor name="x" class="robot" joint="x"/>
    <motor name="y" class="robot" joint="y"/>
    <motor name="yaw" class="robot" joint="yaw"/>
    <damper name="damp_x" class="robot" joint="x" kv="1" ctrlrange="0 1e9"/>
    <damper name="damp_y" class="robot" joint="y" kv="1" ctrlrange="0 1e9"/>
    <damper name="damp_yaw" class="robot" joint="yaw" kv="1" ctrlrange="0 1e9"/>
  </actuator>

  <sensor>
    <force name="force" site="attachment"/>
    <torque name="torque" site="attachment"/>
    <framelinvel name="contact_velocity" objtype="site" objname="attachment"/>
    <frameangvel name="angular_velocity" objtype="site" objname="attachment"/>
    <framepos name="position" objtype="site" objname="attachment"/>
    <jointpos name="yaw" joint="yaw"/>
    <jointactuatorfrc name="motor_x" joint="x"/>
    <jointactuatorfrc name="motor_y" joint="y"/>
    <jointactuatorfrc name="motor_yaw" joint="yaw"/>
    <framelinvel name="attachment_velocity" objtype="site" objname="attachment"/>
    <frameangvel name="attachment_angular_velocity" objtype="site" objname="attachment"/>
  </sensor>
</mujoco>
