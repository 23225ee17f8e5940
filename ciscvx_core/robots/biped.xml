<!-- Planar five-link biped for ciscvx_ros.

  Links (MuJoCo bodies): torso (root, 12 kg, 0.6 m), thigh_left / thigh_right (3 kg, 0.45 m) and
  shin_left / shin_right (1.5 kg, 0.45 m). Hips at the bottom of the torso, knees at the bottom of
  the thighs, four actuated hinges. The legs sit at y = +-0.1 for display only: the dynamics are
  planar (x-z plane), so the y offsets do not enter them. Contact points are the sites
  "foot_left" / "foot_right" at the shin capsule tips (capsule end plus radius).

  MuJoCo's contact: only the foot spheres "foot_left_sphere" / "foot_right_sphere" (radius 5 mm,
  centred 5 mm above the site along the shin, massless) of the shins touch the ground, so MuJoCo's
  contact is at the plan's point feet (the shin capsules are drawn but do not collide; see
  monopod.xml). gap = 2 mm: inactive contacts reported within 2 mm of the ground; solimp
  "0.99 0.999 0.001" with priority 1, as measured on the monopod (monopod.xml).

  Joints (qpos order): rootx, rootz, rooty, hip_left, knee_left, hip_right, knee_right.
  A positive knee angle moves the foot backwards (-x), like a human knee.
-->
<mujoco model="biped">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" gravity="0 0 -9.81"/>
  <default>
    <joint armature="0.02" damping="1.0" limited="true"/>
    <geom contype="1" conaffinity="0" condim="3" friction="1 0.1 0.1" rgba="0.7 0.5 0.3 1"/>
    <motor ctrllimited="true" ctrlrange="-1 1"/>
  </default>
  <worldbody>
    <light directional="true" pos="0 0 3" dir="0 0 -1"/>
    <geom name="floor" type="plane" size="40 40 0.1" contype="1" conaffinity="1"
          rgba="0.8 0.9 0.8 1"/>
    <body name="torso" pos="0 0 1.2">
      <joint name="rootx" type="slide" axis="1 0 0" limited="false" armature="0" damping="0"
             stiffness="0"/>
      <joint name="rootz" type="slide" axis="0 0 1" limited="false" armature="0" damping="0"
             stiffness="0"/>
      <joint name="rooty" type="hinge" axis="0 1 0" limited="false" armature="0" damping="0"
             stiffness="0"/>
      <geom name="torso" type="capsule" fromto="0 0 0 0 0 0.6" size="0.08" mass="12"/>
      <body name="thigh_left" pos="0 0.1 0">
        <joint name="hip_left" type="hinge" axis="0 1 0" range="-1.6 1.2"/>
        <geom name="thigh_left" type="capsule" fromto="0 0 0 0 0 -0.45" size="0.05" mass="3"/>
        <body name="shin_left" pos="0 0 -0.45">
          <joint name="knee_left" type="hinge" axis="0 1 0" range="0 2.4"/>
          <geom name="shin_left" type="capsule" fromto="0 0 0 0 0 -0.45" size="0.035"
                mass="1.5" rgba="0.9 0.6 0.6 1" contype="0" conaffinity="0"/>
          <geom name="foot_left_sphere" type="sphere" pos="0 0 -0.48" size="0.005" mass="0"
                gap="0.002" priority="1" solimp="0.99 0.999 0.001 0.5 2"
                rgba="0.3 0.3 0.3 1"/>
          <site name="foot_left" pos="0 0 -0.485" size="0.01"/>
        </body>
      </body>
      <body name="thigh_right" pos="0 -0.1 0">
        <joint name="hip_right" type="hinge" axis="0 1 0" range="-1.6 1.2"/>
        <geom name="thigh_right" type="capsule" fromto="0 0 0 0 0 -0.45" size="0.05" mass="3"/>
        <body name="shin_right" pos="0 0 -0.45">
          <joint name="knee_right" type="hinge" axis="0 1 0" range="0 2.4"/>
          <geom name="shin_right" type="capsule" fromto="0 0 0 0 0 -0.45" size="0.035"
                mass="1.5" rgba="0.9 0.6 0.6 1" contype="0" conaffinity="0"/>
          <geom name="foot_right_sphere" type="sphere" pos="0 0 -0.48" size="0.005" mass="0"
                gap="0.002" priority="1" solimp="0.99 0.999 0.001 0.5 2"
                rgba="0.3 0.3 0.3 1"/>
          <site name="foot_right" pos="0 0 -0.485" size="0.01"/>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="hip_left" joint="hip_left" gear="150"/>
    <motor name="knee_left" joint="knee_left" gear="150"/>
    <motor name="hip_right" joint="hip_right" gear="150"/>
    <motor name="knee_right" joint="knee_right" gear="150"/>
  </actuator>
  <keyframe>
    <!-- standing pose: hips and knees slightly flexed, shins vertical; the builder shifts rootz
         so that the lowest foot is on z = 0 -->
    <key name="stand" qpos="0 0 0 -0.2 0.2 -0.2 0.2"/>
  </keyframe>
</mujoco>
