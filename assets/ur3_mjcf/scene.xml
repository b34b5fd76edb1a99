<!--
  UR3 scene for percussion_gym: the arm of ur3.xml on a pedestal, a floor, lights and
  a camera "front".

  Frames
    The world frame is the robot base frame (DH frame 0): z up, the base joint axis
    through the origin. The percussionist's shoulder frame (x forward, y left, z up)
    maps INTO this frame: percussion_gym.robot.retarget.Placement puts the shoulder at
    shoulder_in_base_m (default 0 0 0.35 m, turned by yaw_rad about z), so the space
    "in front of" the performer is +x of this frame. The motion happens there, and the
    camera "front" looks at it from the front-right.

  Instrument
    Deliberately absent (the caxixi comes with its own file). Attach it to body "tool"
    (child of wrist_3_link, frame == site "flange" == DH frame 6, z out of the flange),
    e.g. with mjSpec: spec.attach(caxixi_spec, prefix="caxixi_", site=spec.site("flange")),
    or by adding children to body "tool". Attached bodies cannot carry free joints
    (MuJoCo allows those only on world children), so free seeds belong in the world
    body. The seeds want a timestep of 0.25-0.5 ms (ur3.xml sets 0.5 ms).
-->
<mujoco model="ur3 scene">
  <include file="ur3.xml"/>

  <statistic center="0.15 0 0.15" extent="0.8"/>

  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <rgba haze="0.15 0.25 0.35 1"/>
    <global azimuth="150" elevation="-20" offwidth="1280" offheight="960"/>
  </visual>

  <asset>
    <texture type="skybox" builtin="gradient" rgb1="0.3 0.5 0.7" rgb2="0 0 0" width="512" height="3072"/>
    <texture type="2d" name="groundplane" builtin="checker" mark="edge" rgb1="0.2 0.3 0.4" rgb2="0.1 0.2 0.3"
      markrgb="0.8 0.8 0.8" width="300" height="300"/>
    <material name="groundplane" texture="groundplane" texuniform="true" texrepeat="5 5" reflectance="0.2"/>
    <material name="pedestal" rgba="0.25 0.25 0.27 1"/>
  </asset>

  <worldbody>
    <light name="key" pos="0.6 -0.8 2.2" dir="-0.25 0.35 -1" directional="true"/>
    <light name="fill" pos="-1 1 1.5" dir="0.5 -0.5 -0.6" diffuse="0.3 0.3 0.3" specular="0 0 0" castshadow="false"/>
    <!-- the floor is 0.75 m below the robot base, which stands on a pedestal, so the arm
         can reach below its own base like a performer's hand below the shoulder -->
    <geom name="floor" pos="0 0 -0.75" size="0 0 0.05" type="plane" material="groundplane"/>
    <geom name="pedestal" type="cylinder" size="0.075 0.375" pos="0 0 -0.375" material="pedestal"/>
    <!-- frames the arm and the workspace in front of it (+x), seen from the front-right -->
    <camera name="front" pos="1.1 -0.75 0.7" xyaxes="0.6078 0.7941 0 -0.2982 0.2282 0.9268" fovy="55"/>
  </worldbody>
</mujoco>
