/*
 * isp_codegen: the hardware loop's driver. The embedded C controller, sampled, through
 * the sensor models of isp_codegen/board/hardware.py (encoders, rate gyro, computation delay),
 * against the closed loop's RK4 step in its hardware mode (closed_loop.ClosedLoop,
 * hardware=True: the plant and the reference under the held command, through the
 * motor's lag).
 *
 * Compiled after the closed loop's translation unit (compiled.c_source: CasADi's
 * isp_cl_prepare, isp_cl_hoisted and isp_cl_output, interval_stats.c, and driver.c,
 * whose motion_at, loop_work and loop_open/log/advance/close this file uses): see
 * hardware.c_source. #defined before it:
 *   NX, NY, NQ (joints), NPP, MOTION_SIZE      the closed loop's (compiled.c_source);
 *   X_Q, X_DQ, X_TAU_HELD                      offsets of q, dq and the held command
 *                                              in the loop's state;
 *   N_HW, HW_<NAME>                            size and offsets of the sensor settings
 *                                              (hardware.SENSORS);
 *   N_DRAWS                                    normal draws per sample (hardware.N_DRAWS);
 *   CTRL_PREFIX, CTRL_SOURCE                   the controller's prefix (isp_pid) and file.
 * and generated with the closed loop's functions (hardware.payload_functions):
 *   isp_hw_camera_rate(q, dq, w) -> the camera's inertial rate [rad/s], in its frame;
 *   isp_hw_rate_error(q, g) -> the joint rates [rad/s] that turn the camera at g about
 *                              its held axes (the line of sight's rate error).
 */
#include <string.h>

#include CTRL_SOURCE

#define HW_CAT2(a, b) a##b
#define HW_CAT(a, b) HW_CAT2(a, b)
#define CTRL(suffix) HW_CAT(CTRL_PREFIX, suffix)

/* The rate gyro's axes: the base's p, q, r in B, whatever the joints. */
#define N_GYRO 3

typedef struct {
  CTRL(_params) cp;
  CTRL(_state) cs;
  double tau_pending[NQ];     /* computed at the last sample, applied at the next (delay) */
  double q_encoder_prev[NQ];  /* the encoder angles at the last sample [rad] */
  double bias_walk[N_GYRO];   /* the Gauss-Markov part of the gyro bias [rad/s] */
  long long samples;          /* samples taken so far */
  /* Sensor dynamics (hardware.filter_blocks): each gyro channel's filter state, the
   * base gyro's (on w in B) and the payload gyro's (on the camera's rate). */
  double base_filter[N_GYRO][HW_FILTER_STATES];
  double payload_filter[N_GYRO][HW_FILTER_STATES];
  int filters_started;        /* 0 until the first step: the filters start in steady state */
  double filter_input[2][N_GYRO];  /* their inputs at the current step's start: w, w_cam */
  double observer_angle[NQ];  /* tracking observer: the angle [rad] and rate [rad/s] */
  double observer_rate[NQ];
  double payload_walk[N_GYRO];  /* the Gauss-Markov part of the payload gyro's bias */
  double q_hold[NQ];          /* direct: the encoder angles at the first sample [rad] */
  double e_board[NQ];         /* direct: the integrated rate error, the pointing error [rad] */
} hw_context;

/* The CasADi work vectors of the payload functions, for one call of isp_hw_run. */
typedef struct {
  const casadi_real* arg[8];
  casadi_real* res[8];
  casadi_int* iw;
  casadi_real* w;
} hw_work;

static void hw_work_open(hw_work* hw) {
  casadi_int sz_arg = 0, sz_res = 0, sz_iw = 1, sz_w = 1;
  grow(&sz_arg, &sz_res, &sz_iw, &sz_w, isp_hw_camera_rate_work);
  grow(&sz_arg, &sz_res, &sz_iw, &sz_w, isp_hw_rate_error_work);
  hw->iw = malloc(sizeof(casadi_int) * (size_t)sz_iw);
  hw->w = malloc(sizeof(casadi_real) * (size_t)sz_w);
}

static void hw_work_close(hw_work* hw) {
  free(hw->iw);
  free(hw->w);
}

