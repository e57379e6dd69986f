<mujoco model="robosapien_soccer_reference_2026_12_16">
  <!-- A frozen copy of models/scene.xml and models/field/field.xml as of 2026-12-16, for benchmarks/bench_sim.py to
       measure the scene against (the robot is today's, so only scene changes show). Do not edit. -->
  <include file="../../models/robosapien/robosapien.xml"/>
  <include file="field-2026-12-16.xml"/>

  <statistic center="0 0 0.3" extent="2.5"/>

  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <global azimuth="160" elevation="-25" offwidth="640" offheight="480"/>
    <quality shadowsize="2048"/>
  </visual>

  <worldbody>
    <light name="sun" pos="0 0 4" dir="0 0 -1" directional="true" diffuse="0.5 0.5 0.5"/>
    <camera name="overview" pos="-3.2 0 3.2" xyaxes="0 -1 0 0.7 0 0.7"/>
    <camera name="top" pos="0 0 5.2" xyaxes="1 0 0 0 1 0"/>
  </worldbody>
</mujoco>
