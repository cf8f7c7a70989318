<!-- A warehouse: four shelf rows make five aisles; 20 robots cross to goals in other aisles.
     Line-of-sight sensing: shelves hide most robots from each other. -->
<scenario name="warehouse" duration="120">
  <robot_defaults model="../models/diffdrive/diffdrive.xml"/>
  <controller type="ma-clf-qp" rate="50" safety_radius="0.3"/>
  <sensor type="line_of_sight" radius="2.0" rays="72"/>
  <world>
    <geom name="shelf_0" type="box" size="2.5 0.3 0.6" pos="0 -2.4 0.6" rgba="0.6 0.45 0.3 1"/>
    <geom name="shelf_1" type="box" size="2.5 0.3 0.6" pos="0 -0.8 0.6" rgba="0.6 0.45 0.3 1"/>
    <geom name="shelf_2" type="box" size="2.5 0.3 0.6" pos="0 0.8 0.6" rgba="0.6 0.45 0.3 1"/>
    <geom name="shelf_3" type="box" size="2.5 0.3 0.6" pos="0 2.4 0.6" rgba="0.6 0.45 0.3 1"/>
  </world>
  <robots>
    <!-- west end of each aisle, heading east into the aisle two rows up or down -->
    <robot name="w0" pos="-4.0 -3.4" goal="3.8 -1.6"/>
    <robot name="w1" pos="-4.0 -1.6" goal="3.8 1.6"/>
    <robot name="w2" pos="-4.0 0.0" goal="3.8 3.4"/>
    <robot name="w3" pos="-4.0 1.6" goal="3.8 -3.4"/>
    <robot name="w4" pos="-4.0 3.4" goal="3.8 0.0"/>
    <robot name="w5" pos="-3.3 -3.4" goal="2.2 -0.0"/>
    <robot name="w6" pos="-3.3 -1.6" goal="2.2 3.4"/>
    <robot name="w7" pos="-3.3 0.0" goal="2.2 -3.4"/>
    <robot name="w8" pos="-3.3 1.6" goal="2.2 -1.6"/>
    <robot name="w9" pos="-3.3 3.4" goal="2.2 1.6"/>
    <robot name="e0" pos="4.6 -3.4" goal="-2.6 1.6"/>
    <robot name="e1" pos="4.6 -1.6" goal="-2.6 3.4"/>
    <robot name="e2" pos="4.6 0.0" goal="-2.6 -1.6"/>
    <robot name="e3" pos="4.6 1.6" goal="-2.6 -3.4"/>
    <robot name="e4" pos="4.6 3.4" goal="-2.6 0.0"/>
    <robot name="e5" pos="5.3 -3.4" goal="-1.0 3.4"/>
    <robot name="e6" pos="5.3 -1.6" goal="-1.0 -3.4"/>
    <robot name="e7" pos="5.3 0.0" goal="-1.0 1.6"/>
    <robot name="e8" pos="5.3 1.6" goal="-1.0 0.0"/>
    <robot name="e9" pos="5.3 3.4" goal="-1.0 -1.6"/>
  </robots>
</scenario>
