<!--
  Franka Emika Panda arm with a fixed, closed hand: the single source of truth for the robot.
  MuJoCo loads it through the task scenes (which <include> it); Pinocchio builds from this file
  alone (pinocchio.buildModelFromMJCF), so both see the same kinematics and inertias.

  Kinematics: Franka's published DH parameters (d1=0.333, d3=0.316, a3=0.0825, a4=-0.0825,
  d5=0.384, a6=0.088, flange 0.107), written as body frames.
  Inertias: the identified parameters of Gaz et al., "Dynamic identification of the Franka Emika
  Panda robot with retrieval of feasible parameters using penalty-based optimization", RA-L 2019.
  Hand: 0.73 kg, Franka's datasheet. Joint ranges: Franka's datasheet (see pipeline/robot/limits.py).
  Armature and damping: without them a 120 Hz joint impedance controller diverges (DESIGN §2);
  the values are config-overridable per simulator (pipeline/robot/model.py applies them).
  Gravity: the bodies carry gravcomp="1" and the joints actuatorgravcomp, so MuJoCo adds g(q) to the
  actuator torque (and saturates the sum at the torque limit) as the controller of DESIGN §2 does.
  Collision: only the hand and fingers collide (the paper trains without self-collision).
-->
<mujoco model="panda">
  <compiler angle="radian" autolimits="true"/>
  <default>
    <default class="panda">
      <joint axis="0 0 1" armature="0.1" damping="1.0" actuatorgravcomp="true"/>
      <geom contype="0" conaffinity="0" group="1" rgba="0.95 0.95 0.95 1" density="0"/>
      <default class="panda_collision">
        <geom contype="1" conaffinity="1" group="3" rgba="0.3 0.3 0.3 1" friction="0.8 0.005 0.0001"/>
      </default>
    </default>
  </default>
  <worldbody>
    <body name="link0" childclass="panda">
      <geom type="cylinder" size="0.06 0.07" pos="0 0 0.07"/>
      <body name="link1" pos="0 0 0.333" gravcomp="1">
        <inertial mass="4.970684" pos="0.003875 0.002081 -0.04762" fullinertia="0.70337 0.70661 0.009117 -0.000139 0.006772 0.019169"/>
        <joint name="joint1" range="-2.8973 2.8973"/>
        <geom type="capsule" size="0.06" fromto="0 0 -0.19 0 0 0"/>
        <body name="link2" quat="0.7071067811865476 -0.7071067811865476 0 0" gravcomp="1">
          <inertial mass="0.646926" pos="-0.003141 -0.02872 0.003495" fullinertia="0.007962 0.02811 0.025995 -0.003925 0.010254 0.000704"/>
          <joint name="joint2" range="-1.7628 1.7628"/>
          <geom type="capsule" size="0.06" fromto="0 0 0 0 -0.2 0"/>
          <body name="link3" pos="0 -0.316 0" quat="0.7071067811865476 0.7071067811865476 0 0" gravcomp="1">
            <inertial mass="3.228604" pos="0.027518 0.039252 -0.066502" fullinertia="0.037242 0.036155 0.01083 -0.004761 -0.011396 -0.012805"/>
            <joint name="joint3" range="-2.8973 2.8973"/>
            <geom type="capsule" size="0.06" fromto="0 0 -0.12 0.08 0 0"/>
            <body name="link4" pos="0.0825 0 0" quat="0.7071067811865476 0.7071067811865476 0 0" gravcomp="1">
              <inertial mass="3.587895" pos="-0.05317 0.104419 0.027454" fullinertia="0.025853 0.019552 0.028323 0.007796 -0.001332 0.008641"/>
              <joint name="joint4" range="-3.0718 -0.0698"/>
              <geom type="capsule" size="0.06" fromto="0 0 0 -0.08 0.1 0"/>
              <body name="link5" pos="-0.0825 0.384 0" quat="0.7071067811865476 -0.7071067811865476 0 0" gravcomp="1">
                <inertial mass="1.225946" pos="-0.011953 0.041065 -0.038437" fullinertia="0.035549 0.029474 0.008627 -0.002117 -0.004037 0.000229"/>
                <joint name="joint5" range="-2.8973 2.8973"/>
                <geom type="capsule" size="0.05" fromto="0 0 -0.25 0 0.06 0"/>
                <body name="link6" quat="0.7071067811865476 0.7071067811865476 0 0" gravcomp="1">
                  <inertial mass="1.666555" pos="0.060149 -0.014117 -0.010517" fullinertia="0.001964 0.004354 0.005433 0.000109 -0.001158 0.000341"/>
                  <joint name="joint6" range="-0.0175 3.7525"/>
                  <geom type="capsule" size="0.05" fromto="0 0 0 0.088 0 0"/>
                  <body name="link7" pos="0.088 0 0" quat="0.7071067811865476 0.7071067811865476 0 0" gravcomp="1">
                    <inertial mass="0.735522" pos="0.010517 -0.004252 0.061597" fullinertia="0.012516 0.010027 0.004815 -0.000428 -0.001196 -0.000741"/>
                    <joint name="joint7" range="-2.8973 2.8973"/>
                    <geom type="cylinder" size="0.045 0.05" pos="0 0 0.05"/>
                    <body name="hand" pos="0 0 0.107" quat="0.9238795325112867 0 0 -0.3826834323650898" gravcomp="1">
                      <inertial mass="0.73" pos="-0.01 0 0.03" diaginertia="0.001 0.0025 0.0017"/>
                      <geom class="panda_collision" name="hand_collision" type="box" size="0.025 0.1 0.028" pos="0 0 0.028"/>
                      <geom class="panda_collision" name="fingers_collision" type="box" size="0.012 0.022 0.024" pos="0 0 0.08"/>
                      <site name="tcp" pos="0 0 0.1034" size="0.01" rgba="1 0 0 1" group="2"/>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
