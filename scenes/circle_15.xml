<!-- The paper's 15-robot case: robots evenly spaced on a circle swap to their antipodes. -->
<scenario name="circle_15" duration="60">
  <physics integrator="implicitfast"/>
  <robot_defaults model="../models/diffdrive/diffdrive.xml" wheel_radius="0.033"
                  track_width="0.16" body_radius="0.1" max_wheel_speed="20"/>
  <controller type="ma-clf-qp" rate="50" safety_radius="0.3" lookahead="0.1" alpha="1.0"/>
  <sensor radius="1.5"/>
  <robots>
    <circle count="15" radius="3" center="0 0"/>
  </robots>
</scenario>
