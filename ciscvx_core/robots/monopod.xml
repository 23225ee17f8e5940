<!-- Planar two-link monopod for ciscvx_ros.

  Links (MuJoCo bodies): upper_leg (root, 5 kg, 0.5 m) and lower_leg (1.5 kg, 0.5 m) joined by an
  actuated knee hinge. The root moves in the x-z plane through rootx/rootz (slide) and rooty
  (hinge), like Gymnasium's HalfCheetah. The contact point is the site "foot" at the tip of the
  lower leg's capsule (capsule end plus its radius), so the site lies on the floor when the leg
  stands vertically on it.

  MuJoCo's contact: only the foot sphere "foot_sphere" (radius 5 mm, centred 5 mm above the site
  along the leg, massless) of the lower leg touches the ground, so MuJoCo's contact is at the
  plan's point foot: its lowest point is the site when the leg is vertical and within
  r (1 - cos tilt) = 0.6 mm of it at a tilt of 0.5 rad (the capsule's end of radius 30 mm was up
  to 3.7 mm below it). The capsule is drawn but does not collide. gap = 2 mm (margin 0) makes
  MuJoCo report (inactive) contacts within 2 mm of the ground, which the tracking controller's
  derivatives use to find contact onsets; the contact force is as with no gap. Contact
  parameters, chosen by tracking the monopod_reduced plan with the mpc controller (docs/tracking.md):
  solimp "0.99 0.999 0.001" (priority 1, so the foot's parameters are the contact's) halved the
  final root error against MuJoCo's default 0.9 0.95; a stiffer solref (0.01) made it worse and
  impratio 10 (with or without elliptic cones) changed little, so solref stays the default.

  Joints (qpos order): rootx, rootz, rooty, knee.  Actuator: knee motor, gear 100, ctrl [-1, 1].
-->
<mujoco model="monopod">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" gravity="0 0 -9.81"/>
  <default>
    <joint armature="0.01" damping="0.5" limited="true"/>
    <geom contype="1" conaffinity="0" condim="3" friction="1 0.1 0.1" rgba="0.7 0.5 0.3 1"/>
    <motor ctrllimited="true" ctrlrange="-1 1"/>
  </default>
  <worldbody>
    <light directional="true" pos="0 0 3" dir="0 0 -1"/>
    <geom name="floor" type="plane" size="40 40 0.1" contype="1" conaffinity="1"
          rgba="0.8 0.9 0.8 1"/>
    <body name="upper_leg" pos="0 0 0.85">
      <joint name="rootx" type="slide" axis="1 0 0" limited="false" armature="0" damping="0"
             stiffness="0"/>
      <joint name="rootz" type="slide" axis="0 0 1" limited="false" armature="0" damping="0"
             stiffness="0"/>
      <joint name="rooty" type="hinge" axis="0 1 0" limited="false" armature="0" damping="0"
             stiffness="0"/>
      <geom name="upper_leg" type="capsule" fromto="0 0 0.25 0 0 -0.25" size="0.05" mass="5"/>
      <body name="lower_leg" pos="0 0 -0.25">
        <joint name="knee" type="hinge" axis="0 1 0" range="-2.5 2.5"/>
        <geom name="lower_leg" type="capsule" fromto="0 0 0 0 0 -0.5" size="0.03" mass="1.5"
              rgba="0.9 0.6 0.6 1" contype="0" conaffinity="0"/>
        <geom name="foot_sphere" type="sphere" pos="0 0 -0.525" size="0.005" mass="0"
              gap="0.002" priority="1" solimp="0.99 0.999 0.001 0.5 2"
              rgba="0.3 0.3 0.3 1"/>
        <site name="foot" pos="0 0 -0.53" size="0.01"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="knee" joint="knee" gear="100"/>
  </actuator>
  <keyframe>
    <!-- standing pose: slightly bent knee; the builder shifts rootz so the foot is on z = 0 -->
    <key name="stand" qpos="0 0 0.15 -0.3"/>
  </keyframe>
</mujoco>
