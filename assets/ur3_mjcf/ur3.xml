<!--
  Universal Robots UR3 (CB3), primitives only, for percussion_gym.

  Kinematics
    The body chain reproduces the UR3 DH model exactly (standard DH,
    T_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i);
    d1 0.1519, a2 -0.24365, a3 -0.21325, d4 0.11235, d5 0.08535, d6 0.0819 m,
    alpha = [pi/2, 0, 0, pi/2, -pi/2, 0]).
    * The world frame of this file (the "base" body) IS DH frame 0, the frame the UR
      controller calls "base": z up along the base joint axis, and at the zero pose the
      arm stretches along -x.
    * MuJoCo joint angle q_i == DH theta_i, same sign, same zero (no offsets).
    * Site "flange" on wrist_3_link == DH frame 6 (z out of the tool flange).
    The chain is the one in DESIGN.md plus one rotation it leaves out: the shoulder
    body is turned 180 deg about z (quat="0 0 0 1"). Without it every pose is mirrored
    (x, y -> -x, -y) and the FK disagrees with DH by up to ~1 m.
    The lateral offsets 0.1198 - 0.0925 + 0.08505 add up to d4 = 0.11235.

  Dynamics
    Masses (kg): base 2.0 (fixed), shoulder 2.0, upper arm 3.42, forearm 1.26,
    wrist 1 0.8, wrist 2 0.8, wrist 3 0.35 (UR's published UR3 values). Centres of
    mass: UR's DH-frame table for the UR3 as we have it (m, in DH frame i: link 1
    [0, -0.02, 0], 2 [0.13, 0, 0.1157], 3 [0.05, 0, 0.0238], 4 [0, 0, 0.01],
    5 [0, 0, 0.01], 6 [0, 0, -0.02]), expressed in these body frames.
    Inertias: solid cylinders of the link's rough size about the centre of mass
    (plausible, not identified). Each link carries the motor of the next joint (the
    usual serial-arm split), so e.g. wrist_1_link's mass sits at the wrist 2 axis.
    Joint ranges +-2 pi. Torque limits (N m) 56 / 56 / 28 / 12 / 12 / 12 as
    actuatorfrcrange: they clamp the SUM of everything the actuators put on a joint,
    gravity compensation included (actuatorgravcomp). Speed limits (not enforceable
    as a joint property in MuJoCo): pi rad/s for base, shoulder, elbow, 2 pi rad/s for
    the wrists; the velocity actuators' ctrlrange is set to them, so a reference
    velocity beyond the limit is clipped. Acceleration limits are not published.

  Actuation (timed joint reference tracking, like servoj)
    ctrl[0:6]  = q_ref   (position actuators,  tau += kp (q_ref - q))
    ctrl[6:12] = qd_ref  (velocity actuators,  tau += kv (qd_ref - qd))
    so tau = kp e + kv de/dt: a PD on the tracking error with the reference velocity
    fed forward, plus exact gravity compensation (gravcomp="1" on every moving body,
    routed through the actuators by actuatorgravcomp="true"). Send qd_ref = 0 and you
    get a plain position servo that lags by about kv/kp seconds.
    Gains (N m/rad, N m s/rad):   kp     kv
      size2 (base, shoulder)      4000   120
      size1 (elbow)               3000    60
      size0 (wrists 1-3)           800    12
    (class names after UR's joint sizes: the UR3 has size 2 base/shoulder, size 1
    elbow, size 0 wrist joints). Over the workspace the loops are 11-32 Hz and
    critically to over-damped (zeta 1.0-1.7, no overshoot). Measured
    (tests/test_ur3_model.py, all joints sinusoidal at 0.8 x speed limit, 0.45 Hz,
    |qdd| <= 14 rad/s^2): 0.84 mrad RMS / 2.4 mrad max with the feedforward, 51 mrad
    RMS without it (qd_ref = 0); a static pose holds to < 1e-12 rad.
    Armature (reflected rotor inertia, kg m^2) 0.05 / 0.04 / 0.02, joint damping
    (N m s/rad) 0.5 / 0.4 / 0.1 (plausible; they are not compensated).
    Timestep 0.5 ms (the caxixi seeds need 0.25-0.5 ms), integrator implicitfast (the
    velocity gains are integrated implicitly).

  Attachment
    Body "tool" (child of wrist_3_link, frame == flange) with site "tool" is the
    placeholder where an instrument is attached (mjSpec attach to site "flange" or add
    children to body "tool"). Give attached payloads gravcomp="1" if the controller is
    meant to know the payload, as on the real robot.

  Written for percussion_gym in the style of mujoco_menagerie's UR models (default
  classes, visual / collision split), from the DH and mass tables; no meshes.
