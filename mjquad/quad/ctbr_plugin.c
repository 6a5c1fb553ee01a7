// mjquad.ctbr: collective-thrust + body-rate (CTBR) controller and rotor model of a quadrotor,
// as a MuJoCo plugin (capabilities: actuator + passive).
//
// Four actuators reference one plugin instance through site transmissions at the centre of mass:
// collective thrust (gear 0 0 1 0 0 0) and the three body torques (gear 0 0 0 1 0 0, ...). Their
// controls are the CTBR command [f_T N, omega_x, omega_y, omega_z rad/s]; their forces are the
// resulting wrench. Linear body-frame drag (thesis eq. 3.8) is added to qfrc_passive.
//
// Per physics step of length h (the sequence of Flightmare, which the thesis's simulator reuses):
//   1. at the step start: body-rate loop tau = J Kp (omega_des - omega) + omega x J omega,
//      allocation of [f_T, tau] to four rotor thrusts with saturation (yaw yields first, then the
//      collective thrust, then roll/pitch), commanded rotor speeds Omega_c = sqrt(f_c / c_f);
//   2. exact first-order motor lag (3.5): Omega <- Omega_c + (Omega - Omega_c) exp(-h / k_mot);
//   3. thrusts f_i = clamp(c_f Omega_i^2, f_min, f_max) (3.7) give thrust (3.6) and torques (3.9);
//      drag from the state at the step start;
//   4. the wrench is held constant while MuJoCo integrates the rigid body (RK4).
// The JAX twin in mjquad/quad/controller.py computes the same numbers for MJX.
//
// RK4 evaluates the forward dynamics four times per step (stage times t, t+h/2, t+h/2, t+h) and
// calls `advance` once at the end. To hold the wrench constant, the first evaluation of a step
// latches it in plugin_data; later stages of the same step reuse it; `advance` commits the new
// rotor speeds to plugin_state and releases the latch. An evaluation at the latched time itself
// (mj_forward followed by mj_step) recomputes, so that sequence gives the same result as mj_step.
//
// plugin_state (14 numbers): rotor speeds Omega_1..4 (rad/s), drag coefficients c_Dx, c_Dy, c_Dz
// (N s/m), then the episode's true dynamics (mjquad.task.dynamics_randomization): mass scale s_m,
// inertia scale s_J, thrust coefficient scale s_f, motor time constant scale s_k and a world-frame
// force (3, N). Drag and dynamics live in the state so that each simulation of a batch can
// randomize them. The controller keeps the nominal parameters; the plant has c_f s_f and
// k_mot s_k, and the model's mass m and inertia J stand for m s_m and J s_J: forces are divided
// by s_m, torques by s_J (exact for a scalar s_J, as w x (s_J J w) = s_J (w x J w)).

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <mujoco/mujoco.h>
#include <mujoco/mjplugin.h>

#define CTBR_NROTOR 4
#define CTBR_NSTATE 14
#define CTBR_STATE_DRAG 4
#define CTBR_STATE_DYNAMICS 7

// Sign patterns of rotor i in the torque mixing of thesis eq. (3.9).
static const double kRollSign[CTBR_NROTOR] = {1.0, -1.0, -1.0, 1.0};
static const double kPitchSign[CTBR_NROTOR] = {-1.0, -1.0, 1.0, 1.0};
static const double kYawSign[CTBR_NROTOR] = {1.0, -1.0, 1.0, -1.0};

static const char* kAttributes[] = {
    "arm_length_m",
    "inertia_kgm2",
    "thrust_min_n",
    "thrust_max_n",
    "thrust_coeff_n_s2",
    "yaw_torque_coeff_m",
    "motor_time_constant_s",
    "body_rate_max_rad_s",
    "rate_gain_p_1_s",
    "drag_coeff_n_s_per_m",
    "rotor_speed_init_rad_s",
};
#define CTBR_NATTRIBUTE ((int)(sizeof(kAttributes) / sizeof(kAttributes[0])))