/* The camera's inertial rate [rad/s] at the loop's state x under the base rates w. */
static void hw_camera_rate(hw_work* hw, const double* x, const double* w, double* out) {
  hw->arg[0] = x + X_Q; hw->arg[1] = x + X_DQ; hw->arg[2] = w;
  hw->res[0] = out;
  isp_hw_camera_rate(hw->arg, hw->res, hw->iw, hw->w, 0);
}

/* One filter's output (c: HW_FILTER_STATES weights on its state). */
static double hw_filter_out(const double* state, const double* f) {
  int i;
  double y = 0.0;
  for (i = 0; i < HW_FILTER_STATES; ++i) y += f[HW_FILTER_C + i] * state[i];
  return y;
}

/* A filter over one step, its input linear from u0 to u1:
 * state <- Phi state + Gamma u0 + Gamma_end u1. */
static void hw_filter_step(double* state, const double* f, double u0, double u1) {
  double next[HW_FILTER_STATES];
  int i, j;
  for (i = 0; i < HW_FILTER_STATES; ++i) {
    next[i] = f[HW_FILTER_GAMMA + i] * u0 + f[HW_FILTER_GAMMA_END + i] * u1;
    for (j = 0; j < HW_FILTER_STATES; ++j)
      next[i] += f[HW_FILTER_PHI + i * HW_FILTER_STATES + j] * state[j];
  }
  for (i = 0; i < HW_FILTER_STATES; ++i) state[i] = next[i];
}

/* The filters in steady state on the first step's inputs (before the first sample). */
static void hw_filters_start(hw_context* c, hw_work* work, const double* x, const double* m0,
                             const double* hw) {
  int a, i;
  for (a = 0; a < N_GYRO; ++a) c->filter_input[0][a] = m0[a];
  if (hw[HW_PAYLOAD_FILTER_ON] != 0) hw_camera_rate(work, x, m0, c->filter_input[1]);
  for (a = 0; a < N_GYRO; ++a)
    for (i = 0; i < HW_FILTER_STATES; ++i) {
      c->base_filter[a][i] = hw[HW_BASE_FILTER + HW_FILTER_STEADY + i] * c->filter_input[0][a];
      c->payload_filter[a][i] =
          hw[HW_PAYLOAD_FILTER + HW_FILTER_STEADY + i] * c->filter_input[1][a];
    }
  c->filters_started = 1;
}

/* The filters over the step just taken: their inputs at its start (kept from the last
 * call) and at its end, the state x and the motion m1 there. */
static void hw_filters_advance(hw_context* c, hw_work* work, const double* x,
                               const double* m1, const double* hw) {
  double cam[N_GYRO] = {0.0, 0.0, 0.0};
  int a;
  const int base_on = hw[HW_BASE_FILTER_ON] != 0, payload_on = hw[HW_PAYLOAD_FILTER_ON] != 0;
  if (payload_on) hw_camera_rate(work, x, m1, cam);
  for (a = 0; a < N_GYRO; ++a) {
    if (base_on) hw_filter_step(c->base_filter[a], hw + HW_BASE_FILTER, c->filter_input[0][a],
                                m1[a]);
    if (payload_on) hw_filter_step(c->payload_filter[a], hw + HW_PAYLOAD_FILTER,
                                   c->filter_input[1][a], cam[a]);
    c->filter_input[0][a] = m1[a];
    c->filter_input[1][a] = cam[a];
  }
}

/* sizeof the context, the controller's parameter struct and its state struct: the
 * caller allocates the first and checks its NumPy layouts of the others against them. */
CASADI_SYMBOL_EXPORT void isp_hw_sizes(long long* sizes) {
  sizes[0] = (long long)sizeof(hw_context);
  sizes[1] = (long long)sizeof(CTRL(_params));
  sizes[2] = (long long)sizeof(CTRL(_state));
}

/* The controller's parameters (a filled CTRL(_params)), its init, the sensors' state. */
CASADI_SYMBOL_EXPORT void isp_hw_init(hw_context* c, const void* params,
                                      const double* bias_walk0) {
  int i;
  memset(c, 0, sizeof(*c));
  memcpy(&c->cp, params, sizeof(c->cp));
  CTRL(_init)(&c->cs, &c->cp);
  for (i = 0; i < NQ; ++i) c->tau_pending[i] = c->q_encoder_prev[i] = 0.0;
  for (i = 0; i < N_GYRO; ++i) {
    c->bias_walk[i] = bias_walk0[i];
    c->payload_walk[i] = bias_walk0[N_GYRO + i];
  }
  c->samples = 0;
}