-->
<mujoco model="ur3">
  <compiler angle="radian" autolimits="true"/>

  <option timestep="0.0005" integrator="implicitfast"/>

  <default>
    <default class="ur3">
      <material specular="0.5" shininess="0.25"/>
      <joint axis="0 1 0" range="-6.283185307179586 6.283185307179586" actuatorgravcomp="true"/>
      <position ctrlrange="-6.283185307179586 6.283185307179586"/>
      <site size="0.005" group="4" rgba="1 0.3 0.3 1"/>
      <default class="size2">
        <joint armature="0.05" damping="0.5" actuatorfrcrange="-56 56"/>
        <position kp="4000"/>
        <default class="size2_velocity">
          <velocity kv="120" ctrlrange="-3.141592653589793 3.141592653589793"/>
        </default>
      </default>
      <default class="size1">
        <joint armature="0.04" damping="0.4" actuatorfrcrange="-28 28"/>
        <position kp="3000"/>
        <default class="size1_velocity">
          <velocity kv="60" ctrlrange="-3.141592653589793 3.141592653589793"/>
        </default>
      </default>
      <default class="size0">
        <joint armature="0.02" damping="0.1" actuatorfrcrange="-12 12"/>
        <position kp="800"/>
        <default class="size0_velocity">
          <velocity kv="12" ctrlrange="-6.283185307179586 6.283185307179586"/>
        </default>
      </default>
      <default class="visual">
        <geom type="cylinder" contype="0" conaffinity="0" group="2" density="0"/>
      </default>
      <default class="collision">
        <geom type="capsule" group="3" density="0"/>
      </default>
    </default>
  </default>

  <asset>
    <material class="ur3" name="black" rgba="0.033 0.033 0.033 1"/>
    <material class="ur3" name="jointgray" rgba="0.278 0.278 0.278 1"/>
    <material class="ur3" name="linkgray" rgba="0.82 0.82 0.82 1"/>
    <material class="ur3" name="urblue" rgba="0.49 0.678 0.8 1"/>
  </asset>

  <worldbody>
    <!-- base == DH frame 0 == the percussionist's shoulder frame after retargeting -->
    <body name="base" childclass="ur3">
      <inertial pos="0 0 0.043" mass="2.0" diaginertia="0.00328 0.00328 0.0041"/>
      <geom name="base_visual" class="visual" size="0.064 0.043" pos="0 0 0.043" material="jointgray"/>
      <geom name="base_ring" class="visual" size="0.066 0.004" pos="0 0 0.079" material="urblue"/>
      <geom name="base_collision" class="collision" type="cylinder" size="0.064 0.043" pos="0 0 0.043"/>

      <!-- quat="0 0 0 1": 180 deg about z, the rotation DESIGN.md's chain leaves out -->
      <body name="shoulder_link" pos="0 0 0.1519" quat="0 0 0 1" gravcomp="1">
        <inertial pos="0 0 -0.02" mass="2.0" diaginertia="0.00303 0.00303 0.00203"/>
        <joint name="shoulder_pan_joint" class="size2" axis="0 0 1"/>
        <geom class="visual" size="0.045 0.033" pos="0 0 -0.033" material="linkgray"/>
        <geom class="visual" size="0.045 0.065" pos="0 0.02 0" quat="1 -1 0 0" material="jointgray"/>
        <geom class="visual" size="0.046 0.004" pos="0 0.081 0" quat="1 -1 0 0" material="urblue"/>
        <geom name="shoulder_collision" class="collision" type="cylinder" size="0.045 0.065" pos="0 0.02 0"
          quat="1 -1 0 0"/>
        <geom name="shoulder_pan_collision" class="collision" type="cylinder" size="0.045 0.025" pos="0 0 -0.04"/>

        <body name="upper_arm_link" pos="0 0.1198 0" quat="1 0 1 0" gravcomp="1">
          <inertial pos="0 -0.0041 0.11365" mass="3.42" diaginertia="0.0270 0.0270 0.00274"/>
          <joint name="shoulder_lift_joint" class="size2"/>
          <geom class="visual" size="0.045 0.035" quat="1 -1 0 0" material="jointgray"/>
          <geom class="visual" size="0.032 0.1" pos="0 0 0.12" material="linkgray"/>
          <geom class="visual" size="0.038 0.045" pos="0 -0.015 0.24365" quat="1 -1 0 0" material="jointgray"/>
          <geom class="visual" size="0.039 0.004" pos="0 0.03 0.24365" quat="1 -1 0 0" material="urblue"/>
          <geom name="upper_arm_collision" class="collision" size="0.032" fromto="0 0 0.05 0 0 0.2"/>
          <geom name="shoulder_lift_collision" class="collision" type="cylinder" size="0.045 0.035"
            quat="1 -1 0 0"/>
          <geom name="elbow_collision" class="collision" type="cylinder" size="0.038 0.045"
            pos="0 -0.015 0.24365" quat="1 -1 0 0"/>

          <body name="forearm_link" pos="0 -0.0925 0.24365" gravcomp="1">
            <inertial pos="0 -0.0035 0.16325" mass="1.26" diaginertia="0.00685 0.00685 0.00057"/>
            <joint name="elbow_joint" class="size1"/>
            <geom class="visual" size="0.038 0.0325" pos="0 -0.0025 0" quat="1 -1 0 0" material="jointgray"/>
            <geom class="visual" size="0.025 0.09" pos="0 0 0.1" material="linkgray"/>
            <geom class="visual" size="0.032 0.0325" pos="0 0.0025 0.21325" quat="1 -1 0 0" material="jointgray"/>
            <geom class="visual" size="0.033 0.004" pos="0 -0.034 0.21325" quat="1 -1 0 0" material="urblue"/>
            <geom name="forearm_collision" class="collision" size="0.025" fromto="0 0 0.04 0 0 0.18"/>
            <geom name="wrist_1_collision" class="collision" type="cylinder" size="0.032 0.0325"
              pos="0 0.0025 0.21325" quat="1 -1 0 0"/>

            <body name="wrist_1_link" pos="0 0 0.21325" quat="1 0 1 0" gravcomp="1">
              <inertial pos="0 0.08505 0.01" mass="0.8" diaginertia="0.000745 0.000745 0.00041"/>
              <joint name="wrist_1_joint" class="size0"/>
              <geom class="visual" size="0.03 0.025" pos="0 0.055 0" quat="1 -1 0 0" material="linkgray"/>
              <geom class="visual" size="0.032 0.035" pos="0 0.08505 0" material="jointgray"/>
              <geom class="visual" size="0.033 0.004" pos="0 0.08505 -0.035" material="urblue"/>
              <geom name="wrist_2_collision" class="collision" type="cylinder" size="0.032 0.035"
                pos="0 0.08505 0"/>

              <body name="wrist_2_link" pos="0 0.08505 0" gravcomp="1">
                <inertial pos="0 0.01 0.08535" mass="0.8" diaginertia="0.000745 0.00041 0.000745"/>
                <joint name="wrist_2_joint" class="size0" axis="0 0 1"/>
                <geom class="visual" size="0.03 0.0125" pos="0 0 0.0475" material="linkgray"/>
                <geom class="visual" size="0.032 0.035" pos="0 0 0.08535" quat="1 -1 0 0" material="jointgray"/>
                <geom class="visual" size="0.033 0.004" pos="0 -0.035 0.08535" quat="1 -1 0 0" material="urblue"/>
                <geom name="wrist_3_collision" class="collision" type="cylinder" size="0.032 0.035"
                  pos="0 0 0.08535" quat="1 -1 0 0"/>

                <body name="wrist_3_link" pos="0 0 0.08535" gravcomp="1">
                  <inertial pos="0 0.0619 0" mass="0.35" diaginertia="0.000136 0.000179 0.000136"/>
                  <joint name="wrist_3_joint" class="size0"/>
                  <geom class="visual" size="0.0315 0.02345" pos="0 0.05845 0" quat="1 -1 0 0" material="linkgray"/>
                  <geom class="visual" size="0.02 0.001" pos="0 0.0809 0" quat="1 -1 0 0" material="black"/>
                  <geom name="flange_collision" class="collision" type="cylinder" size="0.0315 0.02345"
                    pos="0 0.05845 0" quat="1 -1 0 0"/>
                  <!-- DH frame 6: origin on the flange face, z out of the flange -->
                  <site name="flange" pos="0 0.0819 0" quat="1 -1 0 0"/>
                  <!-- attachment point for the instrument (frame == flange until a tool offset is set) -->
                  <body name="tool" pos="0 0.0819 0" quat="1 -1 0 0">
                    <site name="tool" rgba="0.3 1 0.3 1"/>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <!-- ctrl[0:6]: joint position reference q_ref (rad) -->
    <position class="size2" name="shoulder_pan_position" joint="shoulder_pan_joint"/>
    <position class="size2" name="shoulder_lift_position" joint="shoulder_lift_joint"/>
    <position class="size1" name="elbow_position" joint="elbow_joint"/>
    <position class="size0" name="wrist_1_position" joint="wrist_1_joint"/>
    <position class="size0" name="wrist_2_position" joint="wrist_2_joint"/>
    <position class="size0" name="wrist_3_position" joint="wrist_3_joint"/>
    <!-- ctrl[6:12]: joint velocity reference qd_ref (rad/s), fed forward -->
    <velocity class="size2_velocity" name="shoulder_pan_velocity" joint="shoulder_pan_joint"/>
    <velocity class="size2_velocity" name="shoulder_lift_velocity" joint="shoulder_lift_joint"/>
    <velocity class="size1_velocity" name="elbow_velocity" joint="elbow_joint"/>
    <velocity class="size0_velocity" name="wrist_1_velocity" joint="wrist_1_joint"/>
    <velocity class="size0_velocity" name="wrist_2_velocity" joint="wrist_2_joint"/>
    <velocity class="size0_velocity" name="wrist_3_velocity" joint="wrist_3_joint"/>
  </actuator>

  <sensor>
    <!-- total actuator torque per joint after the actuatorfrcrange clamp (N m) -->
    <jointactuatorfrc name="shoulder_pan_torque" joint="shoulder_pan_joint"/>
    <jointactuatorfrc name="shoulder_lift_torque" joint="shoulder_lift_joint"/>
    <jointactuatorfrc name="elbow_torque" joint="elbow_joint"/>
    <jointactuatorfrc name="wrist_1_torque" joint="wrist_1_joint"/>
    <jointactuatorfrc name="wrist_2_torque" joint="wrist_2_joint"/>
    <jointactuatorfrc name="wrist_3_torque" joint="wrist_3_joint"/>
    <!-- number of contacts that involve any robot link -->
    <contact name="robot_contacts" subtree1="base" data="found" reduce="none"/>
  </sensor>

  <keyframe>
    <!-- elbow up, flange 0.30 m out along +x (the performer's front), pointing down -->
    <key name="home" qpos="3.141592653589793 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 -1.5707963267948966 0"
      ctrl="3.141592653589793 -1.5707963267948966 1.5707963267948966 -1.5707963267948966 -1.5707963267948966 0 0 0 0 0 0 0"/>
  </keyframe>
</mujoco>