typedef struct {
  double lever_m;             // l / sqrt(2)
  double inertia_kgm2[3];
  double thrust_min_n;
  double thrust_max_n;
  double thrust_coeff;        // c_f, N s^2
  double yaw_coeff_m;         // kappa
  double motor_tau_s;
  double rate_max_rad_s[3];
  double rate_gain_p[3];      // 1/s
  double drag_nominal[3];     // N s/m
  double rotor_speed_init;    // rad/s
  int act_thrust;             // actuator id of the collective thrust
  int act_torque[3];          // actuator ids of the body torques x, y, z
  int qposadr;                // free joint of the body the actuators act on
  int dofadr;
} CtbrParams;

typedef struct {
  CtbrParams params;
  int latched;
  double latch_time;
  double latch_ctrl[4];
  double latch_state[CTBR_NSTATE];
  double rotor_speed_next[CTBR_NROTOR];
  double wrench[4];           // f_T, tau_x, tau_y, tau_z (body frame)
  double drag_world_n[3];
} CtbrData;

//---------------------------------- configuration -------------------------------------------------

// Parse `n` numbers of config `key`; mju_error with the key and value on failure.
static void read_config(const mjModel* m, int instance, const char* key, double* out, int n,
                        int positive) {
  const char* text = mj_getPluginConfig(m, instance, key);
  if (!text || !text[0]) {
    mju_error("mjquad.ctbr: missing config key '%s'", key);
    return;
  }
  const char* cursor = text;
  for (int i = 0; i < n; i++) {
    char* end = NULL;
    double value = strtod(cursor, &end);
    if (end == cursor || !isfinite(value) || (positive && value <= 0) || (!positive && value < 0)) {
      mju_error("mjquad.ctbr: config key '%s' = '%s': expected %d finite %s number(s)", key, text,
                n, positive ? "positive" : "non-negative");
      return;
    }
    out[i] = value;
    cursor = end;
  }
  while (*cursor == ' ' || *cursor == '\t' || *cursor == '\n') cursor++;
  if (*cursor) {
    mju_error("mjquad.ctbr: config key '%s' = '%s': expected %d number(s)", key, text, n);
  }
}

// Find the four actuators of this instance and the free joint they drive.
static void find_actuators(const mjModel* m, int instance, CtbrParams* p) {
  p->act_thrust = -1;
  p->act_torque[0] = p->act_torque[1] = p->act_torque[2] = -1;
  int site = -1;
  for (int a = 0; a < m->nu; a++) {
    if (m->actuator_plugin[a] != instance) continue;
    if (m->actuator_trntype[a] != mjTRN_SITE) {
      mju_error("mjquad.ctbr: actuator %d must use a site transmission", a);
      return;
    }
    const mjtNum* gear = m->actuator_gear + 6 * a;
    int axis = -1;
    for (int k = 0; k < 6; k++) {
      if (gear[k] == 1 && axis < 0) {
        axis = k;
      } else if (gear[k] != 0) {
        axis = -2;
      }
    }
    if (axis == 2 && p->act_thrust < 0) {
      p->act_thrust = a;
    } else if (axis >= 3 && p->act_torque[axis - 3] < 0) {
      p->act_torque[axis - 3] = a;
    } else {
      mju_error("mjquad.ctbr: actuator %d has gear %g %g %g %g %g %g; expected one unused unit "
                "gear of 0 0 1 0 0 0 (thrust) or 0 0 0 1 0 0 / 0 0 0 0 1 0 / 0 0 0 0 0 1 (torques)",
                a, gear[0], gear[1], gear[2], gear[3], gear[4], gear[5]);
      return;
    }
    site = m->actuator_trnid[2 * a];
  }
  if (p->act_thrust < 0 || p->act_torque[0] < 0 || p->act_torque[1] < 0 || p->act_torque[2] < 0) {
    mju_error("mjquad.ctbr: instance %d needs four actuators (thrust and three torques)", instance);
    return;
  }
  int body = m->site_bodyid[site];
  int joint = m->body_jntadr[body];
  if (joint < 0 || m->jnt_type[joint] != mjJNT_FREE) {
    mju_error("mjquad.ctbr: the actuated body %d must have a free joint", body);
    return;
  }
  p->qposadr = m->jnt_qposadr[joint];
  p->dofadr = m->jnt_dofadr[joint];
}

