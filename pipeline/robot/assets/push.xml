<!-- Pushing scene: the Panda on a table, a wooden box, a goal marker on the table. Timestep and controller gains are set
     from the config when the model is loaded (pipeline/robot/model.py). -->
<mujoco model="panda_push">
  <include file="panda.xml"/>
  <option timestep="0.008333333333333333" integrator="implicitfast"/>
  <visual><global offwidth="640" offheight="480"/></visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.2 0.3 0.4" rgb2="0.3 0.4 0.5" width="256" height="256"/>
    <material name="grid" texture="grid" texrepeat="4 4"/>
  </asset>
  <worldbody>
    <light pos="0 0 3" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="2 2 0.05" pos="0 0 -0.75" material="grid" contype="0" conaffinity="0"/>
    <!-- The table top is the plane z = 0, the robot's base height. -->
    <geom name="table" type="box" size="0.6 0.8 0.02" pos="0.45 0 -0.02" rgba="0.6 0.45 0.3 1" contype="1" conaffinity="1" friction="0.5 0.005 0.0001"/>
    <body name="object" pos="0.5 0 0.03">
      <freejoint name="object"/>
      <geom name="object" type="box" size="0.03 0.03 0.03" mass="0.3" rgba="0.8 0.6 0.35 1" contype="1" conaffinity="1" friction="0.5 0.005 0.0001"/>
    </body>
    <body name="goal" mocap="true" pos="0.6 0 0.001">
      <geom type="cylinder" size="0.03 0.001" rgba="0 1 0 0.6" contype="0" conaffinity="0" group="2"/>
    </body>
  </worldbody>
  <actuator>
    <general name="a1" joint="joint1" gainprm="1" biasprm="0 0 0" biastype="affine"/>
    <general name="a2" joint="joint2" gainprm="1" biasprm="0 0 0" biastype="affine"/>
    <general name="a3" joint="joint3" gainprm="1" biasprm="0 0 0" biastype="affine"/>
    <general name="a4" joint="joint4" gainprm="1" biasprm="0 0 0" biastype="affine"/>
    <general name="a5" joint="joint5" gainprm="1" biasprm="0 0 0" biastype="affine"/>
    <general name="a6" joint="joint6" gainprm="1" biasprm="0 0 0" biastype="affine"/>
    <general name="a7" joint="joint7" gainprm="1" biasprm="0 0 0" biastype="affine"/>
  </actuator>
  <sensor>
    <jointactuatorfrc name="tau1" joint="joint1"/>
    <jointactuatorfrc name="tau2" joint="joint2"/>
    <jointactuatorfrc name="tau3" joint="joint3"/>
    <jointactuatorfrc name="tau4" joint="joint4"/>
    <jointactuatorfrc name="tau5" joint="joint5"/>
    <jointactuatorfrc name="tau6" joint="joint6"/>
    <jointactuatorfrc name="tau7" joint="joint7"/>
    <actuatorfrc name="ctrl_tau1" actuator="a1"/>
    <actuatorfrc name="ctrl_tau2" actuator="a2"/>
    <actuatorfrc name="ctrl_tau3" actuator="a3"/>
    <actuatorfrc name="ctrl_tau4" actuator="a4"/>
    <actuatorfrc name="ctrl_tau5" actuator="a5"/>
    <actuatorfrc name="ctrl_tau6" actuator="a6"/>
    <actuatorfrc name="ctrl_tau7" actuator="a7"/>
  </sensor>
</mujoco>
