<!-- Two groups of 8 crossing at right angles: one column drives east, the other north. -->
<scenario name="crossing" duration="60">
  <physics timestep="0.002"/>
  <robot_defaults model="../models/diffdrive/diffdrive.xml"/>
  <controller type="ma-clf-qp" rate="50" sensing_radius="1.5" safety_radius="0.3"/>
  <robots>
    <line count="8" from="-3.5 -1.75" to="-3.5 1.75" shift="7 0" prefix="east"/>
    <line count="8" from="-1.75 -3.5" to="1.75 -3.5" shift="0 7" prefix="north"/>
  </robots>
</scenario>
