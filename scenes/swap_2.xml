<!-- Two robots exactly head-on: the symmetric case that freezes a naive controller. -->
<scenario name="swap_2" duration="30">
  <robot_defaults model="../models/diffdrive/diffdrive.xml"/>
  <controller type="ma-clf-qp" rate="50" safety_radius="0.3"/>
  <sensor radius="1.5"/>
  <robots>
    <robot name="a" pos="-2 0" yaw="0" goal="2 0"/>
    <robot name="b" pos="2 0" yaw="3.141592653589793" goal="-2 0"/>
  </robots>
</scenario>
