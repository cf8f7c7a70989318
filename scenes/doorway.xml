<!-- Two groups of 6 pass through one doorway, 0.7 m wide (3.5 robot widths), in opposite directions. -->
<scenario name="doorway" duration="90">
  <robot_defaults model="../models/diffdrive/diffdrive.xml"/>
  <controller type="ma-clf-qp" rate="50" safety_radius="0.3"/>
  <sensor radius="1.5"/>
  <world>
    <geom name="wall_south" type="box" size="0.1 2.825 0.25" pos="0 -3.175 0.25" rgba="0.45 0.45 0.5 1"/>
    <geom name="wall_north" type="box" size="0.1 2.825 0.25" pos="0 3.175 0.25" rgba="0.45 0.45 0.5 1"/>
  </world>
  <robots>
    <line count="6" from="-3 -1.5" to="-3 1.5" shift="6.5 0" prefix="east"/>
    <line count="6" from="3.5 -1.5" to="3.5 1.5" shift="-6.5 0" prefix="west"/>
  </robots>
</scenario>
