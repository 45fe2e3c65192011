<!--
  simglove virtual hand: a right hand finger-walking on a desk (Lam, Zou & Komura 2004, Fig. 3 and 8).

  Frames and units (docs/glossary.md): SI units, Z up. The world is the *desk frame*: the desk top is
  the plane z = 0, +X is "forward" (the direction the hand walks at heading 0), +Y is to the user's
  left. simglove/hand/sensors.py maps desk coordinates into the glove's take frame with a fixed
  desk->tower transform.

  Palm frame (body "palm"): origin at the wrist joint centre, +x distal along the middle metacarpal,
  +y toward the thumb (for a right hand held palm-down the thumb is on the left), +z dorsal (back of
  the hand). The palm is a free body held by a stiff weld to the mocap body "wrist_target", which the
  performer moves: the arm carries the wrist, the fingers only touch the desk. Because the palm is a
  real dynamic body (not the mocap body itself) a planted fingertip's contact sees the palm's true
  velocity, so desk friction really holds the tip while the wrist passes over it.

  Dimensions (adult hand, rounded; Buryanov & Kotiuk 2010 "Proportions of hand segments", Int. J.
  Morphol. 28(3); Alexander & Viktor 2010 for palm length/breadth):
    palm length (wrist centre to middle MCP) 95 mm, breadth at the MCPs ~ 84 mm, thickness ~ 26 mm.
    phalanges (proximal / middle / distal, mm):  index 40 / 25 / 20,  middle 44 / 28 / 21 (slightly
    longer), ring 41 / 26 / 20, little 32 / 19 / 18, thumb metacarpal 42, proximal 31, distal 24.
    fingertip pad modelled as a sphere of radius 7.5 mm at the end of the distal phalanx; the
    distal capsule stops short of it so the pad, not the shaft, meets the desk.
  Ranges (Hume et al. 1990, J. Hand Surg. 15A, functional ranges; AAOS normal values):
    MCP flexion -20..90 deg (negative = hyperextension), MCP abduction +-20 deg, PIP 0..110 deg,
    DIP 0..90 deg. The DIP follows the PIP, theta_DIP ~ 2/3 theta_PIP (Rijpkema & Girard 1991,
    "Computer animation of knowledge-based human grasping", SIGGRAPH), as a joint equality below.
  Sign conventions: flexion is positive (the finger curls toward the palm, -z); abduction is positive
  when the index and middle spread apart (index toward +y, middle toward -y).

  Only index and middle are "legs". Thumb, ring and little are held curled by their actuators, as a
  person does when finger-walking (simglove/hand/performer.py sets their targets).

  Masses come from a tissue density of 1100 kg/m^3. Contacts: only hand-vs-desk (finger geoms have
  contype 1 / conaffinity 0, the desk contype 0 / conaffinity 1), so fingers never collide with each
  other. Touch sensors at the index and middle tips give the ground-truth contact intervals.
