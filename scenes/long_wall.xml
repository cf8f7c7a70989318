<!-- A 7 m wall between three robots and their goals right behind it, and three more coming the
     other way: every robot must go round an end of the wall. -->
<scenario name="long_wall" duration="60">
  <robot_defaults model="../models/diffdrive/diffdrive.xml"/>
  <controller type="ma-clf-qp" rate="50" safety_radius="0.3"/>
  <sensor radius="1.5"/>
  <world>
    <geom name="wall" type="box" size="0.1 3.5 0.25" pos="0 0 0.25" rgba="0.45 0.45 0.5 1"/>
  </world>
  <robots>
    <line count="3" from="-1.2 -1" to="-1.2 1" shift="2.4 0" prefix="east"/>
    <line count="3" from="1.2 -0.8" to="1.2 1.2" shift="-2.4 0" prefix="west"/>
  </robots>
</scenario>