static void read_params(const mjModel* m, int instance, CtbrParams* p) {
  double arm_m;
  read_config(m, instance, "arm_length_m", &arm_m, 1, 1);
  p->lever_m = arm_m / sqrt(2.0);
  read_config(m, instance, "inertia_kgm2", p->inertia_kgm2, 3, 1);
  read_config(m, instance, "thrust_min_n", &p->thrust_min_n, 1, 0);
  read_config(m, instance, "thrust_max_n", &p->thrust_max_n, 1, 1);
  read_config(m, instance, "thrust_coeff_n_s2", &p->thrust_coeff, 1, 1);
  read_config(m, instance, "yaw_torque_coeff_m", &p->yaw_coeff_m, 1, 1);
  read_config(m, instance, "motor_time_constant_s", &p->motor_tau_s, 1, 1);
  read_config(m, instance, "body_rate_max_rad_s", p->rate_max_rad_s, 3, 1);
  read_config(m, instance, "rate_gain_p_1_s", p->rate_gain_p, 3, 1);
  read_config(m, instance, "drag_coeff_n_s_per_m", p->drag_nominal, 3, 0);
  read_config(m, instance, "rotor_speed_init_rad_s", &p->rotor_speed_init, 1, 0);
  if (p->thrust_min_n >= p->thrust_max_n) {
    mju_error("mjquad.ctbr: thrust_min_n = %g must be < thrust_max_n = %g", p->thrust_min_n,
              p->thrust_max_n);
  }
  find_actuators(m, instance, p);
}

//---------------------------------- controller and rotor model ------------------------------------

static double clamp(double x, double lo, double hi) {
  return x < lo ? lo : (x > hi ? hi : x);
}

// Allocate collective thrust f_T and body torques tau to rotor thrusts within [f_min, f_max].
// Roll/pitch keep priority: yaw torque is reduced first, then the collective thrust shifted,
// and roll/pitch torques are scaled only if they alone exceed the thrust range.
static void allocate(const CtbrParams* p, double thrust_n, const double tau[3],
                     double rotor_thrust[CTBR_NROTOR]) {
  double f_min = p->thrust_min_n, f_max = p->thrust_max_n, range = f_max - f_min;
  double roll_pitch[CTBR_NROTOR], yaw[CTBR_NROTOR];
  double rp_min = INFINITY, rp_max = -INFINITY;
  for (int i = 0; i < CTBR_NROTOR; i++) {
    roll_pitch[i] = (kRollSign[i] * tau[0] + kPitchSign[i] * tau[1]) / (4.0 * p->lever_m);
    yaw[i] = kYawSign[i] * tau[2] / (4.0 * p->yaw_coeff_m);
    rp_min = fmin(rp_min, roll_pitch[i]);
    rp_max = fmax(rp_max, roll_pitch[i]);
  }

  // roll/pitch alone wider than the thrust range: scale them down to fit
  double rp_scale = range / fmax(rp_max - rp_min, range);
  for (int i = 0; i < CTBR_NROTOR; i++) roll_pitch[i] *= rp_scale;
  rp_min *= rp_scale;
  rp_max *= rp_scale;

  // shift the collective thrust so that roll/pitch fit
  double base = clamp(thrust_n / 4.0, f_min - rp_min, f_max - rp_max);

  // largest share of the yaw torque that fits in the remaining room
  double yaw_scale = INFINITY;
  for (int i = 0; i < CTBR_NROTOR; i++) {
    if (yaw[i] > 0) {
      yaw_scale = fmin(yaw_scale, (f_max - base - roll_pitch[i]) / yaw[i]);
    } else if (yaw[i] < 0) {
      yaw_scale = fmin(yaw_scale, (f_min - base - roll_pitch[i]) / yaw[i]);
    }
  }
  yaw_scale = clamp(yaw_scale, 0.0, 1.0);

  for (int i = 0; i < CTBR_NROTOR; i++) {
    rotor_thrust[i] = clamp(base + roll_pitch[i] + yaw_scale * yaw[i], f_min, f_max);
  }
}

