<!-- A U-shaped trap, open to the west, between three robots and their goals in the east: heading
     straight for the goal leads into the closed end (a local minimum of the CLF). Two robots
     cross the other way, around the trap. -->
<scenario name="u_trap" duration="60">
  <robot_defaults model="../models/diffdrive/diffdrive.xml"/>
  <controller type="ma-clf-qp" rate="50" safety_radius="0.3"/>
  <sensor radius="1.5"/>
  <world>
    <geom name="u_back" type="box" size="0.1 1.4 0.25" pos="1.0 0 0.25" rgba="0.45 0.45 0.5 1"/>
    <geom name="u_north" type="box" size="1.1 0.1 0.25" pos="0 1.3 0.25" rgba="0.45 0.45 0.5 1"/>
    <geom name="u_south" type="box" size="1.1 0.1 0.25" pos="0 -1.3 0.25" rgba="0.45 0.45 0.5 1"/>
  </world>
  <robots>
    <robot name="in_n" pos="0.2 0.6" yaw="0" goal="3.5 0.6"/>
    <robot name="in_c" pos="0.4 0" yaw="0" goal="3.5 0"/>
    <robot name="in_s" pos="0.2 -0.6" yaw="0" goal="3.5 -0.6"/>
    <robot name="out_n" pos="3.5 2.2" yaw="3.14159" goal="-2.5 2.2"/>
    <robot name="out_s" pos="3.5 -2.2" yaw="3.14159" goal="-2.5 -0.5"/>
  </robots>
</scenario>