-->
<mujoco model="simglove_hand">
  <compiler angle="degree" autolimits="true"/>
  <!-- 2 ms physics; implicitfast treats the actuator damping implicitly (stable stiff PD);
       elliptic cones + impratio make fingertip friction stick instead of creeping. -->
  <option timestep="0.002" integrator="implicitfast" cone="elliptic" impratio="10"/>
  <size memory="2M"/>

  <visual>
    <global offwidth="1280" offheight="960"/>
    <quality shadowsize="0"/>
    <headlight ambient="0.45 0.45 0.45" diffuse="0.6 0.6 0.6" specular="0.1 0.1 0.1"/>
  </visual>

  <asset>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.55 0.62 0.70" rgb2="0.12 0.13 0.16"
             width="256" height="256"/>
    <texture name="grid" type="2d" builtin="checker" width="256" height="256"
             rgb1="0.62 0.48 0.33" rgb2="0.56 0.43 0.29" mark="edge" markrgb="0.35 0.26 0.17"/>
    <material name="desk" texture="grid" texrepeat="24 16" reflectance="0"/>
    <material name="skin" rgba="0.87 0.70 0.58 1"/>
    <material name="glove" rgba="0.20 0.22 0.26 1"/>
    <material name="tip" rgba="0.80 0.25 0.20 1"/>
  </asset>

  <default>
    <geom density="1100" contype="1" conaffinity="0" condim="3" friction="1.0 0.005 0.0001"
          solref="0.008 1" solimp="0.9 0.95 0.003" material="skin"/>
    <joint type="hinge" axis="0 1 0" damping="0.004" armature="0.00015" limited="true"/>
    <position kp="1.5" dampratio="1" inheritrange="1"/>
    <default class="abd">
      <joint axis="0 0 1" range="-20 20" armature="0.0001"/>
      <position kp="0.6"/>
    </default>
    <default class="mcp">
      <joint range="-20 90"/>
    </default>
    <default class="pip">
      <joint range="0 110" armature="0.0001"/>
      <position kp="0.8"/>
    </default>
    <default class="dip">
      <joint range="0 90" armature="0.00005"/>
    </default>
  </default>

  <worldbody>
    <light name="key" pos="0.3 -0.6 1.2" dir="-0.2 0.4 -1" diffuse="0.5 0.5 0.5" castshadow="false"/>
    <!-- The desk: 1.6 m x 1.0 m, top surface at z = 0, centred on the origin (paths are centred
         on it); wood on skin friction ~ 1. -->
    <geom name="desk" type="box" size="0.8 0.5 0.02" pos="0 0 -0.02" material="desk"
          contype="0" conaffinity="1" friction="1.0 0.005 0.0001"/>

    <!-- Where the arm puts the wrist; the performer writes mocap_pos / mocap_quat. -->
    <body name="wrist_target" mocap="true" pos="0 0 0.1">
      <site name="wrist_target" type="sphere" size="0.003" rgba="0 0.6 1 0.5" group="4"/>
    </body>

    <!-- gravcomp: the arm carries the hand's weight; the fingers still have gravity. -->
    <body name="palm" pos="0 0 0.1" gravcomp="1">
      <freejoint name="palm"/>
      <!-- The camera follows the palm (position only) and looks at it from the right-front. -->
      <camera name="follow" mode="targetbody" target="palm" pos="0.22 -0.30 0.10"/>
      <camera name="side" mode="track" pos="0.06 -0.36 0.02" xyaxes="1 0 0 0 0.08 1"/>
      <site name="wrist" type="sphere" size="0.004" rgba="1 1 0 1"/>
      <geom name="palm" type="box" size="0.046 0.040 0.013" pos="0.048 0.000 0.000"
            material="glove"/>
      <geom name="wrist_cuff" type="capsule" size="0.022" fromto="-0.03 0 0 0.0 0 0"
            material="glove"/>

      <!-- Index finger: MCP at the radial front corner of the palm. -->
      <body name="index_prox" pos="0.092 0.027 -0.002">
        <joint name="index_abd" class="abd"/>
        <joint name="index_mcp" class="mcp"/>
        <geom name="index_prox" type="capsule" size="0.0085" fromto="0 0 0 0.040 0 0"/>
        <body name="index_mid" pos="0.040 0 0">
          <joint name="index_pip" class="pip"/>
          <geom name="index_mid" type="capsule" size="0.0078" fromto="0 0 0 0.025 0 0"/>
          <body name="index_dist" pos="0.025 0 0">
            <joint name="index_dip" class="dip"/>
            <geom name="index_dist" type="capsule" size="0.0072" fromto="0 0 0 0.0075 0 0"/>
            <geom name="index_tip" type="sphere" size="0.0075" pos="0.0125 0 0" material="tip"/>
            <site name="index_tip" type="sphere" size="0.0095" pos="0.0125 0 0" rgba="0 0 0 0"/>
          </body>
        </body>
      </body>

      <!-- Middle finger (the longest). Positive abduction spreads it away from the index (-y). -->
      <body name="middle_prox" pos="0.095 0.007 -0.002">
        <joint name="middle_abd" class="abd" axis="0 0 -1"/>
        <joint name="middle_mcp" class="mcp"/>
        <geom name="middle_prox" type="capsule" size="0.0088" fromto="0 0 0 0.044 0 0"/>
        <body name="middle_mid" pos="0.044 0 0">
          <joint name="middle_pip" class="pip"/>
          <geom name="middle_mid" type="capsule" size="0.0080" fromto="0 0 0 0.028 0 0"/>
          <body name="middle_dist" pos="0.028 0 0">
            <joint name="middle_dip" class="dip"/>
            <geom name="middle_dist" type="capsule" size="0.0073" fromto="0 0 0 0.0085 0 0"/>
            <geom name="middle_tip" type="sphere" size="0.0075" pos="0.0135 0 0" material="tip"/>
            <site name="middle_tip" type="sphere" size="0.0095" pos="0.0135 0 0" rgba="0 0 0 0"/>
          </body>
        </body>
      </body>

      <!-- Ring and little: flexion only (their abduction plays no part here), held curled. -->
      <body name="ring_prox" pos="0.090 -0.012 -0.002">
        <joint name="ring_mcp" class="mcp"/>
        <geom name="ring_prox" type="capsule" size="0.0082" fromto="0 0 0 0.041 0 0"/>
        <body name="ring_mid" pos="0.041 0 0">
          <joint name="ring_pip" class="pip"/>
          <geom name="ring_mid" type="capsule" size="0.0076" fromto="0 0 0 0.026 0 0"/>
          <body name="ring_dist" pos="0.026 0 0">
            <joint name="ring_dip" class="dip"/>
            <geom name="ring_dist" type="capsule" size="0.0070" fromto="0 0 0 0.0125 0 0"/>
            <geom name="ring_tip" type="sphere" size="0.0072" pos="0.0125 0 0"/>
          </body>
        </body>
      </body>
      <body name="little_prox" pos="0.082 -0.030 -0.002">
        <joint name="little_mcp" class="mcp"/>
        <geom name="little_prox" type="capsule" size="0.0072" fromto="0 0 0 0.032 0 0"/>
        <body name="little_mid" pos="0.032 0 0">
          <joint name="little_pip" class="pip"/>
          <geom name="little_mid" type="capsule" size="0.0066" fromto="0 0 0 0.019 0 0"/>
          <body name="little_dist" pos="0.019 0 0">
            <joint name="little_dip" class="dip"/>
            <geom name="little_dist" type="capsule" size="0.0062" fromto="0 0 0 0.0118 0 0"/>
            <geom name="little_tip" type="sphere" size="0.0062" pos="0.0118 0 0"/>
          </body>
        </body>
      </body>

      <!-- Thumb: the metacarpal leaves the palm forward, toward +y and down (palmar); it is held
           folded across under the palm. CMC abduction (about local z) and flexion, MCP, IP. -->
      <body name="thumb_meta" pos="0.022 0.030 -0.010" euler="-30 12 40">
        <joint name="thumb_cmc_abd" axis="0 0 1" range="-30 40"/>
        <joint name="thumb_cmc" range="-15 50"/>
        <geom name="thumb_meta" type="capsule" size="0.0110" fromto="0 0 0 0.042 0 0"/>
        <body name="thumb_prox" pos="0.042 0 0">
          <joint name="thumb_mcp" range="-10 60"/>
          <geom name="thumb_prox" type="capsule" size="0.0090" fromto="0 0 0 0.031 0 0"/>
          <body name="thumb_dist" pos="0.031 0 0">
            <joint name="thumb_ip" range="-10 80"/>
            <geom name="thumb_dist" type="capsule" size="0.0082" fromto="0 0 0 0.016 0 0"/>
            <geom name="thumb_tip" type="sphere" size="0.0082" pos="0.016 0 0"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <equality>
    <!-- The arm: a stiff weld of the palm to where the performer puts the wrist. -->
    <weld name="arm" body1="palm" body2="wrist_target" solref="0.005 1" solimp="0.95 0.99 0.001"/>
    <!-- DIP = 2/3 PIP (Rijpkema & Girard 1991): joint1 = polycoef(joint2). -->
    <joint name="index_dip_pip" joint1="index_dip" joint2="index_pip" polycoef="0 0.667 0 0 0"/>
    <joint name="middle_dip_pip" joint1="middle_dip" joint2="middle_pip" polycoef="0 0.667 0 0 0"/>
    <joint name="ring_dip_pip" joint1="ring_dip" joint2="ring_pip" polycoef="0 0.667 0 0 0"/>
    <joint name="little_dip_pip" joint1="little_dip" joint2="little_pip" polycoef="0 0.667 0 0 0"/>
  </equality>

  <!-- Position actuators (a muscle's stiffness about a set point). Gains put the fingers' closed
       loop near 10-15 Hz, about a human finger's bandwidth; DIP joints are driven by the coupling. -->
  <actuator>
    <position name="index_abd" joint="index_abd" class="abd"/>
    <position name="index_mcp" joint="index_mcp"/>
    <position name="index_pip" joint="index_pip" class="pip"/>
    <position name="middle_abd" joint="middle_abd" class="abd"/>
    <position name="middle_mcp" joint="middle_mcp"/>
    <position name="middle_pip" joint="middle_pip" class="pip"/>
    <position name="ring_mcp" joint="ring_mcp"/>
    <position name="ring_pip" joint="ring_pip" class="pip"/>
    <position name="little_mcp" joint="little_mcp"/>
    <position name="little_pip" joint="little_pip" class="pip"/>
    <position name="thumb_cmc_abd" joint="thumb_cmc_abd" kp="0.8"/>
    <position name="thumb_cmc" joint="thumb_cmc" kp="0.8"/>
    <position name="thumb_mcp" joint="thumb_mcp" kp="0.8"/>
    <position name="thumb_ip" joint="thumb_ip" kp="0.5"/>
  </actuator>

  <!-- Sensor layout is fixed; simglove/hand/model.py names the slices. -->
  <sensor>
    <touch name="index_touch" site="index_tip"/>
    <touch name="middle_touch" site="middle_tip"/>
    <framepos name="index_tip_pos" objtype="site" objname="index_tip"/>
    <framepos name="middle_tip_pos" objtype="site" objname="middle_tip"/>
    <framelinvel name="index_tip_vel" objtype="site" objname="index_tip"/>
    <framelinvel name="middle_tip_vel" objtype="site" objname="middle_tip"/>
    <frameangvel name="index_tip_angvel" objtype="site" objname="index_tip"/>
    <frameangvel name="middle_tip_angvel" objtype="site" objname="middle_tip"/>
    <framepos name="wrist_pos" objtype="site" objname="wrist"/>
    <framequat name="wrist_quat" objtype="site" objname="wrist"/>
    <jointpos name="index_abd" joint="index_abd"/>
    <jointpos name="index_mcp" joint="index_mcp"/>
    <jointpos name="index_pip" joint="index_pip"/>
    <jointpos name="index_dip" joint="index_dip"/>
    <jointpos name="middle_abd" joint="middle_abd"/>
    <jointpos name="middle_mcp" joint="middle_mcp"/>
    <jointpos name="middle_pip" joint="middle_pip"/>
    <jointpos name="middle_dip" joint="middle_dip"/>
    <jointpos name="ring_mcp" joint="ring_mcp"/>
    <jointpos name="ring_pip" joint="ring_pip"/>
    <jointpos name="ring_dip" joint="ring_dip"/>
    <jointpos name="little_mcp" joint="little_mcp"/>
    <jointpos name="little_pip" joint="little_pip"/>
    <jointpos name="little_dip" joint="little_dip"/>
    <jointpos name="thumb_cmc" joint="thumb_cmc"/>
    <jointpos name="thumb_mcp" joint="thumb_mcp"/>
    <jointpos name="thumb_ip" joint="thumb_ip"/>
  </sensor>
</mujoco>
