<!-- Planar two-link monopod for ciscvx_ros.

  Links (MuJoCo bodies): upper_leg (root, 5 kg, 0.5 m) and lower_leg (1.5 kg, 0.5 m) joined by an
  actuated knee hinge. The root moves in the x-z plane through rootx/rootz (slide) and rooty
  (hinge), like Gymnasium's HalfCheetah. The contact point is the site "foot" at the tip of the
  lower leg's capsule (capsule end plus its radius), so the site lies on the floor when the leg
  stands vertically on it.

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
              rgba="0.9 0.6 0.6 1"/>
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