// One controller + motor + thrust update from the state at the step start; fills the latch.
static void compute_step(const mjModel* m, mjData* d, CtbrData* data, const mjtNum* state) {
  const CtbrParams* p = &data->params;
  const double* J = p->inertia_kgm2;
  const mjtNum* omega = d->qvel + p->dofadr + 3;  // body-frame angular velocity of the free joint

  // CTBR command within the platform limits
  double thrust_cmd = clamp(d->ctrl[p->act_thrust], 4.0 * p->thrust_min_n, 4.0 * p->thrust_max_n);
  double rate_error[3], j_omega[3], tau[3];
  for (int k = 0; k < 3; k++) {
    double rate_cmd = clamp(d->ctrl[p->act_torque[k]], -p->rate_max_rad_s[k], p->rate_max_rad_s[k]);
    rate_error[k] = rate_cmd - omega[k];
    j_omega[k] = J[k] * omega[k];
  }

  // body-rate loop with gyroscopic feed-forward: tau = J Kp (w_des - w) + w x J w
  tau[0] = J[0] * p->rate_gain_p[0] * rate_error[0] + omega[1] * j_omega[2] - omega[2] * j_omega[1];
  tau[1] = J[1] * p->rate_gain_p[1] * rate_error[1] + omega[2] * j_omega[0] - omega[0] * j_omega[2];
  tau[2] = J[2] * p->rate_gain_p[2] * rate_error[2] + omega[0] * j_omega[1] - omega[1] * j_omega[0];

  double thrust_cmd_rotor[CTBR_NROTOR], thrust[CTBR_NROTOR];
  allocate(p, thrust_cmd, tau, thrust_cmd_rotor);

  // exact motor lag over one step, then the thrust map
  const mjtNum* dyn = state + CTBR_STATE_DYNAMICS;
  double mass_scale = dyn[0], inertia_scale = dyn[1], thrust_scale = dyn[2];
  double decay = exp(-m->opt.timestep / (p->motor_tau_s * dyn[3]));
  for (int i = 0; i < CTBR_NROTOR; i++) {
    double speed_cmd = sqrt(thrust_cmd_rotor[i] / p->thrust_coeff);
    double speed = speed_cmd + (state[i] - speed_cmd) * decay;
    data->rotor_speed_next[i] = speed;
    thrust[i] = clamp(p->thrust_coeff * speed * speed, p->thrust_min_n, p->thrust_max_n) *
                thrust_scale;
  }
  data->wrench[0] = (thrust[0] + thrust[1] + thrust[2] + thrust[3]) / mass_scale;
  data->wrench[1] = p->lever_m * (thrust[0] - thrust[1] - thrust[2] + thrust[3]) / inertia_scale;
  data->wrench[2] = p->lever_m * (-thrust[0] - thrust[1] + thrust[2] + thrust[3]) / inertia_scale;
  data->wrench[3] = p->yaw_coeff_m * (thrust[0] - thrust[1] + thrust[2] - thrust[3]) /
                    inertia_scale;

  // linear drag in the body frame, rotated to the world: f = -R diag(c_D) R^T v
  mjtNum quat[4], rot[9], vel_body[3], drag_body[3];
  mju_copy4(quat, d->qpos + p->qposadr + 3);
  mju_normalize4(quat);
  mju_quat2Mat(rot, quat);
  mju_mulMatTVec3(vel_body, rot, d->qvel + p->dofadr);
  for (int k = 0; k < 3; k++) drag_body[k] = -state[CTBR_STATE_DRAG + k] * vel_body[k];
  mju_mulMatVec3(data->drag_world_n, rot, drag_body);
  for (int k = 0; k < 3; k++) {
    data->drag_world_n[k] = (data->drag_world_n[k] + dyn[4 + k]) / mass_scale;
  }
}

// Latch the wrench at the first evaluation of a step; reuse it at the later RK4 stages.
static CtbrData* latched_data(const mjModel* m, mjData* d, int instance) {
  CtbrData* data = (CtbrData*)d->plugin_data[instance];
  const mjtNum* state = d->plugin_state + m->plugin_stateadr[instance];
  const CtbrParams* p = &data->params;
  double ctrl[4] = {d->ctrl[p->act_thrust], d->ctrl[p->act_torque[0]], d->ctrl[p->act_torque[1]],
                    d->ctrl[p->act_torque[2]]};
  double elapsed = d->time - data->latch_time;
  int same_step = data->latched && elapsed > 0 && elapsed <= m->opt.timestep * (1 + 1e-9) &&
                  memcmp(ctrl, data->latch_ctrl, sizeof(ctrl)) == 0 &&
                  memcmp(state, data->latch_state, sizeof(data->latch_state)) == 0;
  if (!same_step) {
    compute_step(m, d, data, state);
    data->latched = 1;
    data->latch_time = d->time;
    memcpy(data->latch_ctrl, ctrl, sizeof(ctrl));
    memcpy(data->latch_state, state, sizeof(data->latch_state));
  }
  return data;
}

