<!-- Two groups of 8 crossing at right angles: one column drives east, the other north. -->
<scenario name="crossing" duration="60">
  <robot_defaults model="../models/diffdrive/diffdrive.xml"/>
  <controller type="ma-clf-qp" rate="50" safety_radius="0.3"/>
  <sensor radius="1.5"/>
  <robots>
    <line count="8" from="-4.5 -2.45" to="-4.5 2.45" shift="9 0" prefix="east"/>
    <line count="8" from="-2.45 -4.5" to="2.45 -4.5" shift="0 9" prefix="north"/>
  </robots>
</scenario>
