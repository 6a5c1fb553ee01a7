# Quadrotor platform parameters (SI units; the unit is part of every key name).
#
# Defaults are the platform of the thesis's comparison table, i.e. the quadrotor of
# Penicka & Scaramuzza's minimum-time planning benchmark (thesis section 3.1 and table 5.x):
# mass, arm, inertia, per-rotor thrust range, yaw-torque coefficient, body-rate limits and
# motor time constant are taken from there. Values marked "chosen" are ours.

mass_kg: 0.85
arm_length_m: 0.15                        # centre to motor axis, X configuration
inertia_kgm2: [0.001, 0.001, 0.0017]      # diagonal of J in the body frame (x forward, z up)

thrust_min_n: 0.0                         # per rotor
thrust_max_n: 7.0                         # per rotor
rotor_speed_min_rad_s: 0.0                # Omega_min; f_min = c_f * Omega_min^2
rotor_speed_max_rad_s: 3000.0             # Omega_max (chosen); f_max = c_f * Omega_max^2
thrust_coeff_n_s2: 7.777777777777778e-07  # c_f = thrust_max_n / rotor_speed_max_rad_s^2
yaw_torque_coeff_m: 0.05                  # kappa: tau_z = kappa * (f1 - f2 + f3 - f4)
motor_time_constant_s: 0.033              # k_mot of the first-order rotor-speed lag (3.5)

body_rate_max_rad_s: [15.0, 15.0, 3.0]    # CTBR command limits, roll / pitch / yaw

# Linear body-frame drag (3.8). Nominal values as in RPG's agile-flight quadrotor models
# (Flightmare); the thesis randomizes them per episode, here uniformly in
# nominal * [1 - r, 1 + r] with r = drag_randomization_rel.
drag_coeff_n_s_per_m: [0.26, 0.28, 0.42]
drag_randomization_rel: 0.5

# Collision sphere (chosen): arm + 5-inch propeller radius (0.0635 m) + 0.035 m margin.
propeller_radius_m: 0.0635
collision_radius_m: 0.25

# Body-rate loop (chosen): tau = J * K_p * (omega_des - omega) + omega x J omega.
# With k_mot = 0.033 s, K_p = 20 1/s gives a damping ratio of about 0.6 for roll and pitch.
rate_gain_p_1_s: [20.0, 20.0, 10.0]

gravity_m_s2: 9.81