/* One sample at the loop's state x and the base motion m0 [w, dw, f]: the sensors read,
 * the controller steps, and the held command x[X_TAU_HELD..] becomes its torque (or,
 * with the computation delay, the torque of the sample before). xi: N_DRAWS normals,
 * the gyro's white noise (N_GYRO), then the bias walk's innovations (N_GYRO). */
static void hw_sample(hw_context* c, hw_work* work, double* x, const double* m0,
                      const double* hw, const double* xi, const double* xi_payload) {
  isp_real q[NQ], dq[NQ], w[N_GYRO], tau[NQ];
  double q_measured[NQ];
  const double counts = hw[HW_ENCODER_COUNTS], sample_time = hw[HW_SAMPLE_TIME];
  int i;
  for (i = 0; i < NQ; ++i) {
    double angle = x[X_Q + i], rate = x[X_DQ + i];
    if (counts > 0) {
      const double d = 6.283185307179586 / counts;
      angle = d * floor(angle / d + 0.5);
    }
    if (hw[HW_ENCODER_RATES] != 0) {
      rate = c->samples > 0 ? (angle - c->q_encoder_prev[i]) / sample_time : 0.0;
      c->q_encoder_prev[i] = angle;
    }
    if (hw[HW_OBSERVER] != 0) {
      /* A critically damped tracking observer, forward Euler over T_s: the angle
       * follows the encoder's through k1 = 2 w_o, the rate through k2 = w_o^2. */
      if (c->samples == 0) {
        c->observer_angle[i] = angle;
        c->observer_rate[i] = 0.0;
      } else {
        const double miss = angle - c->observer_angle[i];
        c->observer_angle[i] += sample_time * (c->observer_rate[i] + hw[HW_OBSERVER_K1] * miss);
        c->observer_rate[i] += sample_time * hw[HW_OBSERVER_K2] * miss;
      }
      rate = c->observer_rate[i];
    }
    q_measured[i] = angle;
    q[i] = (isp_real)angle;
    dq[i] = (isp_real)rate;
  }
  for (i = 0; i < N_GYRO; ++i) {
    const double seen = hw[HW_BASE_FILTER_ON] != 0
                        ? hw_filter_out(c->base_filter[i], hw + HW_BASE_FILTER) : m0[i];
    w[i] = (isp_real)(seen + hw[HW_GYRO_BIAS + i] + c->bias_walk[i]
                      + hw[HW_GYRO_WHITE_STD] * xi[i]);
    c->bias_walk[i] = hw[HW_BIAS_PHI] * c->bias_walk[i]
                      + hw[HW_BIAS_INNOVATION_STD] * xi[N_GYRO + i];
  }
  if (hw[HW_DIRECT] != 0) {
    /* Direct stabilization: the payload gyro's reading g (its filter, scale factor and
     * misalignment, bias, noise) mapped to the joints at the encoder angles is the rate
     * error; its integral (rectangle rule over T_s) the pointing error. The controller
     * gets them as dq and q - q_hold, on a base it is told is still (w = 0), so that
     * its reference stays at the angles of its first sample. */
    double cam[N_GYRO], seen[N_GYRO], g[N_GYRO], de[NQ];
    int j;
    if (hw[HW_PAYLOAD_FILTER_ON] != 0) {
      for (j = 0; j < N_GYRO; ++j)
        seen[j] = hw_filter_out(c->payload_filter[j], hw + HW_PAYLOAD_FILTER);
    } else {
      hw_camera_rate(work, x, m0, cam);
      for (j = 0; j < N_GYRO; ++j) seen[j] = cam[j];
    }
    for (i = 0; i < N_GYRO; ++i) {
      g[i] = hw[HW_PAYLOAD_BIAS + i] + c->payload_walk[i]
             + hw[HW_PAYLOAD_WHITE_STD] * xi_payload[i];
      for (j = 0; j < N_GYRO; ++j) g[i] += hw[HW_PAYLOAD_MATRIX + N_GYRO * i + j] * seen[j];
      c->payload_walk[i] = hw[HW_PAYLOAD_BIAS_PHI] * c->payload_walk[i]
                           + hw[HW_PAYLOAD_INNOVATION_STD] * xi_payload[N_GYRO + i];
    }
    work->arg[0] = q_measured; work->arg[1] = g;
    work->res[0] = de;
    isp_hw_rate_error(work->arg, work->res, work->iw, work->w, 0);
    for (i = 0; i < NQ; ++i) {
      if (c->samples == 0) {
        c->q_hold[i] = q_measured[i];
        c->e_board[i] = 0.0;
      } else {
        c->e_board[i] += sample_time * de[i];
      }
      q[i] = (isp_real)(c->q_hold[i] + c->e_board[i]);
      dq[i] = (isp_real)de[i];
    }
    for (i = 0; i < N_GYRO; ++i) w[i] = (isp_real)0.0;
  }
#ifdef CTRL_TAKES_BASE_MOTION
  {
    /* A law written in Python reads the base's dw and specific force too: the true ones
     * at the sample (no accelerometer model). */
    isp_real dw[3], force[3];
    for (i = 0; i < 3; ++i) {
      dw[i] = (isp_real)m0[3 + i];
      force[i] = (isp_real)m0[6 + i];
    }
    CTRL(_step)(&c->cs, &c->cp, q, dq, w, dw, force, tau);
  }
#else
  CTRL(_step)(&c->cs, &c->cp, q, dq, w, tau);
#endif
  for (i = 0; i < NQ; ++i) {
    if (hw[HW_DELAY] != 0) {
      x[X_TAU_HELD + i] = c->tau_pending[i];
      c->tau_pending[i] = (double)tau[i];
    } else {
      x[X_TAU_HELD + i] = (double)tau[i];
    }
  }
  c->samples += 1;
}

