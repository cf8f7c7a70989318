<!-- Eight robots cross a hall while six pedestrians (movers, non-cooperative) walk through it. -->
<scenario name="pedestrians" duration="60">
  <robot_defaults model="../models/diffdrive/diffdrive.xml"/>
  <controller type="ma-clf-qp" rate="50" safety_radius="0.3"/>
  <sensor radius="2.0"/>
  <robots>
    <line count="4" from="-4 -1.5" to="-4 1.5" shift="8 0" prefix="east"/>
    <line count="4" from="4 -1.2" to="4 1.8" shift="-8 0" prefix="west"/>
  </robots>
  <movers>
    <mover name="p0" radius="0.22" speed="0.45" path="-2 -4; -2 4" loop="true"/>
    <mover name="p1" radius="0.22" speed="0.40" path="0 4; 0 -4" loop="true"/>
    <mover name="p2" radius="0.22" speed="0.50" path="2 -4; 2 4" loop="true"/>
    <mover name="p3" radius="0.22" speed="0.35" path="-1 -4; 1 4" loop="true"/>
    <mover name="p4" radius="0.22" speed="0.45" path="1 4; -1 -4" loop="true"/>
    <mover name="p5" radius="0.22" speed="0.30" path="-3 3; 3 -3" loop="true"/>
  </movers>
</scenario>
