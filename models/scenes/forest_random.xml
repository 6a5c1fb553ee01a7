<mujoco model="forest_random">
  <!-- the shared ground of mjquad.scene.random_forest variants; their trunks are drawn per variant from ForestDistribution(length_m=40.0, width_m=16.0, density_range_per_m2=(0.02, 0.08), radius_low_range_m=(0.1, 0.2), radius_high_range_m=(0.25, 0.45), min_gap_range_m=(1.2, 2.5), trunk_height_m=8.0, flight_ceiling_m=6.0, waypoint_count_range=(2, 6), altitude_range_m=(1.5, 4.0), lateral_margin_m=2.5, end_margin_m=3.0, waypoint_tolerance_m=1.0, waypoint_margin_m=0.75, planner_margin_m=0.35, planner_min_margin_m=0.1, planner_resolution_m=0.2) -->
  <compiler angle="radian"/>
  <statistic center="0 0 3" extent="40"/>
  <visual>
    <global offwidth="1600" offheight="1200"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.5 0.5 0.5"/>
    <map zfar="200"/>
  </visual>
  <custom>
    <numeric name="mjquad_flight_bounds" data="-20 -8 0 20 8 6"/>
    <numeric name="mjquad_sdf_resolution" data="0.25"/>
  </custom>
  <asset>
    <material name="ground" rgba="0.42 0.45 0.38 1" specular="0.1" shininess="0.1"/>
    <material name="trunk" rgba="0.45 0.32 0.2 1" specular="0.1" shininess="0.1"/>
    <material name="wall" rgba="0.78 0.78 0.74 1" specular="0.1" shininess="0.1"/>
    <material name="door_frame" rgba="0.55 0.45 0.35 1" specular="0.1" shininess="0.1"/>
    <material name="gate" rgba="0.95 0.45 0.1 1" specular="0.1" shininess="0.1"/>
    <material name="structure" rgba="0.35 0.45 0.6 1" specular="0.1" shininess="0.1"/>
    <material name="ceiling" rgba="0.6 0.6 0.65 1" specular="0.1" shininess="0.1"/>
    <material name="mesh" rgba="0.55 0.65 0.8 1" specular="0.1" shininess="0.1"/>

  </asset>
  <worldbody>
    <light name="sun" directional="true" pos="0 0 26" dir="0.3 0.2 -1" castshadow="false"/>
    <geom name="ground" type="plane" pos="0 0 0" size="25 13 1" material="ground" group="1" contype="0" conaffinity="0"/>
  </worldbody>
</mujoco>
