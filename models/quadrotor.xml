<!-- Quadrotor of mjquad: free body with the platform's mass and inertia, four rotor sites, a 12x12
     depth camera bound to a rangefinder, and the CTBR controller as the compiled plugin
     mjquad.ctbr. The config values below are the defaults of models/platform.yaml; build_model
     rewrites them from the loaded Platform. Body frame: x forward, y left, z up. Rotors (thesis
     eq. 3.9): 1 front-left, 2 front-right, 3 rear-right, 4 rear-left, at l/sqrt(2) = 0.10607 m.
     Drone contacts are off: collisions come from the scene's signed distance field. -->
<mujoco model="quadrotor">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="RK4" gravity="0 0 -9.81"/>

  <extension>
    <plugin plugin="mjquad.ctbr">
      <instance name="ctbr">
        <config key="arm_length_m" value="0.15"/>
        <config key="inertia_kgm2" value="0.001 0.001 0.0017"/>
        <config key="thrust_min_n" value="0"/>
        <config key="thrust_max_n" value="7"/>
        <config key="thrust_coeff_n_s2" value="7.777777777777778e-07"/>
        <config key="yaw_torque_coeff_m" value="0.05"/>
        <config key="motor_time_constant_s" value="0.033"/>
        <config key="body_rate_max_rad_s" value="15 15 3"/>
        <config key="rate_gain_p_1_s" value="20 20 10"/>
        <config key="drag_coeff_n_s_per_m" value="0.26 0.28 0.42"/>
        <config key="rotor_speed_init_rad_s" value="1637.1414"/>
      </instance>
    </plugin>
  </extension>

  <asset>
    <material name="frame" rgba="0.15 0.15 0.18 1"/>
    <material name="rotor" rgba="0.9 0.4 0.1 0.6"/>
  </asset>

  <worldbody>
    <body name="body" pos="0 0 1">
      <freejoint name="root"/>
      <inertial pos="0 0 0" mass="0.85" diaginertia="0.001 0.001 0.0017"/>
      <site name="com" pos="0 0 0" size="0.01"/>
      <geom name="hub" type="box" size="0.04 0.03 0.015" material="frame"
            contype="0" conaffinity="0" mass="0"/>
      <geom name="arm_a" type="capsule" fromto="0.10607 0.10607 0 -0.10607 -0.10607 0"
            size="0.008" material="frame" contype="0" conaffinity="0" mass="0"/>
      <geom name="arm_b" type="capsule" fromto="0.10607 -0.10607 0 -0.10607 0.10607 0"
            size="0.008" material="frame" contype="0" conaffinity="0" mass="0"/>
      <site name="rotor1" pos="0.10607 0.10607 0.02" type="cylinder" size="0.0635 0.003"
            material="rotor"/>
      <site name="rotor2" pos="0.10607 -0.10607 0.02" type="cylinder" size="0.0635 0.003"
            material="rotor"/>
      <site name="rotor3" pos="-0.10607 -0.10607 0.02" type="cylinder" size="0.0635 0.003"
            material="rotor"/>
      <site name="rotor4" pos="-0.10607 0.10607 0.02" type="cylinder" size="0.0635 0.003"
            material="rotor"/>
      <!-- Looks along body +x, image up = body +z; build_model sets pitch and field of view.
           At the body origin: rays start at the centre of mass, as in the thesis. -->
      <camera name="depth" pos="0 0 0" quat="0.5 0.5 -0.5 -0.5" fovy="90" resolution="12 12"/>
    </body>
  </worldbody>

  <actuator>
    <!-- ctrl = CTBR command: collective thrust (N) and body rates (rad/s) -->
    <plugin name="thrust" instance="ctbr" site="com" gear="0 0 1 0 0 0" ctrlrange="0 28"/>
    <plugin name="rate_x" instance="ctbr" site="com" gear="0 0 0 1 0 0" ctrlrange="-15 15"/>
    <plugin name="rate_y" instance="ctbr" site="com" gear="0 0 0 0 1 0" ctrlrange="-15 15"/>
    <plugin name="rate_z" instance="ctbr" site="com" gear="0 0 0 0 0 1" ctrlrange="-3 3"/>
  </actuator>

  <sensor>
    <!-- one distance per camera pixel (m), -1 = no hit -->
    <rangefinder name="depth" camera="depth"/>
  </sensor>
</mujoco>