//---------------------------------- plugin callbacks ----------------------------------------------

static int ctbr_nstate(const mjModel* m, int instance) {
  (void)m;
  (void)instance;
  return CTBR_NSTATE;
}

static void set_initial_state(const CtbrParams* p, mjtNum* state) {
  for (int i = 0; i < CTBR_NROTOR; i++) state[i] = p->rotor_speed_init;
  for (int k = 0; k < 3; k++) state[CTBR_STATE_DRAG + k] = p->drag_nominal[k];
  for (int k = 0; k < 7; k++) state[CTBR_STATE_DYNAMICS + k] = k < 4 ? 1.0 : 0.0;
}

static int ctbr_init(const mjModel* m, mjData* d, int instance) {
  CtbrData* data = (CtbrData*)calloc(1, sizeof(CtbrData));
  if (!data) {
    mju_warning("mjquad.ctbr: out of memory");
    return -1;
  }
  read_params(m, instance, &data->params);
  d->plugin_data[instance] = (uintptr_t)data;
  set_initial_state(&data->params, d->plugin_state + m->plugin_stateadr[instance]);
  return 0;
}

static void ctbr_destroy(mjData* d, int instance) {
  free((void*)d->plugin_data[instance]);
  d->plugin_data[instance] = 0;
}

static void ctbr_copy(mjData* dest, const mjModel* m, const mjData* src, int instance) {
  (void)m;
  CtbrData* to = (CtbrData*)dest->plugin_data[instance];
  const CtbrData* from = (const CtbrData*)src->plugin_data[instance];
  if (to && from && to != from) memcpy(to, from, sizeof(CtbrData));
}

static void ctbr_reset(const mjModel* m, mjtNum* plugin_state, void* plugin_data, int instance) {
  CtbrData* data = (CtbrData*)plugin_data;
  if (data) {
    data->latched = 0;
    set_initial_state(&data->params, plugin_state);
  } else {
    CtbrParams params;
    read_params(m, instance, &params);
    set_initial_state(&params, plugin_state);
  }
}

static void ctbr_compute(const mjModel* m, mjData* d, int instance, int capability_bit) {
  CtbrData* data = latched_data(m, d, instance);
  const CtbrParams* p = &data->params;
  if (capability_bit & mjPLUGIN_ACTUATOR) {
    d->actuator_force[p->act_thrust] = data->wrench[0];
    for (int k = 0; k < 3; k++) d->actuator_force[p->act_torque[k]] = data->wrench[1 + k];
  }
  if (capability_bit & mjPLUGIN_PASSIVE) {
    // free-joint translational dofs take world-frame forces at the body origin (= COM)
    for (int k = 0; k < 3; k++) d->qfrc_passive[p->dofadr + k] += data->drag_world_n[k];
  }
}

static void ctbr_advance(const mjModel* m, mjData* d, int instance) {
  CtbrData* data = (CtbrData*)d->plugin_data[instance];
  if (!data->latched) return;
  mjtNum* state = d->plugin_state + m->plugin_stateadr[instance];
  for (int i = 0; i < CTBR_NROTOR; i++) state[i] = data->rotor_speed_next[i];
  data->latched = 0;
}

mjPLUGIN_LIB_INIT(mjquad_ctbr) {
  mjpPlugin plugin;
  mjp_defaultPlugin(&plugin);
  plugin.name = "mjquad.ctbr";
  plugin.capabilityflags = mjPLUGIN_ACTUATOR | mjPLUGIN_PASSIVE;
  plugin.nattribute = CTBR_NATTRIBUTE;
  plugin.attributes = kAttributes;
  plugin.nstate = ctbr_nstate;
  plugin.init = ctbr_init;
  plugin.destroy = ctbr_destroy;
  plugin.copy = ctbr_copy;
  plugin.reset = ctbr_reset;
  plugin.compute = ctbr_compute;
  plugin.advance = ctbr_advance;
  mjp_registerPlugin(&plugin);
}