/* n_steps RK4 steps from x (updated in place), as driver.c's isp_cl_run, with the
 * embedded controller sampled before global step k when k % sample_every == 0 (draws:
 * N_DRAWS normals for each sample this call takes, in order), then x, the outputs, the
 * motion and the controller's state struct (state_log: rows of sizeof(CTRL(_state)))
 * logged when k % log_every == 0. Returns -1, or the index of the step whose state
 * went non-finite. */
CASADI_SYMBOL_EXPORT long long isp_hw_run(hw_context* c, double* x, const double* knot_t,
    const double* knot_v, long long n_knots, double h, const double* p, const double* hw,
    long long n_steps, long long log_every, long long step_offset, long long sample_every,
    const double* draws, const double* payload_draws, double* x_log, double* y_log,
    double* m_log, unsigned char* state_log, double* board_log, double* stats_log,
    double* tau_prev, long long* n_logged) {
  loop_work lw;
  hw_work work;
  long long bad = -1, logged = 0, taken = 0, k;
  int i;
  loop_open(&lw, h, p, knot_t, knot_v, n_knots, step_offset);
  hw_work_open(&work);
  for (k = 0; k < n_steps; ++k) {
    const int filtered = hw[HW_BASE_FILTER_ON] != 0 || hw[HW_PAYLOAD_FILTER_ON] != 0;
    if (filtered && !c->filters_started) hw_filters_start(c, &work, x, lw.m0, hw);
    if ((k + step_offset) % sample_every == 0) {
      hw_sample(c, &work, x, lw.m0, hw, draws + taken * N_DRAWS,
                payload_draws + taken * N_DRAWS);
      ++taken;
#ifdef FRICTION_EVENTS
      lw.g_valid = 0;  /* a new command: the stuck joints' holding torques change */
#endif
    }
    if ((k + step_offset) % log_every == 0) {
      loop_log(&lw, x, p, x_log, y_log, m_log, stats_log, logged);
      memcpy(state_log + logged * (long long)sizeof(c->cs), &c->cs, sizeof(c->cs));
      for (i = 0; i < NQ; ++i) board_log[logged * NQ + i] = c->e_board[i];
      ++logged;
    }
#ifdef FRICTION_EVENTS
    if (loop_advance_events(&lw, x, knot_t, knot_v, n_knots, h, (double)(step_offset + k), p,
                            tau_prev)) {
#else
    if (loop_advance(&lw, x, knot_t, knot_v, n_knots, h, (double)(step_offset + k), tau_prev)) {
#endif
      bad = k;
      break;
    }
    if (filtered) hw_filters_advance(c, &work, x, lw.m0, hw);  /* lw.m0: the step's end */
  }
  loop_close(&lw, stats_log, logged);
  hw_work_close(&work);
  *n_logged = logged;
  return bad;
}
