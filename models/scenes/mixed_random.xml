<mujoco model="mixed_random">
  <!-- the shared ground of mjquad.scene.random_mixed variants; their obstacles are drawn per variant from MixedDistribution(length_m=30.0, width_m=14.0, density_range_per_m2=(0.005, 0.08), radius_low_range_m=(0.08, 0.2), radius_high_range_m=(0.2, 0.5), min_gap_range_m=(1.2, 2.5), reference_height_m=2.5, max_tilt_deg=25.0, trunk_top_m=9.0, flight_ceiling_m=8.0, ceiling_probability=0.5, ceiling_gap_range_m=(2.5, 3.0), waypoint_count_range=(2, 6), altitude_range_m=(1.0, 4.0), lateral_margin_m=2.5, end_margin_m=3.0, waypoint_tolerance_m=1.0, waypoint_margin_m=0.75, planner_margin_m=0.35, planner_min_margin_m=0.1, planner_resolution_m=0.2, planning_sdf_cap_m=2.0) -->
  <compiler angle="radian"/>
  <statistic center="0 0 4" extent="35"/>
  <visual>
    <global offwidth="1600" offheight="1200"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.5 0.5 0.5"/>
    <map zfar="200"/>
  </visual>
  <custom>
    <numeric name="mjquad_flight_bounds" data="-17.5 -17.5 0 17.5 17.5 8"/>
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
    <light name="sun" directional="true" pos="0 0 28" dir="0.3 0.2 -1" castshadow="false"/>
    <geom name="ground" type="plane" pos="0 0 0" size="22.5 22.5 1" material="ground" group="1" contype="0" conaffinity="0"/>
  </worldbody>
</mujoco>
