<!--
  Paper 000's two-finger disc grasp for MuJoCo, written to match handsim's `ideal` model of
  plant/benches/step.rs (bench/plant_vs_mujoco.py times the two side by side).

  Table 1 of paper 000 (../shared/papers/000_*.txt, §4.1): links L = 0.1/0.08/0.06/0.03 m,
  centres of mass l_cm = 0.045/0.035/0.025/0.01 m, masses 0.5/0.3/0.15/0.1 kg, inertias
  6.5e-4/2.5e-4/5e-5/2e-6 kg·m²; tips r = 0.02 m; disc M = 0.1 kg, I = 2e-3 kg·m², R = 0.05 m.
  Bases (0, 0) (left, mirrored) and (0.1523, 0) (right), the initial state of §4.2 (the
  script sets q; the disc starts at (0.075, 0.21)), gravity 9.81 m/s².

  Frames: handsim's plane is x-y with y up; here it is x-z with z up, so a counter-clockwise
  planar angle turns about −y: the right (ordinary) finger's hinges turn about (0, −1, 0), the
  left (mirrored, β = π − q) finger's about (0, +1, 0). At q = 0 every link of a finger points
  along its base direction (+x right, −x left), so each body sits L_j along it, unrotated.
  Only the inertia about y enters the planar motion: the other two principal moments equal it
  (a valid tensor in any orientation).

  The hold of the handsim bench: gravity compensation of the fingers (gravcomp) and a joint PD
  to the initial posture (kp 1 N·m/rad, kv 0.002 N·m·s/rad). Only the two tip spheres collide
  with the disc (a sphere of the disc's radius: its section by the plane y = 0 is the disc):
  two contacts, friction 10 (handsim's ideal tips never slip). MuJoCo's defaults otherwise:
  timestep 1 ms (set here), Newton solver, pyramidal cone, default solref/solimp; the
  integrator is chosen by the script.

  The disc's weight is compensated too (gravcomp on the disc; gravity still acts in the model
  and is computed every step): with MuJoCo's default contact softness the paper's 5.6 mm
  squeeze gives normal forces of ≈ 0.02-0.04 N, too little for friction 10 to carry the
  disc's 0.98 N, so the disc would fall out within 0.2 s and MuJoCo would then be timed with
  no contact at all. Weightless, it stays wedged: two contacts for the whole run (the script
  checks it after every batch).
-->
<mujoco model="paper000-two-finger-disc">
  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>
  <option timestep="0.001" gravity="0 0 -9.81" integrator="Euler"/>
  <default>
    <joint damping="0" armature="0"/>
    <geom contype="0" conaffinity="0" mass="0"/>
    <position kp="1" kv="0.002" ctrllimited="false"/>
  </default>
  <worldbody>
    <body name="left1" pos="0 0 0" gravcomp="1">
      <joint name="left_q1" type="hinge" axis="0 1 0"/>
      <inertial pos="-0.045 0 0" mass="0.5" diaginertia="6.5e-4 6.5e-4 6.5e-4"/>
      <geom type="capsule" size="0.005" fromto="0 0 0 -0.1 0 0"/>
      <body name="left2" pos="-0.1 0 0" gravcomp="1">
        <joint name="left_q2" type="hinge" axis="0 1 0"/>
        <inertial pos="-0.035 0 0" mass="0.3" diaginertia="2.5e-4 2.5e-4 2.5e-4"/>
        <geom type="capsule" size="0.005" fromto="0 0 0 -0.08 0 0"/>
        <body name="left3" pos="-0.08 0 0" gravcomp="1">
          <joint name="left_q3" type="hinge" axis="0 1 0"/>
          <inertial pos="-0.025 0 0" mass="0.15" diaginertia="5e-5 5e-5 5e-5"/>
          <geom type="capsule" size="0.005" fromto="0 0 0 -0.06 0 0"/>
          <body name="left4" pos="-0.06 0 0" gravcomp="1">
            <joint name="left_q4" type="hinge" axis="0 1 0"/>
            <inertial pos="-0.01 0 0" mass="0.1" diaginertia="2e-6 2e-6 2e-6"/>
            <geom type="capsule" size="0.005" fromto="0 0 0 -0.03 0 0"/>
            <geom name="left_tip" type="sphere" size="0.02" pos="-0.03 0 0" contype="1" friction="10 0.005 0.0001"/>
          </body>
        </body>
      </body>
    </body>
    <body name="right1" pos="0.1523 0 0" gravcomp="1">
      <joint name="right_q1" type="hinge" axis="0 -1 0"/>
      <inertial pos="0.045 0 0" mass="0.5" diaginertia="6.5e-4 6.5e-4 6.5e-4"/>
      <geom type="capsule" size="0.005" fromto="0 0 0 0.1 0 0"/>
      <body name="right2" pos="0.1 0 0" gravcomp="1">
        <joint name="right_q2" type="hinge" axis="0 -1 0"/>
        <inertial pos="0.035 0 0" mass="0.3" diaginertia="2.5e-4 2.5e-4 2.5e-4"/>
        <geom type="capsule" size="0.005" fromto="0 0 0 0.08 0 0"/>
        <body name="right3" pos="0.08 0 0" gravcomp="1">
          <joint name="right_q3" type="hinge" axis="0 -1 0"/>
          <inertial pos="0.025 0 0" mass="0.15" diaginertia="5e-5 5e-5 5e-5"/>
          <geom type="capsule" size="0.005" fromto="0 0 0 0.06 0 0"/>
          <body name="right4" pos="0.06 0 0" gravcomp="1">
            <joint name="right_q4" type="hinge" axis="0 -1 0"/>
            <inertial pos="0.01 0 0" mass="0.1" diaginertia="2e-6 2e-6 2e-6"/>
            <geom type="capsule" size="0.005" fromto="0 0 0 0.03 0 0"/>
            <geom name="right_tip" type="sphere" size="0.02" pos="0.03 0 0" contype="1" friction="10 0.005 0.0001"/>
          </body>
        </body>
      </body>
    </body>
    <body name="disc" pos="0.075 0 0.21" gravcomp="1">
      <joint name="disc_x" type="slide" axis="1 0 0"/>
      <joint name="disc_y" type="slide" axis="0 0 1"/>
      <joint name="disc_theta" type="hinge" axis="0 -1 0"/>
      <inertial pos="0 0 0" mass="0.1" diaginertia="2e-3 2e-3 2e-3"/>
      <geom name="disc" type="sphere" size="0.05" conaffinity="1"/>
    </body>
  </worldbody>
  <actuator>
    <position name="left_q1" joint="left_q1"/>
    <position name="left_q2" joint="left_q2"/>
    <position name="left_q3" joint="left_q3"/>
    <position name="left_q4" joint="left_q4"/>
    <position name="right_q1" joint="right_q1"/>
    <position name="right_q2" joint="right_q2"/>
    <position name="right_q3" joint="right_q3"/>
    <position name="right_q4" joint="right_q4"/>
  </actuator>
</mujoco>
