<mujoco model="three_link scene">
  <include file="three_link.xml"/>
  <statistic center="0 0 0.5" extent="1.0"/>
  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <global offwidth="1280" offheight="960"/>
  </visual>
  <asset>
    <texture type="skybox" builtin="gradient" rgb1="0.3 0.5 0.7" rgb2="0 0 0" width="512" height="512"/>
    <texture type="2d" name="groundplane" builtin="checker" mark="edge" rgb1="0.2 0.3 0.4" rgb2="0.1 0.2 0.3" markrgb="0.8 0.8 0.8" width="300" height="300"/>
    <material name="groundplane" texture="groundplane" texuniform="true" texrepeat="5 5" reflectance="0.2"/>
  </asset>
  <worldbody>
    <light pos="0 -2 3" dir="0 0.6 -1" directional="true"/>
    <geom name="floor" size="0 0 0.05" type="plane" material="groundplane" contype="0" conaffinity="0"/>
    <!-- workspace: a sphere of radius 0.75 m around the shoulder at z = 0.5 m; view it from the front-left -->
    <camera name="front" pos="1.6 -2.4 1.6" xyaxes="0.832 0.555 0 -0.198 0.296 0.934" fovy="45"/>
  </worldbody>
</mujoco>
