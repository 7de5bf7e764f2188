<!-- The robot on a flat floor. Terrain for scenarios (the bump) is added in code with MjSpec (pr_sim/terrain.py). -->
<mujoco model="pr_scene">
  <include file="robot.xml"/>

  <!-- 1 ms physics step = the 1 kHz control period; implicitfast for the stiff tyre contacts -->
  <!-- elliptic cone: isotropic friction (the pyramidal cone's contact frame is fixed to the world, so friction
       fell to mu/sqrt(2) at a 45 deg heading); impratio 4.855 makes the soft tyres' friction rows remove half the slip per step (pr_sim/sim/tyre.py) -->
  <option timestep="0.001" integrator="implicitfast" cone="elliptic" impratio="4.855"/>

  <statistic center="0 0 0.4" extent="1.5"/>

  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <global azimuth="150" elevation="-20"/>
  </visual>

  <asset>
    <texture type="skybox" builtin="gradient" rgb1="0.3 0.5 0.7" rgb2="0 0 0" width="512" height="3072"/>
    <texture type="2d" name="groundplane" builtin="checker" mark="edge" rgb1="0.2 0.3 0.4" rgb2="0.1 0.2 0.3"
             markrgb="0.8 0.8 0.8" width="300" height="300"/>
    <material name="groundplane" texture="groundplane" texuniform="true" texrepeat="5 5" reflectance="0.2"/>
  </asset>

  <worldbody>
    <light pos="0 0 3" dir="0 0 -1" directional="true"/>
    <geom name="floor" size="0 0 0.05" type="plane" material="groundplane" contype="0" conaffinity="1" condim="3"
          friction="1.0 0.005 0.0001"/>
  </worldbody>
</mujoco>
