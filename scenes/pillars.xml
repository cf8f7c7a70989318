<!-- A random pillar field (18 pillars in a 10 x 10 m square) with 30 robots going to random goals,
     drawn by the seeded <pillars> generator. -->
<scenario name="pillars" duration="90">
  <robot_defaults model="../models/diffdrive/diffdrive.xml"/>
  <controller type="ma-clf-qp" rate="50" safety_radius="0.3"/>
  <sensor radius="1.5"/>
  <robots>
    <pillars count="30" pillars="18" seed="7" prefix="r"/>
  </robots>
</scenario>
